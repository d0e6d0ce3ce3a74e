"""The one definition of the MAMR wire protocol, parameter table and EEPROM layout.

Everything both sides of the serial link must agree on lives here as plain data: framing
constants, the CRC-16 and its check value, message ids and field layouts, the enums carried in
fields, the parameter table (ids, units, defaults, ranges) and the EEPROM image layout. Two
consumers read it:

* :mod:`mamr_codegen.protocol_emit` turns it into ``firmware/include/mamr_protocol.h``
  (``python -m mamr_codegen.protocol`` regenerates that header and the tables of
  ``docs/protocol.md``; ``--check`` fails when either is stale);
* :mod:`mamr_host.protocol` packs and unpacks frames from the same objects at run time.

:func:`protocol_hash` digests the whole definition; the firmware reports it in INFO so the host
can refuse a board that speaks a different protocol, by name rather than by garbled bytes.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field

#: Bumped by hand only for changes the hash cannot express (e.g. a changed meaning of a field).
PROTOCOL_VERSION = 5  # 5: POSE sends t_us, yaw, valid before x, y; TELEMETRY_COMPACT
# (4: EXCITE, host-driven open-loop excitation)

#: Default serial speed. 250000 baud is an exact divider of 16 MHz (0 % error) on the ATmega328P
#: and on the UNO's 16U2 USB bridge, and is accepted by CH340 clones; 25 kB/s is ~5x what a
#: 100 Hz pose + telemetry stream needs. platformio.ini's monitor_speed must equal it (tested).
DEFAULT_BAUD = 250000

# --- Framing -------------------------------------------------------------------------------
#: Frame delimiter: frames are COBS-encoded so the payload never contains it.
FRAME_DELIMITER = 0x00
#: Decoded payload = msg id (u8) + seq (u16 LE) + body + CRC-16 (u16 LE over id, seq, body).
FRAME_HEADER_LEN = 3
FRAME_CRC_LEN = 2
#: Largest body any message may carry; bounds the firmware's receive and transmit buffers.
FRAME_MAX_BODY = 48

# --- CRC-16/CCITT-FALSE (a.k.a. CRC-16/IBM-3740): the one checksum of every frame ------------
CRC16_NAME = "CRC-16/CCITT-FALSE"
CRC16_POLY = 0x1021
CRC16_INIT = 0xFFFF
CRC16_REFLECT = False
CRC16_XOROUT = 0x0000
#: CRC of the ASCII bytes "123456789": both sides test their implementation against it.
CRC16_CHECK = 0x29B1

#: Little-endian field types: name -> (struct code, size in bytes, C type).
TYPES: dict[str, tuple[str, int, str]] = {
    "u8": ("B", 1, "uint8_t"),
    "i8": ("b", 1, "int8_t"),
    "u16": ("H", 2, "uint16_t"),
    "i16": ("h", 2, "int16_t"),
    "u32": ("I", 4, "uint32_t"),
    "i32": ("i", 4, "int32_t"),
}


@dataclass(frozen=True)
class Field:
    """One little-endian field of a message body."""

    name: str
    type: str
    unit: str
    doc: str
    enum: str | None = None  # name of the Enum whose values this field carries

    @property
    def size(self) -> int:
        return TYPES[self.type][1]


@dataclass(frozen=True)
class Message:
    """One message: id, direction (``host->robot`` or ``robot->host``), body layout."""

    name: str
    id: int
    direction: str
    doc: str
    fields: tuple[Field, ...] = ()

    @property
    def body_len(self) -> int:
        return sum(f.size for f in self.fields)

    def offsets(self) -> list[int]:
        """Byte offset of each field inside the body."""
        out, pos = [], 0
        for f in self.fields:
            out.append(pos)
            pos += f.size
        return out


@dataclass(frozen=True)
class Enum:
    """Named values carried in u8 fields (modes, NAK reasons, EEPROM status, flag bits)."""

    name: str
    doc: str
    values: tuple[tuple[str, int, str], ...]

    def by_value(self, value: int) -> str | None:
        for name, val, _doc in self.values:
            if val == value:
                return name
        return None


@dataclass(frozen=True)
class Param:
    """One runtime parameter: stored as int32 in RAM and EEPROM, range-checked on SET."""

    id: int
    name: str
    unit: str
    default: int | str  # an int, or the name of a C macro from the generated LUT header
    min: int
    max: int
    doc: str


F = Field
H2R, R2H = "host->robot", "robot->host"

#: TELEMETRY's fields: what a closed loop and a per-step log need first (up to compute_us),
#: then what changes rarely (counters, faults, halt reason, attempts).
_TELEMETRY_FIELDS: tuple[Field, ...] = (
    F("pose_seq", "u16", "", "seq of the POSE frame this step used"),
    F("pose_t_us", "u32", "us", "that pose's capture timestamp"),
    F("mode", "u8", "enum", "mode after the step", "MODE"),
    F("outputs", "u8", "bits", "bit0 brake1, bit1 brake2 (after the step)", "OUTPUT"),
    F("drive_mN", "i16", "mN", "drive force command"),
    F("e_x_um", "i32", "um", "x error in the goal frame (x_d' - x')"),
    F("e_y_um", "i32", "um", "y error in the goal frame (y_d' - y')"),
    F("e_theta_bam", "i16", "BAM", "heading error beta - yaw, wrapped"),
    F("de_theta_bam_s", "i16", "BAM/s", "filtered heading-error rate (-yaw rate)"),
    F("law_out_raw", "i16", "raw", "control law output as the law computes it: the fuzzy "
      "F (raw = F * MAMR_LUT_OUT_SCALE) or the SMC surface s (BAM)"),
    F("compute_us", "u16", "us", "control-step compute time measured by the HAL"),
    F("crc_errors", "u16", "count", "frames dropped for a bad CRC (wraps)"),
    F("framing_errors", "u16", "count", "frames dropped: bad COBS, too short or too long"),
    F("unknown_msgs", "u16", "count", "frames with an unknown id or wrong body length"),
    F("pose_rejects", "u16", "count", "POSE frames rejected (invalid flag, range, time)"),
    F("pose_gaps", "u16", "count", "POSE seq numbers skipped (lost frames)"),
    F("tx_overruns", "u16", "count", "robot frames dropped because the link was busy"),
    F("faults", "u8", "bits", "latched faults (see INFO)", "FAULT"),
    F("uart_overruns", "u16", "count", "received bytes lost: UART overrun or RX ring full"),
    F("uart_frame_errors", "u16", "count", "received bytes with a UART framing error "
      "(baud mismatch, noise)"),
    F("halt_reason", "u8", "enum", "why the controller is in HALTED (NONE otherwise)",
      "HALT_REASON"),
    F("attempts", "u8", "count", "re-alignments since START (bounded by realign_max)"),
)
#: TELEMETRY_COMPACT is TELEMETRY cut after this many fields (after compute_us): 26 of 45 B.
_TELEMETRY_COMPACT_FIELDS = 11

MESSAGES: tuple[Message, ...] = (
    Message("POSE", 0x01, H2R, "One mocap sample; a valid one runs one control step and is "
            "answered by TELEMETRY.", (
                # What the heading tracker needs first, x and y last: the robot works ahead on
                # the tracker while the position is still on the wire (docs/protocol.md).
                F("t_us", "u32", "us", "capture timestamp on the host clock (wraps)"),
                F("yaw_bam", "u16", "BAM", "heading, 65536 per turn, CCW from world x"),
                F("valid", "u8", "bool", "1 = tracked; 0 = mocap lost the body (step skipped)"),
                F("x_um", "i32", "um", "x of the robot's centre in the world frame"),
                F("y_um", "i32", "um", "y of the robot's centre in the world frame"),
            )),
    Message("GOAL", 0x02, H2R, "Set the parking goal (the goal_* parameters, not saved). "
            "NAK BUSY while driving.", (
                F("x_um", "i32", "um", "goal x in the world frame"),
                F("y_um", "i32", "um", "goal y in the world frame"),
                F("beta_bam", "i16", "BAM", "goal heading beta (the paper's frame change)"),
                F("free_x", "u8", "bool", "1 = stop once y and theta converge (x free)"),
            )),
    Message("START", 0x03, H2R, "Arm: enter ALIGN from IDLE, SAFE, STOPPED or PARKED. ACK."),
    Message("STOP", 0x04, H2R, "Stop now: drive off, both brakes on, mode STOPPED. Always "
            "accepted. ACK."),
    Message("SET_PARAM", 0x05, H2R, "Set one parameter in RAM (range-checked). ACK or NAK.", (
        F("param_id", "u8", "", "parameter id (table below)"),
        F("value", "i32", "param unit", "new value"),
    )),
    Message("GET_PARAM", 0x06, H2R, "Read one parameter: answered by PARAM or NAK.", (
        F("param_id", "u8", "", "parameter id"),
    )),
    Message("INFO_REQ", 0x07, H2R, "Ask for INFO."),
    Message("SAVE_PARAMS", 0x08, H2R, "Persist the RAM parameters to EEPROM. ACK; NAK BUSY "
            "while driving."),
    Message("LOAD_DEFAULTS", 0x09, H2R, "Reset RAM parameters to the compiled defaults (not "
            "saved). ACK; NAK BUSY while driving."),
    Message("CLEAR_FAULTS", 0x0A, H2R, "Clear the latched faults (INFO.faults) whose cause is "
            "gone, so START is accepted again. ACK; NAK FAULT while a halting one persists."),
    Message("EXCITE", 0x0B, H2R, "Open-loop excitation (identification experiments): hold these "
            "brakes and drive force for duration_ms of pose time, from the next accepted POSE "
            "on; mode EXCITE. Refused unless armed (excite_max_mN > 0: NAK DISARMED), beyond "
            "the limits (NAK OUT_OF_RANGE), while ALIGN/APPROACH_X run (NAK BUSY) and under a "
            "halting fault (NAK FAULT). ACK.", (
                F("brakes", "u8", "bits", "bit0 brake1, bit1 brake2: applied as given (no "
                  "swapping)", "OUTPUT"),
                F("drive_mN", "i16", "mN", "drive force, |drive_mN| <= excite_max_mN"),
                F("duration_ms", "u16", "ms", "how long to hold it, 1..excite_max_ms, on the "
                  "poses' capture clock; then STOPPED unless another EXCITE came"),
            )),
    Message("TELEMETRY", 0x81, R2H, "The full report of a control step: sent for the first "
            "step, after INFO_REQ, whenever a field past compute_us (counters but "
            "tx_overruns, faults, halt reason, attempts) differs from the last full one sent, "
            "and at least every MAMR_TELEMETRY_FULL_EVERY-th step; every other step is "
            "answered by TELEMETRY_COMPACT.", _TELEMETRY_FIELDS),
    Message("TELEMETRY_COMPACT", 0x86, R2H, "The report of a control step whose other "
            "TELEMETRY fields are those of the last full TELEMETRY: the full one's first "
            "fields, byte for byte.", _TELEMETRY_FIELDS[:_TELEMETRY_COMPACT_FIELDS]),
    Message("INFO", 0x82, R2H, "Firmware identity and state (answer to INFO_REQ).", (
        F("fw_version", "u16", "", "firmware version, major*256 + minor"),
        F("protocol_version", "u8", "", "PROTOCOL_VERSION"),
        F("protocol_hash", "u32", "", "protocol_hash() of this definition"),
        F("lut_spec_hash", "u32", "", "MAMR_LUT_SPEC_HASH of the compiled fuzzy table"),
        F("eeprom_status", "u8", "enum", "what init found in EEPROM", "EEPROM_STATUS"),
        F("mode", "u8", "enum", "current mode", "MODE"),
        F("param_count", "u8", "", "number of parameters (ids 0..count-1)"),
        F("faults", "u8", "bits", "latched faults; a halting one refuses START", "FAULT"),
        F("reset_flags", "u8", "bits", "cause of the last MCU reset (MCUSR at boot; 0 = "
          "unknown: the bootloader cleared it)", "RESET_FLAG"),
        F("protection", "u8", "enum", "what keeps the drive off while the MCU is not in "
          "control (docs/hardware.md)", "PROTECTION"),
        F("bus_recoveries", "u16", "count", "times the I2C bus was found stuck and clocked free"),
        F("uart_overruns", "u16", "count", "received bytes lost: UART overrun or RX ring full"),
        F("uart_frame_errors", "u16", "count", "received bytes with a UART framing error"),
        F("law_id", "u8", "enum", "the control law this image was built with (-DMAMR_LAW)",
          "LAW"),
    )),
    Message("PARAM", 0x83, R2H, "One parameter with its range (answer to GET_PARAM).", (
        F("param_id", "u8", "", "parameter id"),
        F("value", "i32", "param unit", "current RAM value"),
        F("min_value", "i32", "param unit", "smallest accepted value"),
        F("max_value", "i32", "param unit", "largest accepted value"),
        F("default_value", "i32", "param unit", "compiled default"),
    )),
    Message("ACK", 0x84, R2H, "Command accepted.", (
        F("msg_id", "u8", "", "id of the accepted frame"),
        F("msg_seq", "u16", "", "seq of the accepted frame"),
    )),
    Message("NAK", 0x85, R2H, "Command refused; nothing changed.", (
        F("msg_id", "u8", "", "id of the refused frame"),
        F("msg_seq", "u16", "", "seq of the refused frame"),
        F("reason", "u8", "enum", "why", "NAK_REASON"),
    )),
)

ENUMS: tuple[Enum, ...] = (
    Enum("MODE", "Controller mode (TELEMETRY.mode, INFO.mode).", (
        ("IDLE", 0, "from reset: drive off, brakes off; waits for START"),
        ("SAFE", 1, "no valid pose for timeout_ms while driving: drive off, brakes on; "
                    "until START"),
        ("STOPPED", 2, "after STOP: drive off, brakes on; until START"),
        ("ALIGN", 3, "constant drive, fuzzy brakes, until y and theta converge"),
        ("APPROACH_X", 4, "saturated P drive on e_x with a minimum force, fuzzy brakes"),
        ("PARKED", 5, "goal reached: |e_x|, |e_y|, |e_theta| inside tol_x, park_tol_y, "
                      "park_tol_theta (x not checked with free_x); drive off, brakes per "
                      "parked_brakes"),
        ("HALTED", 6, "terminal: the controller gave up, the robot stopped making progress or "
                      "was pushed out of PARKED (TELEMETRY.halt_reason); drive off, brakes on; "
                      "until START"),
        ("EXCITE", 7, "open loop (EXCITE): the host's brakes and drive, changed only at a "
                      "control step, for duration_ms; pose timeout -> SAFE, STOP, faults and the "
                      "no-progress watchdog as when driving"),
    )),
    Enum("HALT_REASON", "TELEMETRY.halt_reason: why the controller entered HALTED.", (
        ("NONE", 0, "not halted"),
        ("GAVE_UP", 1, "still outside park_tol_y / park_tol_theta at the goal after "
                       "realign_max re-alignments"),
        ("NO_PROGRESS", 2, "driven for stall_ms without moving stall_um (stuck brakes, dead "
                           "drive, wheel in a dead zone)"),
        ("LEFT_PARK", 3, "moved out of twice the parking tolerances while PARKED (pushed); "
                         "reported, not re-parked: see docs/controller.md"),
    )),
    Enum("NAK_REASON", "NAK.reason.", (
        ("UNKNOWN_MSG", 1, "message id not known to this firmware"),
        ("BAD_LENGTH", 2, "body length differs from the layout"),
        ("BAD_PARAM_ID", 3, "no parameter with that id"),
        ("OUT_OF_RANGE", 4, "value outside [min, max] of the parameter or field"),
        ("BUSY", 5, "not allowed while driving (ALIGN, APPROACH_X, EXCITE): STOP first"),
        ("NOT_FOR_ROBOT", 6, "a robot->host message was sent to the robot"),
        ("FAULT", 7, "a latched fault halts the robot (INFO.faults says which): fix its cause, "
                     "then CLEAR_FAULTS"),
        ("EEPROM", 8, "SAVE_PARAMS: the EEPROM did not read back what was written"),
        ("DISARMED", 9, "EXCITE while excite_max_mN is 0: the open-loop mode is not armed"),
    )),
    Enum("EEPROM_STATUS", "INFO.eeprom_status: what mamr_core_init found.", (
        ("OK", 0, "parameters loaded from EEPROM"),
        ("BLANK", 1, "erased EEPROM (all 0xFF): defaults"),
        ("SHORT", 2, "image shorter than the layout: defaults"),
        ("BAD_MAGIC", 3, "not a mamr image: defaults"),
        ("BAD_LAYOUT", 4, "written by firmware with another parameter table: defaults"),
        ("BAD_CRC", 5, "corrupt image: defaults"),
        ("BAD_RANGE", 6, "a stored value is out of range: defaults"),
    )),
    Enum("OUTPUT", "TELEMETRY.outputs bits.", (
        ("BRAKE1", 0x01, "brake 1 (on +y_r, the robot's left) energised"),
        ("BRAKE2", 0x02, "brake 2 (on -y_r, the robot's right) energised"),
    )),
    Enum("FAULT", "TELEMETRY.faults, INFO.faults bits: latched until CLEAR_FAULTS (or reset).", (
        ("DRIVE", 0x01, "a motor-driver write failed: halted (brakes on), the HAL keeps trying to "
                        "zero the drive; halting, START refused"),
        ("BUS", 0x02, "the I2C bus was found stuck and clocked free (bus_recoveries)"),
        ("RESET", 0x04, "booted after a watchdog or brown-out reset (INFO.reset_flags): halted; "
                        "halting, START refused"),
        ("UART", 0x08, "received bytes lost or garbled (uart_overruns, uart_frame_errors)"),
        ("EEPROM", 0x10, "the last SAVE_PARAMS did not read back equal (NAK EEPROM)"),
    )),
    Enum("RESET_FLAG", "INFO.reset_flags bits: the ATmega328P's MCUSR at boot.", (
        ("POWER_ON", 0x01, "power-on reset"),
        ("EXTERNAL", 0x02, "reset pin: the button, or the host opening the port (DTR)"),
        ("BROWN_OUT", 0x04, "supply dipped below the brown-out level"),
        ("WATCHDOG", 0x08, "the watchdog fired: the main loop stopped running"),
    )),
    Enum("PROTECTION", "INFO.protection: what keeps the drive off while the MCU is in reset.", (
        ("NONE", 0, "nothing: the PCA9685 keeps its last duty through an MCU reset"),
        ("PCA_OE", 1, "the PCA9685 OE pin is wired to an UNO pin with a pull-up: outputs off "
                      "until the firmware enables them"),
        ("HBRIDGE", 2, "H-bridge build: the PWM pin is an UNO pin (a pull-down keeps it low in "
                       "reset)"),
    )),
    Enum("LAW", "INFO.law_id: the control law compiled in (-DMAMR_LAW=MAMR_LAW_<name>). The "
         "law registry: a law is firmware/lib/mamr_core/mamr_law_<name>.c plus its line here.", (
        ("FUZZY", 0, "the paper's fuzzy table + Algorithm 1 (mamr_law_fuzzy.c)"),
        ("SMC", 1, "sliding-mode control: brakes switch on s = e_theta + tau de_theta + "
                   "sat(k e_y) (mamr_law_smc.c)"),
    )),
)

P = Param
PARAMS: tuple[Param, ...] = (
    P(0, "align_drive_mN", "mN", 4500, -20000, 20000, "constant drive force in ALIGN"),
    P(1, "kp_x_mN_per_m", "mN/m", 10000, 0, 20000, "APPROACH_X gain: F = kp * e_x"),
    P(2, "drive_max_mN", "mN", 8000, 0, 20000, "APPROACH_X saturation |F| <= max"),
    P(3, "drive_min_mN", "mN", 3000, 0, 20000,
      "APPROACH_X minimum |F| (keeps the motor out of its dead zone)"),
    P(4, "tol_y_um", "um", 30000, 0, 1000000, "convergence band on |e_y|"),
    P(5, "tol_theta_bam", "BAM", 546, 0, 16384, "convergence band on |e_theta| (546 = 3 deg)"),
    P(6, "tol_x_um", "um", 20000, 0, 1000000, "APPROACH_X -> PARKED when |e_x| <= tol_x"),
    P(7, "dwell_ms", "ms", 500, 0, 60000, "y and theta must stay converged this long"),
    P(8, "brake_on_raw", "raw", "MAMR_LUT_BRAKE_ON_RAW", 0, 32767,
      "Algorithm 1: |F| >= on engages a brake"),
    P(9, "brake_off_raw", "raw", "MAMR_LUT_BRAKE_OFF_RAW", 0, 32767,
      "Algorithm 1 hysteresis: an engaged brake releases when |F| < off "
      "(off >= on means no hysteresis)"),
    P(10, "timeout_ms", "ms", 250, 20, 5000, "no valid pose this long while driving -> SAFE"),
    P(11, "est_alpha_q8", "1/256", 192, 1, 255,
      "heading tracker (alpha-beta on the capture clock): heading gain alpha/256"),
    P(12, "goal_x_um", "um", 2300000, -100000000, 100000000, "goal x (world frame)"),
    P(13, "goal_y_um", "um", 0, -100000000, 100000000, "goal y (world frame)"),
    P(14, "goal_beta_bam", "BAM", 0, -32768, 32767, "goal heading beta"),
    P(15, "free_x", "bool", 0, 0, 1, "1 = PARKED once y and theta converge (x free)"),
    P(16, "parked_brakes", "bool", 1, 0, 1, "brakes in PARKED: 0 off (the paper), 1 on"),
    P(17, "est_beta_q16", "1/65536", 700, 0, 16384,
      "heading tracker: rate gain beta/65536 (rate += beta * residual / dt)"),
    P(18, "realign_max", "count", 3, 0, 255,
      "re-alignments allowed when the x approach ends outside park_tol_y / park_tol_theta; "
      "then HALTED"),
    P(19, "stall_ms", "ms", 4000, 0, 60000,
      "no-progress watchdog: driving this long without progress -> HALTED; 0 = off"),
    P(20, "stall_um", "um", 20000, 1000, 1000000,
      "no-progress watchdog: progress = the centre moved this far along x or y"),
    P(21, "park_tol_y_um", "um", 45000, 0, 1000000,
      "PARKED only with |e_y| <= this (wider than tol_y, the ALIGN gate, for the drift of "
      "the x approach)"),
    P(22, "park_tol_theta_bam", "BAM", 819, 0, 16384,
      "PARKED only with |e_theta| <= this (819 = 4.5 deg; wider than tol_theta)"),
    P(23, "est_coast_q8", "1/256", 128, 0, 256,
      "heading tracker's known input: share of the rate kept per pose while both brakes are "
      "released (the omni rollers stop a coasting turn); 256 = no model"),
    P(24, "smc_k_bam_per_m", "BAM/m", 20861, 0, 21000,
      "SMC surface slope k: s = e_theta + tau de_theta + sat(k e_y) (20861 = 2 rad/m)"),
    P(25, "smc_theta_max_bam", "BAM", 5461, 0, 16384,
      "SMC: |k e_y| saturates here, the steepest approach angle (5461 = 30 deg)"),
    P(26, "smc_tau_ms", "ms", 600, 0, 2000,
      "SMC: lead on the heading-rate estimate in s (the turn a brake leaves behind: yaw "
      "momentum, brake release and the tracker's lag)"),
    P(27, "smc_band_on_bam", "BAM", 910, 0, 16384,
      "SMC boundary layer: |s| >= on engages a brake (910 = 5 deg)"),
    P(28, "smc_band_off_bam", "BAM", 546, 0, 16384,
      "SMC hysteresis: an engaged brake releases when |s| < off (546 = 3 deg)"),
    P(29, "excite_max_mN", "mN", 0, 0, 32000,
      "EXCITE: largest |drive_mN| accepted; 0 = open-loop mode disarmed (EXCITE refused)"),
    P(30, "excite_max_ms", "ms", 3000, 100, 10000,
      "EXCITE: longest duration_ms one command may hold its outputs"),
    P(31, "speed_gain_mN_per_mm", "mN/mm", 20, 0, 1000,
      "drive speed loop: force added per mm the robot lags its reference path (driven at "
      "the reference speed); 0 = the mode's force alone, open loop"),
    P(32, "speed_trim_max_mN", "mN", 8000, 0, 20000,
      "drive speed loop: bound of the force it adds to or takes from the mode's force"),
    P(33, "vref_mm_s_per_N", "mm/s/N", 40, 0, 200,
      "drive speed loop: reference speed per N of the mode's force above vref_dead_mN (the "
      "nominal motor: 1 / damping, 40 = 25 N s/m)"),
    P(34, "vref_dead_mN", "mN", 1500, 0, 20000,
      "drive speed loop: the mode's force that gives zero reference speed (the nominal "
      "motor's stiction)"),
    P(35, "speed_settle_ms", "ms", 500, 0, 60000,
      "drive speed loop: integrates only once both brakes have been released this long (a "
      "brake slows the robot; the loop is for the motor's losses, not the brakes' drag)"),
    P(36, "steer_from_um", "um", 700000, 0, 100000000,
      "fuzzy law: beyond this |e_y| the approach to the goal line steepens (a goal far beside "
      "the robot is reached in less travel along its axis)"),
    P(37, "steer_bam_per_m", "BAM/m", 7282, 0, 20000,
      "fuzzy law: how fast the approach steepens per m of |e_y| beyond steer_from_um "
      "(7282 = 40 deg/m); 0 = the table's approach angle alone"),
    P(38, "steer_max_bam", "BAM", 10923, 0, 16384,
      "fuzzy law: the most the approach steepens (10923 = 60 deg; only goals more than "
      "1.575 m beside reach 35 deg and more)"),
    P(39, "pivot_trim_mN_per_s", "mN/s", 15000, 0, 20000,
      "braked pivot: force added per s the robot stays stuck (no progress, turning under "
      "2 deg/s) beyond half of stall_ms while a brake is on; zero again once it moves or turns "
      "or the brakes release; 0 = off"),
    P(40, "align_turn_back_um", "um", 1000000, 0, 10000000,
      "ALIGN turns back towards the goal once it has passed the goal's x by more than this "
      "along the goal axis (a slow alignment stays near the goal's x); 0 = off"),
    P(41, "yaw_damp_bam_s", "BAM/s", 0, 0, 16384,
      "fuzzy law's yaw damper: where Algorithm 1 brakes neither wheel and the yaw rate of the "
      "raw poses (low-passed over 0.131 s) carries e_theta back against F's side faster than "
      "this, brake the wheel that stops the turn; 0 = off (default: it costs brake switches on "
      "well-damped robots); 1820 = 10 deg/s for robots with low roller resistance"),
)

#: Poses with |x| or |y| beyond this are rejected (also keeps the fixed-point maths in range).
POSE_LIMIT_UM = 100000000

# --- mode sequence: every way the controller's MODE may change ------------------------------

@dataclass(frozen=True)
class ModeRule:
    """One transition of the mode sequence: in any of ``src``, ``event`` moves to ``dst``."""

    src: tuple[str, ...]  # MODE names
    event: str  # START, STOP, EXCITE (commands), TIMEOUT (poll), STEP (an accepted POSE's step)
    dst: str  # MODE name
    halt_reason: str  # HALT_REASON name the transition sets
    doc: str


_ANY_MODE = tuple(n for n, _v, _d in next(e for e in ENUMS if e.name == "MODE").values)
_DRIVING = ("ALIGN", "APPROACH_X", "EXCITE")

#: The mode sequence, written once. The C controller (mamr_ctrl.c), the float twin
#: (mamr_host.sil.engines), the fuzz harness's model (fuzz_core.c, through the generated
#: mamr_mode_step_next) and the protocol state-machine test's model are each checked against
#: it (tests/firmware/test_mode_rules.py); docs/architecture.md lists what to change together.
#: A STEP not listed keeps the mode.
MODE_RULES: tuple[ModeRule, ...] = (
    ModeRule(_ANY_MODE, "START", "ALIGN", "NONE",
             "START accepted (NAK FAULT while a halting fault is latched); attempts = 0"),
    ModeRule(_ANY_MODE, "STOP", "STOPPED", "NONE", "STOP always wins"),
    ModeRule(tuple(m for m in _ANY_MODE if m not in ("ALIGN", "APPROACH_X")), "EXCITE",
             "EXCITE", "NONE", "EXCITE accepted (armed, within excite_max_mN / excite_max_ms, no "
             "halting fault; NAK BUSY in ALIGN, APPROACH_X); outputs kept until the next step"),
    ModeRule(_DRIVING, "TIMEOUT", "SAFE", "NONE",
             "no accepted pose for timeout_ms (HAL clock), seen at the next poll"),
    ModeRule(("ALIGN",), "STEP", "APPROACH_X", "NONE",
             "|e_y| <= tol_y and |e_theta| <= tol_theta for dwell_ms (capture clock), free_x 0"),
    ModeRule(("ALIGN",), "STEP", "PARKED", "NONE", "the same convergence with free_x 1"),
    ModeRule(("APPROACH_X",), "STEP", "PARKED", "NONE",
             "|e_x| <= tol_x and |e_y|, |e_theta| inside park_tol_y, park_tol_theta"),
    ModeRule(("APPROACH_X",), "STEP", "ALIGN", "NONE",
             "|e_x| <= tol_x but outside the park tolerances, attempts < realign_max: "
             "attempts + 1, re-align"),
    ModeRule(("APPROACH_X",), "STEP", "HALTED", "GAVE_UP",
             "the same, with attempts = realign_max"),
    ModeRule(_DRIVING, "STEP", "HALTED", "NO_PROGRESS",
             "stall_ms > 0 and the pose moved less than stall_um for stall_ms (capture clock)"),
    ModeRule(("EXCITE",), "STEP", "STOPPED", "NONE",
             "the command held its duration_ms (capture clock) and no EXCITE replaced it"),
    ModeRule(("PARKED",), "STEP", "HALTED", "LEFT_PARK",
             "outside twice the park tolerances (and 2 tol_x unless free_x)"),
)


def mode_step_next(src: str) -> tuple[str, ...]:
    """The modes one control step may leave ``src`` in (itself first)."""
    out = [src]
    for r in MODE_RULES:
        if r.event == "STEP" and src in r.src and r.dst not in out:
            out.append(r.dst)
    return tuple(out)



# --- EEPROM image: magic u16, layout u16, params i32 x N, CRC-16 u16 (all LE) ---------------
EEPROM_MAGIC = 0x524D  # "MR" in little-endian byte order


def canonical() -> dict:
    """The definition as plain JSON-able data: what the hash covers and the host may dump."""
    return {
        "protocol_version": PROTOCOL_VERSION,
        "default_baud": DEFAULT_BAUD,
        "framing": {"delimiter": FRAME_DELIMITER, "header_len": FRAME_HEADER_LEN,
                    "crc_len": FRAME_CRC_LEN, "max_body": FRAME_MAX_BODY},
        "crc16": {"name": CRC16_NAME, "poly": CRC16_POLY, "init": CRC16_INIT,
                  "reflect": CRC16_REFLECT, "xorout": CRC16_XOROUT, "check": CRC16_CHECK},
        "messages": [{"name": m.name, "id": m.id, "direction": m.direction,
                      "fields": [[f.name, f.type, f.enum] for f in m.fields]}
                     for m in MESSAGES],
        "enums": [{"name": e.name, "values": [[n, v] for n, v, _ in e.values]} for e in ENUMS],
        "params": [param_layout_entry(p) for p in PARAMS],
        "pose_limit_um": POSE_LIMIT_UM,
        "eeprom_magic": EEPROM_MAGIC,
    }


def param_layout_entry(p: Param) -> list:
    """What of a parameter the EEPROM layout depends on (docs may change freely)."""
    return [p.id, p.name, p.unit, p.default, p.min, p.max]


def _digest(obj) -> bytes:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()).digest()


def protocol_hash() -> int:
    """32-bit digest of :func:`canonical` (reported by the firmware in INFO)."""
    return int.from_bytes(_digest(canonical())[:4], "little")


def eeprom_layout_hash() -> int:
    """16-bit digest of the parameter table: an image from another table is refused."""
    return int.from_bytes(_digest([param_layout_entry(p) for p in PARAMS])[:2], "little")


def eeprom_image_len() -> int:
    """Bytes of the EEPROM image: magic, layout hash, one int32 per parameter, CRC."""
    return 2 + 2 + 4 * len(PARAMS) + 2


@dataclass
class Problems:
    """Collects every inconsistency of the definition before anything is emitted."""

    items: list[str] = field(default_factory=list)

    def check(self, ok: bool, msg: str) -> None:
        if not ok:
            self.items.append(msg)


#: Field names that would break the generated C or the Arduino build (Arduino.h defines min/max).
_RESERVED = frozenset("auto break case char const continue default do double else enum extern "
                      "float for goto if inline int long register restrict return short signed "
                      "sizeof static struct switch typedef union unsigned void volatile while "
                      "bool class delete new operator private public template this min max abs "
                      "round".split())


def validate() -> list[str]:
    """Return a list of problems (empty when the definition is consistent)."""
    p = Problems()
    ids = [m.id for m in MESSAGES]
    p.check(len(ids) == len(set(ids)), "duplicate message id")
    p.check(len({m.name for m in MESSAGES}) == len(MESSAGES), "duplicate message name")
    enum_names = {e.name for e in ENUMS}
    for m in MESSAGES:
        p.check(0 < m.id < 256, f"message {m.name}: id {m.id} not in 1..255")
        p.check(m.direction in (H2R, R2H), f"message {m.name}: bad direction {m.direction!r}")
        p.check((m.id >= 0x80) == (m.direction == R2H),
                f"message {m.name}: robot->host ids are 0x80..0xFF, host->robot below")
        p.check(m.body_len <= FRAME_MAX_BODY,
                f"message {m.name}: body {m.body_len} B > FRAME_MAX_BODY {FRAME_MAX_BODY}")
        names = [f.name for f in m.fields]
        p.check(len(names) == len(set(names)), f"message {m.name}: duplicate field name")
        for f in m.fields:
            p.check(f.name not in _RESERVED,
                    f"message {m.name}.{f.name}: a C/C++ keyword or Arduino macro name")
            p.check(f.type in TYPES, f"message {m.name}.{f.name}: unknown type {f.type!r}")
            p.check(f.enum is None or f.enum in enum_names,
                    f"message {m.name}.{f.name}: enum {f.enum!r} is not defined")
    for i, prm in enumerate(PARAMS):
        p.check(prm.id == i, f"param {prm.name}: id {prm.id}, expected {i} (ids are dense)")
        p.check(-2**31 <= prm.min <= prm.max < 2**31, f"param {prm.name}: bad range")
        if isinstance(prm.default, int):
            p.check(prm.min <= prm.default <= prm.max,
                    f"param {prm.name}: default {prm.default} outside [{prm.min}, {prm.max}]")
        else:
            p.check(prm.default.startswith("MAMR_LUT_"),
                    f"param {prm.name}: symbolic default {prm.default!r} must be a LUT macro")
    by_name = {m.name: m for m in MESSAGES}
    full, compact = by_name.get("TELEMETRY"), by_name.get("TELEMETRY_COMPACT")
    p.check(full is not None and compact is not None and
            full.fields[:len(compact.fields)] == compact.fields and
            compact.body_len < full.body_len,
            "message TELEMETRY_COMPACT: must be TELEMETRY's first fields (the robot sends a "
            "prefix of the full body; the host carries the rest forward)")
    p.check(len(PARAMS) < 256, "more than 255 parameters")
    modes = {n for n, _v, _d in next(e for e in ENUMS if e.name == "MODE").values}
    reasons = {n for n, _v, _d in next(e for e in ENUMS if e.name == "HALT_REASON").values}
    p.check(len(modes) <= 16, "more than 16 modes (mamr_mode_step_next is a 16-bit mask)")
    for r in MODE_RULES:
        p.check(set(r.src) <= modes and r.dst in modes, f"mode rule {r}: unknown mode")
        p.check(r.event in ("START", "STOP", "EXCITE", "TIMEOUT", "STEP"),
                f"mode rule {r}: bad event")
        p.check(r.halt_reason in reasons, f"mode rule {r}: unknown halt reason")
        p.check((r.dst == "HALTED") == (r.halt_reason != "NONE"),
                f"mode rule {r}: HALTED exactly when a halt reason is set")
    return p.items


def main(argv: list[str] | None = None) -> int:
    """``python -m mamr_codegen.protocol``: regenerate (or ``--check``) header and doc tables."""
    from .protocol_emit import main as emit_main

    return emit_main(argv)


if __name__ == "__main__":
    raise SystemExit(main())
