// Hardware side of the robot: pins, brakes, drive motor, status LED. Only firmware/src touches
// hardware; the portable core (firmware/lib/mamr_core) never does. Pin map: docs/hardware.md.
#ifndef MAMR_HAL_H
#define MAMR_HAL_H

#include <stdint.h>

#include "mamr_core.h"

// Pin map (Arduino numbering; docs/hardware.md). Fixed: the PWM pins are tied to timers, and
// mamr_pins.h writes these exact port bits.
#define MAMR_PIN_BRAKE1 5      // TIP120 base (via 2 kOhm) for brake 1, left (+y_r); OC0B
#define MAMR_PIN_BRAKE2 6      // TIP120 base (via 2 kOhm) for brake 2, right (-y_r); OC0A
#define MAMR_PIN_LED 13        // on-board LED: mode pattern
#define MAMR_PIN_HB_PWM 3      // H-bridge build: PWM; OC2B
#define MAMR_PIN_HB_DIR 4      // H-bridge build: direction

// Build-time configuration (platformio.ini build_flags); defaults match docs/hardware.md.
#ifndef MAMR_BRAKE_PULLIN_MS
#define MAMR_BRAKE_PULLIN_MS 150  // full current this long after a brake engages
#endif
#ifndef MAMR_BRAKE_HOLD_DUTY
#define MAMR_BRAKE_HOLD_DUTY 110  // then this PWM duty (0..255); 255 disables the hold phase
#endif
#ifndef MAMR_DRIVE_FULL_SCALE_MN
#define MAMR_DRIVE_FULL_SCALE_MN 12000  // drive force at 100 % duty [mN] (calibrate)
#endif
#ifndef MAMR_DRIVE_DEADBAND_PERMIL
#define MAMR_DRIVE_DEADBAND_PERMIL 80   // duty where the wheel starts to push [1/1000]
#endif
#ifndef MAMR_DRIVE_SIGN
#define MAMR_DRIVE_SIGN 1               // -1 if the motor is wired backwards
#endif
#ifndef MAMR_SHIELD_MOTOR
#define MAMR_SHIELD_MOTOR 1             // Adafruit Motor Shield V2 port M1..M4
#endif
#ifndef MAMR_SHIELD_ADDR
#define MAMR_SHIELD_ADDR 0x60           // shield I2C address (solder jumpers)
#endif

// Everything off: called first thing at reset, before the core even exists.
void mamr_hal_safe_pins(void);

// Bring up I2C and the motor driver (drive released). Returns false if the driver is missing.
bool mamr_hal_drive_begin(void);

// Command the drive force [mN]; writes the hardware only when the command changes.
void mamr_hal_drive(int16_t drive_mN);

// Duty in 1/1000 (signed) that the calibration gives for a force [mN].
int16_t mamr_hal_drive_permil(int16_t drive_mN);

// Apply both brake states with the pull-in / hold PWM.
void mamr_hal_brakes(uint8_t brake1, uint8_t brake2, uint32_t now_ms);

// Blink the LED in the pattern of a mode (docs/hardware.md); fault = driver missing.
void mamr_hal_led(uint8_t mode, bool fault, uint32_t now_ms);

#endif
