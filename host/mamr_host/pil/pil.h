/*
 * mamr PIL harness: what its parts share. harness.c is the entry point and the protocol (its
 * head documents both); pil_uart.c, pil_twi.c and pil_io.c model the peripherals on top of
 * simavr's, each with an attach function called once after the firmware is loaded.
 */
#ifndef MAMR_PIL_H
#define MAMR_PIL_H

#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <errno.h>
#include <inttypes.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "sim_avr.h"
#include "sim_core.h" /* avr_sreg_set */
#include "sim_elf.h"
#include "sim_irq.h"
#include "sim_io.h"
#include "sim_cycle_timers.h"
#include "avr_extint.h"
#include "avr_ioport.h"
#include "avr_twi.h"
#include "avr_uart.h"
#include "avr_eeprom.h"


/* ATmega328P data-space addresses (datasheet, register summary). */
enum {
	REG_UCSR0A = 0xC0, REG_UCSR0B = 0xC1, REG_UCSR0C = 0xC2,
	REG_UBRR0L = 0xC4, REG_UBRR0H = 0xC5,
	BIT_U2X0 = 1, BIT_RXEN0 = 4, BIT_UCSZ02 = 2,
};

#define EM_AVR_MACHINE 83      /* ELF e_machine of Atmel AVR */
#define AVR5_ARCH 5            /* e_flags architecture of the ATmega328P (avr5) */
#define RX_HW_BUFFER 2         /* the 328P's receive buffer holds two unread bytes */
#define TXQ_SIZE 256           /* bytes on the TX wire at once: 2 suffice, this is slack */
#define MAX_PROFILED 8         /* functions whose calls PROFILE can time at once */

#define N_PWM 9                /* PWM-related registers polled (pil_io.c) */

typedef struct pca9685_t {
	int enabled;
	uint8_t addr7;          /* 7-bit bus address */
	uint8_t regs[256];
	uint8_t ptr;            /* register pointer */
	int selected;           /* addressed since the last START */
	int have_ptr;           /* first written byte (the pointer) already received */
} pca9685_t;

typedef struct tx_slot_t { avr_cycle_count_t done; uint8_t byte; } tx_slot_t;

typedef struct harness_t {
	avr_t *avr;
	FILE *out;              /* protocol stream (the original stdout) */
	elf_firmware_t fw;
	avr_uart_t *uart;       /* simavr's UART0 module: timing and RX FIFO live there */
	/* UART TX: bytes on the wire, reported when their stop bit is out */
	tx_slot_t txq[TXQ_SIZE];
	unsigned tx_head, tx_tail;
	avr_cycle_count_t tx_line_free;
	/* UART RX: host bytes not yet on the wire */
	uint8_t *rxq;
	size_t rx_len, rx_pos, rx_cap;
	int rx_busy;            /* a byte is being shifted in */
	uint8_t rx_byte;
	unsigned long rx_lost;
	/* GPIO: last reported level per port B, C, D and pin ('0', '1', 'Z') */
	char pin_level[3][8];
	/* PWM poll */
	avr_cycle_count_t pwm_period;
	uint16_t pwm_last[N_PWM];
	pca9685_t pca;
	/* injected bus faults (BUS command): the device is gone, or a slave holds SDA low */
	int bus_mode;           /* BUS_OK, BUS_GONE, BUS_STUCK */
	unsigned long bus_stuck_clocks; /* SCL pulses until a stuck slave lets go (0: never) */
	unsigned long bus_scl_pulses;   /* counted while stuck */
	unsigned long bus_scl_total;    /* every SCL pulse clocked by hand (bus recoveries) */
	/* EEPROM: simavr writes a cell at once; the chip takes 3.4 ms, with EEPE set meanwhile */
	avr_eeprom_t *eeprom;
	avr_cycle_count_t eempe_cycle;  /* when EEMPE was last set (it times out after 4 cycles) */
	int ee_fail_addr;       /* a worn cell: writes to it do not keep their value (-1: none) */
	unsigned long ee_writes;
	avr_irq_t *twi_in;
	avr_io_t *twi;          /* simavr's TWI module: the param of its state-machine timer */
	avr_cycle_count_t twi_msg_cycle;
	int twi_sla_w;          /* the last master byte was SLA+W: fix simavr's status code */
	unsigned long twi_stretched;
	/* function profiling: cycles from entry (CALL done) to return, per call, and how many of
	 * them went to interrupt handlers (isr_cycles, a running total, at entry) */
	struct { char name[64]; uint32_t entry; uint32_t ret; uint16_t sp; int active;
		avr_cycle_count_t start; avr_cycle_count_t isr_at_start; } prof[MAX_PROFILED];
	int nprof;
	/* the interrupt handler being run, while profiling: from its vector to its RETI */
	struct { int active; uint32_t ret; uint16_t sp; avr_cycle_count_t start; } isr;
	avr_cycle_count_t isr_cycles; /* all handlers' cycles so far */
	int strict_level_int;   /* keep simavr's per-cycle polling of low-level INT0/INT1 */
	/* run control */
	avr_io_t reset_watch;   /* our own IO module: simavr calls its reset() on every MCU reset */
	unsigned long resets;
	avr_cycle_count_t run_target;
	const char *stop_kinds;
	int stop_hit;
	avr_cycle_count_t sleep_cycles;
	int halted_reported;
} harness_t;

/* The one harness instance (the harness runs one MCU per process). */
extern harness_t H;

/* harness.c: protocol output and errors */
void pil_event(char kind, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
void pil_die(const char *fmt, ...) __attribute__((noreturn, format(printf, 1, 2)));
const avr_symbol_t *pil_find_symbol(const char *name);

/* pil_uart.c: UART0 at the firmware's baud rate */
void pil_uart_attach(avr_t *avr);
avr_cycle_count_t pil_uart_cycles_per_byte(avr_t *avr);
void pil_uart_rx_queue(const uint8_t *data, size_t n);
void pil_uart_after_reset(avr_t *avr);

/* pil_twi.c: TWI with datasheet timing and status codes, the emulated PCA9685 */
void pil_twi_attach(avr_t *avr);

enum { BUS_OK = 0, BUS_GONE = 1, BUS_STUCK = 2 };
void pil_bus_set(avr_t *avr, int mode, unsigned long clocks);
void pil_bus_scl_released(avr_t *avr);
void pil_eeprom_attach(avr_t *avr);

/* pil_io.c: GPIO, PWM registers, INT0/INT1 polling, function profiling */
void pil_gpio_attach(avr_t *avr);
void pil_gpio_refresh(void);
void pil_pwm_attach(avr_t *avr, avr_cycle_count_t period);
void pil_pwm_after_reset(avr_t *avr);
void pil_extint_attach(avr_t *avr);
void pil_extint_after_reset(avr_t *avr);
void pil_profile_check(avr_t *avr);
void pil_profile_after_reset(void);
void pil_cmd_profile(const char *name);

#endif
