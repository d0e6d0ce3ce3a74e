/*
 * mamr PIL harness: runs the real ATmega328P firmware ELF in libsimavr at 16 MHz and bridges it,
 * in lockstep, to a Python parent (mamr_host.pil.board.PilBoard).
 *
 * Built at run time by mamr_host.pil.build against Debian's libsimavr-dev (simavr 1.6).
 *
 * Usage: mamr-pil-harness [--mcu NAME] [--freq HZ] [--pca9685 ADDR7|off] [--pwm-poll CYCLES]
 *                         [--strict-level-int] ELF
 *
 * Protocol (ASCII lines; commands on stdin, replies and events on the original stdout; simavr's
 * own chatter is redirected to stderr so it can never corrupt the stream):
 *   startup       -> "HELLO mamr-pil 1 mcu=<name> freq=<hz> flash=<bytes>" or "ERR <msg>", exit 2
 *   RUN <cycle> [<stop-kinds>]  run until avr->cycle >= <cycle>, or right after the first event
 *                 whose kind letter is in <stop-kinds> (e.g. "UP"; "D" = a TX byte 0x00, the
 *                 end of a COBS frame); events stream out first, then
 *                 "OK <cycle> <target|event|halted> <running|sleeping|done|crashed>"
 *   RX <hex>      queue bytes for UART0 RX (sent back to back at the configured baud rate)
 *                 -> "OK <queued>"
 *   PEEK <addr> <n>  read n bytes of data space (hex addr) -> "OK <hex>"
 *   SYM <name>    address of an ELF symbol ("name*": first with that prefix)
 *                 -> "OK <hex addr> <flash|data>" or "ERR ..."
 *   PROFILE <fn>  time every later call of ELF function <fn> ("fn*": prefix) (F events)
 *                 -> "OK <hex addr>"
 *   PCA           all 256 emulated PCA9685 registers -> "OK <512 hex digits>"
 *   INFO          -> "OK cycle=<n> state=<s> pc=<hex> sleep_cycles=<n> rx_queued=<n> rx_lost=<n>
 *                    resets=<n> uart_cycles_per_byte=<n> twi_stretched=<n> pca9685=<on|off>"
 *   QUIT          -> "OK bye", exit 0
 * Events (cycle = decimal CPU cycle stamp; every stamp <= the cycle in the RUN reply that follows):
 *   U <cycle> <hh>            UART0 TX byte, stamped when its stop bit has left the pin
 *   R <cycle> <hh>            UART0 RX byte handed to the MCU (RXC raised: stop bit received)
 *   X <cycle> <hh> <why>      UART0 RX byte lost: "overrun" (two bytes already unread) or "rx_off"
 *   P <cycle> <port><bit> <0|1|Z>   GPIO level change of a pin of port B/C/D (Z = input)
 *   I <cycle> <aa> W <rr> <vv>  PCA9685 register write;  "R <rr> <vv>" a read;
 *   I <cycle> <aa> E          end (STOP) of a transaction to the emulated device;
 *   I <cycle> <aa> N          address <aa> (7-bit) not acknowledged: no such device on the bus
 *   W <cycle> <register> <value>  PWM register change (OCR0A..OCR2B, TCCR0A/1A/2A), polled
 *   F <cycle> <fn> <cycles>   a profiled function, called at <cycle>, returned <cycles> later
 *   S <cycle> <done|crashed> <pc hex>  the firmware halted (sleep with interrupts off / crash)
 *   S <cycle> reset <pc hex>  the MCU was reset (watchdog); the run goes on from the vector
 *
 * Fidelity notes: UART frames take exactly (1 + data + parity + stop) bit times from UBRR0/U2X0
 * both ways; TWI address and data bytes take 9 SCL periods from TWBR/TWPS (simavr's own
 * pacing is corrected), SLA+W ends with the datasheet's status 0x18/0x20 (simavr 1.6 says
 * 0x28/0x30, as for a data byte), and writing TWINT = 1 clears TWINT, so polled drivers work.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <inttypes.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_irq.h"
#include "sim_io.h"
#include "sim_cycle_timers.h"
#include "avr_extint.h"
#include "avr_ioport.h"
#include "avr_twi.h"
#include "avr_uart.h"

/* simavr declares the UART FIFO type in its header; the accessors are static inlines we define. */
DEFINE_FIFO(uint16_t, uart_fifo);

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

/* PWM-related registers polled for the H-bridge build. */
static const struct { const char *name; uint16_t lo, hi; } pwm_regs[] = {
	{ "TCCR0A", 0x44, 0 }, { "OCR0A", 0x47, 0 }, { "OCR0B", 0x48, 0 },
	{ "TCCR1A", 0x80, 0 }, { "OCR1A", 0x88, 0x89 }, { "OCR1B", 0x8A, 0x8B },
	{ "TCCR2A", 0xB0, 0 }, { "OCR2A", 0xB3, 0 }, { "OCR2B", 0xB4, 0 },
};
#define N_PWM (sizeof(pwm_regs) / sizeof(pwm_regs[0]))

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
	avr_irq_t *twi_in;
	avr_io_t *twi;          /* simavr's TWI module: the param of its state-machine timer */
	avr_cycle_count_t twi_msg_cycle;
	int twi_sla_w;          /* the last master byte was SLA+W: fix simavr's status code */
	unsigned long twi_stretched;
	/* function profiling: cycles from entry (CALL done) to return, per call */
	struct { char name[64]; uint32_t entry; uint32_t ret; uint16_t sp; int active;
		avr_cycle_count_t start; } prof[MAX_PROFILED];
	int nprof;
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

static harness_t H;

/* One line of the protocol; every event goes through here so the stop check is in one place. */
static void emit_event(char kind, const char *fmt, ...)
{
	va_list ap;
	fputc(kind, H.out);
	fputc(' ', H.out);
	va_start(ap, fmt);
	vfprintf(H.out, fmt, ap);
	va_end(ap);
	fputc('\n', H.out);
	if (H.stop_kinds && strchr(H.stop_kinds, kind))
		H.stop_hit = 1;
}

/* Fatal start-up error: one "ERR" line for the parent, the same on stderr for humans. */
static void die(const char *fmt, ...)
{
	char msg[1024];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(msg, sizeof msg, fmt, ap);
	va_end(ap);
	fprintf(H.out ? H.out : stdout, "ERR %s\n", msg);
	fflush(H.out ? H.out : stdout);
	fprintf(stderr, "mamr-pil-harness: %s\n", msg);
	exit(2);
}

/* simavr logs to stdout by default: route everything to stderr, prefixed. */
static void harness_logger(avr_t *avr, const int level, const char *fmt, va_list ap)
{
	(void)avr;
	if (level > LOG_WARNING)
		return;
	fputs("simavr: ", stderr);
	vfprintf(stderr, fmt, ap);
}

/* Replace simavr's wall-clock throttling while the CPU sleeps: we want simulated time only. */
static void harness_sleep(avr_t *avr, avr_cycle_count_t how_long)
{
	(void)avr;
	(void)how_long;
}

/* ------------------------------------------------------------------ UART timing */

/* Cycles one UART0 frame takes on the wire, from UBRR0, U2X0 and the frame format. */
static avr_cycle_count_t uart_cycles_per_byte(avr_t *avr)
{
	uint32_t ubrr = avr->data[REG_UBRR0L] | ((avr->data[REG_UBRR0H] & 0x0F) << 8);
	uint32_t per_bit = (ubrr + 1) * ((avr->data[REG_UCSR0A] & (1 << BIT_U2X0)) ? 8 : 16);
	uint8_t c = avr->data[REG_UCSR0C];
	int size = ((c >> 1) & 3) | ((avr->data[REG_UCSR0B] & (1 << BIT_UCSZ02)) ? 4 : 0);
	static const int data_bits[8] = { 5, 6, 7, 8, 8, 8, 8, 9 };
	int parity = ((c >> 4) & 3) ? 1 : 0;
	int stop = (c & (1 << 3)) ? 2 : 1;
	return per_bit * (avr_cycle_count_t)(1 + data_bits[size] + parity + stop);
}

/* Find simavr's UART0 module in the IO list (its avr_io_t is the struct's first member). */
static avr_uart_t *find_uart0(avr_t *avr)
{
	for (avr_io_t *io = avr->io_port; io; io = io->next) {
		if (io->kind && strcmp(io->kind, "uart") == 0 && ((avr_uart_t *)io)->name == '0')
			return (avr_uart_t *)io;
	}
	return NULL;
}

/* ------------------------------------------------------------------ UART TX */

/* Timer: report every TX byte whose stop bit has left the pin by `when`. */
static avr_cycle_count_t tx_done_timer(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)avr;
	(void)param;
	while (H.tx_tail != H.tx_head && H.txq[H.tx_tail % TXQ_SIZE].done <= when) {
		tx_slot_t *s = &H.txq[H.tx_tail % TXQ_SIZE];
		emit_event('U', "%" PRIu64 " %02x", (uint64_t)s->done, s->byte);
		/* stop kind 'D': a frame delimiter (0x00 ends every COBS frame) has been sent */
		if (s->byte == 0x00 && H.stop_kinds && strchr(H.stop_kinds, 'D'))
			H.stop_hit = 1;
		H.tx_tail++;
	}
	return H.tx_tail != H.tx_head ? H.txq[H.tx_tail % TXQ_SIZE].done : 0;
}

/* The firmware wrote UDR0: the byte starts when the shift register is free (UDR buffers one). */
static void uart_tx_hook(avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	(void)param;
	avr_t *avr = H.avr;
	avr_cycle_count_t cpb = uart_cycles_per_byte(avr);
	/* simavr 1.6 counts a parity bit that 8N1 does not have; correct its TX pacing (the
	 * cycle timer that raises UDRE is registered right after this hook returns). */
	if (H.uart)
		H.uart->cycles_per_byte = cpb;
	avr_cycle_count_t start = avr->cycle > H.tx_line_free ? avr->cycle : H.tx_line_free;
	H.tx_line_free = start + cpb;
	if (H.tx_head - H.tx_tail >= TXQ_SIZE) {
		fprintf(stderr, "mamr-pil-harness: TX queue overflow, byte %02x dropped\n", value & 0xFF);
		return;
	}
	int was_empty = H.tx_head == H.tx_tail;
	H.txq[H.tx_head % TXQ_SIZE] = (tx_slot_t){ .done = H.tx_line_free, .byte = value & 0xFF };
	H.tx_head++;
	if (was_empty)
		avr_cycle_timer_register(avr, H.tx_line_free - avr->cycle, tx_done_timer, NULL);
}

/* ------------------------------------------------------------------ UART RX */

static avr_cycle_count_t rx_bit_timer(avr_t *avr, avr_cycle_count_t when, void *param);

/* Put the next host byte on the RX wire; it reaches the MCU one frame time later. */
static void rx_start_next(avr_t *avr, avr_cycle_count_t delay_from_now)
{
	if (H.rx_busy || H.rx_pos >= H.rx_len)
		return;
	H.rx_busy = 1;
	H.rx_byte = H.rxq[H.rx_pos++];
	avr_cycle_timer_register(avr, delay_from_now + uart_cycles_per_byte(avr), rx_bit_timer, NULL);
}

/* Timer: a byte's stop bit has arrived. Deliver it the way the hardware does: into the receive
 * buffer (at most two unread bytes, a third is an overrun) with RXC raised. simavr's own RX
 * pump is bypassed because it keeps RXC raised for every queued byte, which would hand bytes to
 * the firmware before they have finished arriving. */
static avr_cycle_count_t rx_bit_timer(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)param;
	avr_uart_t *u = H.uart;
	uint8_t b = H.rx_byte;
	H.rx_busy = 0;
	if (!(avr->data[REG_UCSR0B] & (1 << BIT_RXEN0))) {
		H.rx_lost++;
		emit_event('X', "%" PRIu64 " %02x rx_off", (uint64_t)when, b);
	} else if (uart_fifo_get_read_size(&u->input) >= RX_HW_BUFFER) {
		H.rx_lost++;
		emit_event('X', "%" PRIu64 " %02x overrun", (uint64_t)when, b);
	} else {
		uart_fifo_write(&u->input, b);
		/* simavr's UDR read throttles "too fast" reads relative to these two fields */
		u->rxc_raise_time = when;
		u->rx_cnt = 0;
		avr_raise_interrupt(avr, &u->rxc);
		emit_event('R', "%" PRIu64 " %02x", (uint64_t)when, b);
	}
	if (H.rx_pos < H.rx_len) {
		/* back to back: the next start bit follows this stop bit */
		H.rx_busy = 1;
		H.rx_byte = H.rxq[H.rx_pos++];
		return when + uart_cycles_per_byte(avr);
	}
	H.rx_pos = H.rx_len = 0;
	return 0;
}

/* Append host bytes to the RX queue and start the wire if it is idle. */
static void rx_queue(const uint8_t *data, size_t n)
{
	if (H.rx_pos > 0 && H.rx_pos == H.rx_len)
		H.rx_pos = H.rx_len = 0;
	if (H.rx_len + n > H.rx_cap) {
		size_t cap = H.rx_cap ? H.rx_cap : 256;
		while (cap < H.rx_len + n)
			cap *= 2;
		H.rxq = realloc(H.rxq, cap);
		if (!H.rxq)
			die("out of memory for the RX queue");
		H.rx_cap = cap;
	}
	memcpy(H.rxq + H.rx_len, data, n);
	H.rx_len += n;
	rx_start_next(H.avr, 0);
}

/* ------------------------------------------------------------------ GPIO */

/* Any PORT/DDR change of port B/C/D: report the pins whose visible level changed. */
static void gpio_hook(avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	(void)value;
	static const struct { char name; uint16_t port, ddr; } ports[3] = {
		{ 'B', 0x25, 0x24 }, { 'C', 0x28, 0x27 }, { 'D', 0x2B, 0x2A },
	};
	int i = (int)(intptr_t)param;
	uint8_t port = H.avr->data[ports[i].port], ddr = H.avr->data[ports[i].ddr];
	for (int bit = 0; bit < 8; bit++) {
		char level = (ddr >> bit) & 1 ? (char)('0' + ((port >> bit) & 1)) : 'Z';
		if (level != H.pin_level[i][bit]) {
			H.pin_level[i][bit] = level;
			emit_event('P', "%" PRIu64 " %c%d %c", (uint64_t)H.avr->cycle, ports[i].name, bit,
					level);
		}
	}
}

/* ------------------------------------------------------------------ PWM registers */

static uint16_t pwm_read(int i)
{
	uint16_t v = H.avr->data[pwm_regs[i].lo];
	if (pwm_regs[i].hi)
		v |= (uint16_t)H.avr->data[pwm_regs[i].hi] << 8;
	return v;
}

/* Timer: report PWM registers that changed since the last poll (resolution = poll period). */
static avr_cycle_count_t pwm_poll_timer(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)avr;
	(void)param;
	for (size_t i = 0; i < N_PWM; i++) {
		uint16_t v = pwm_read((int)i);
		if (v != H.pwm_last[i]) {
			H.pwm_last[i] = v;
			emit_event('W', "%" PRIu64 " %s %u", (uint64_t)when, pwm_regs[i].name, v);
		}
	}
	return when + H.pwm_period;
}

/* ------------------------------------------------------------------ PCA9685 on TWI */

/* PCA9685 power-on register values (datasheet section 7.3). */
static void pca_reset(pca9685_t *p)
{
	memset(p->regs, 0, sizeof p->regs);
	p->regs[0x00] = 0x11;                   /* MODE1: SLEEP | ALLCALL */
	p->regs[0x01] = 0x04;                   /* MODE2: OUTDRV */
	p->regs[0x02] = 0xE2;                   /* SUBADR1..3, ALLCALLADR */
	p->regs[0x03] = 0xE4;
	p->regs[0x04] = 0xE8;
	p->regs[0x05] = 0xE0;
	for (int led = 0; led < 16; led++)
		p->regs[0x06 + 4 * led + 3] = 0x10; /* LEDn_OFF_H: full off */
	p->regs[0xFD] = 0x10;                   /* ALL_LED_OFF_H */
	p->regs[0xFE] = 0x1E;                   /* PRE_SCALE: 200 Hz */
}

/* Next register after an access: auto-increment only when MODE1.AI is set. */
static void pca_advance(pca9685_t *p)
{
	if (!(p->regs[0x00] & 0x20))
		return;
	if (p->ptr == 0x45)
		p->ptr = 0x00;      /* LED15_OFF_H wraps to MODE1 */
	else
		p->ptr++;
}

/* Runs after simavr's own TWCR handler (simavr chains a second handler behind the first).
 * The datasheet: writing a one to TWINT clears it. simavr 1.6 stores the one, so a polled
 * driver would see "done" at once, with the previous status; interrupt-driven Wire never
 * looks. simavr sets TWINT again from its state timer when the bus action really completes. */
static void twcr_write_hook(avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
	(void)addr;
	(void)param;
	avr_twi_t *twi = (avr_twi_t *)H.twi;
	if (twi && (v & (1 << 7)) && avr_regbit_get(avr, twi->twi.raised)) {
		avr_clear_interrupt(avr, &twi->twi);
		avr_regbit_clear(avr, twi->twi.raised);  /* TWINT is "sticky": not cleared above */
	}
}

/* The master sent an address byte for writing (SLA+W). */
static int m_sla_w(uint32_t value)
{
	avr_twi_msg_irq_t m;
	m.u.v = value;
	return (m.u.twi.msg & TWI_COND_START) && m.u.twi.addr != 0 && !(m.u.twi.addr & 1);
}

/* simavr 1.6 reports SLA+W as a data byte: status 0x28/0x30 (data ACK/NACK) where the
 * datasheet (table 22-2) has 0x18/0x20. Arduino's Wire treats both alike; a polled driver that
 * checks for 0x18 would give up. Put the datasheet's code in TWSR before the firmware reads it. */
static avr_cycle_count_t twi_status_fix_timer(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)when;
	(void)param;
	uint8_t sr = avr->data[0xB9], status = sr & 0xF8;
	if (status == 0x28 || status == 0x30)
		avr->data[0xB9] = (uint8_t)((sr & 0x07) | (status == 0x28 ? 0x18 : 0x20));
	return 0;
}

/* simavr 1.6 paces each TWI byte (8 bits + ACK) at one microsecond per bit, whatever TWBR
 * says: a 100 kHz bus would run ten times too fast and the firmware's blocking Wire calls would
 * look cheap (and SLA+W is answered in zero time). Right after simavr schedules its "byte
 * done" timer, move it to the real bus time: 9 SCL periods of (16 + 2 * TWBR * 4^TWPS) CPU
 * cycles (datasheet, 22.5.2). */
static avr_cycle_count_t twi_stretch_timer(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)when;
	(void)param;
	const avr_cycle_count_t simavr_byte = 9ull * avr->frequency / 1000000ull;
	uint32_t div = 16u + 2u * avr->data[0xB8] * (1u << (2 * (avr->data[0xB9] & 3)));
	for (avr_cycle_timer_slot_p t = avr->cycle_timers.timer; t; t = t->next) {
		avr_cycle_count_t delay = t->when - H.twi_msg_cycle;
		/* simavr 1.6 answers SLA+W at once and other bytes after 9 us */
		if (t->param != H.twi || (delay != 0 && delay != simavr_byte))
			continue;
		avr_cycle_timer_t fn = t->timer;
		avr_cycle_count_t due = H.twi_msg_cycle + 9ull * div;
		avr_cycle_timer_cancel(avr, fn, H.twi);
		avr_cycle_timer_register(avr, due > avr->cycle ? due - avr->cycle : 0, fn, H.twi);
		/* registered second for the same cycle, so it runs right after simavr's */
		if (H.twi_sla_w)
			avr_cycle_timer_register(avr, due > avr->cycle ? due - avr->cycle : 0,
					twi_status_fix_timer, NULL);
		H.twi_stretched++;
		break;
	}
	return 0;
}

/* The master drove the bus: answer as a PCA9685 would (the ACK must be raised synchronously). */
static void twi_hook(avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	(void)param;
	/* simavr registers its byte timer after this hook returns, in this same instruction. A
	 * timer registered now for "now" runs first among equals (simavr keeps them in
	 * registration order), right after the instruction, and finds simavr's timer in place. */
	H.twi_msg_cycle = H.avr->cycle;
	H.twi_sla_w = m_sla_w(value);
	avr_cycle_timer_register(H.avr, 0, twi_stretch_timer, NULL);
	pca9685_t *p = &H.pca;
	avr_twi_msg_irq_t m;
	m.u.v = value;
	uint8_t msg = m.u.twi.msg, addr = m.u.twi.addr, data = m.u.twi.data;
	uint64_t now = H.avr->cycle;

	if (msg & TWI_COND_STOP) {
		if (p->selected)
			emit_event('I', "%" PRIu64 " %02x E", now, p->addr7);
		p->selected = 0;
	}
	if (msg & TWI_COND_START) {
		p->selected = 0;
		if (addr == 0)
			return;         /* bare START condition: the address byte follows */
		if (p->enabled && (addr >> 1) == p->addr7) {
			p->selected = 1;
			p->have_ptr = 0;
			avr_raise_irq(H.twi_in, avr_twi_irq_msg(TWI_COND_ACK, addr, 1));
		} else {
			emit_event('I', "%" PRIu64 " %02x N", now, addr >> 1);
		}
		return;
	}
	if (!p->selected)
		return;
	if (msg & TWI_COND_WRITE) {
		avr_raise_irq(H.twi_in, avr_twi_irq_msg(TWI_COND_ACK, addr, 1));
		if (!p->have_ptr) {
			p->ptr = data;
			p->have_ptr = 1;
			return;
		}
		uint8_t reg = p->ptr;
		p->regs[reg] = data;
		emit_event('I', "%" PRIu64 " %02x W %02x %02x", now, p->addr7, reg, data);
		pca_advance(p);
	} else if (msg & TWI_COND_READ) {
		uint8_t reg = p->ptr;
		avr_raise_irq(H.twi_in, avr_twi_irq_msg(TWI_COND_READ, addr, p->regs[reg]));
		emit_event('I', "%" PRIu64 " %02x R %02x %02x", now, p->addr7, reg, p->regs[reg]);
		pca_advance(p);
	}
}

/* ------------------------------------------------------------------ INT0/INT1 */

/* simavr polls a low INT0/INT1 pin every single cycle while its sense control is "low level"
 * (ISC = 00, the reset value), even with the interrupt disabled in EIMSK: a firmware that just
 * drives PD2 or PD3 low as an output runs three times slower. Unless --strict-level-int asks
 * for it, INT0/INT1 low level fires once per falling edge instead (firmware that holds a
 * level-triggered INTx low and expects it to fire again and again needs the flag). */
static void extint_relax(avr_t *avr)
{
	if (H.strict_level_int)
		return;
	for (uint8_t i = 0; i < 2; i++)
		avr_extint_set_strict_lvl_trig(avr, i, 0);
}

/* Timer: after a reset, once simavr's extint reset has switched strict polling back on. */
static avr_cycle_count_t extint_relax_timer(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)when;
	(void)param;
	extint_relax(avr);
	return 0;
}

/* ------------------------------------------------------------------ MCU reset */

static avr_cycle_count_t target_timer(avr_t *avr, avr_cycle_count_t when, void *param);

/* simavr reset the MCU (watchdog, or a jump through the reset vector is not one): it cleared
 * every IO register without raising IRQs and cancelled all cycle timers, ours included. */
static void reset_hook(avr_io_t *io)
{
	(void)io;
	avr_t *avr = H.avr;
	H.resets++;
	emit_event('S', "%" PRIu64 " reset %x", (uint64_t)avr->cycle, (unsigned)avr->pc);
	for (int i = 0; i < 3; i++)
		gpio_hook(NULL, 0, (void *)(intptr_t)i);     /* outputs fall back to inputs */
	H.tx_tail = H.tx_head;                           /* frames on the wire are cut off */
	H.tx_line_free = avr->cycle;
	if (H.rx_busy) {                                 /* the byte being received is lost */
		H.rx_busy = 0;
		H.rx_lost++;
		emit_event('X', "%" PRIu64 " %02x reset", (uint64_t)avr->cycle, H.rx_byte);
		rx_start_next(avr, 0);
	}
	if (H.pwm_period)
		avr_cycle_timer_register(avr, H.pwm_period, pwm_poll_timer, NULL);
	avr_cycle_timer_register(avr, 0, extint_relax_timer, NULL);
	if (H.run_target > avr->cycle)
		avr_cycle_timer_register(avr, H.run_target - avr->cycle, target_timer, NULL);
}

/* ------------------------------------------------------------------ loading */

/* Check the file is an AVR ELF for the avr5 core before simavr sees it, for a clear message. */
static void check_elf(const char *path)
{
	unsigned char hdr[52];
	FILE *f = fopen(path, "rb");
	if (!f)
		die("cannot open firmware ELF %s: %s", path, strerror(errno));
	size_t n = fread(hdr, 1, sizeof hdr, f);
	fclose(f);
	if (n < sizeof hdr || memcmp(hdr, "\x7f" "ELF", 4) != 0)
		die("%s is not an ELF file (build the firmware with avr-gcc, -mmcu=atmega328p)", path);
	unsigned machine = hdr[18] | (hdr[19] << 8);
	if (hdr[4] != 1 || machine != EM_AVR_MACHINE)
		die("%s is an ELF for machine %u, not an AVR (83): wrong compiler?", path, machine);
	uint32_t flags = hdr[36] | (hdr[37] << 8) | (hdr[38] << 16) | ((uint32_t)hdr[39] << 24);
	if ((flags & 0x7F) != AVR5_ARCH)
		die("%s is built for AVR architecture avr%u, the ATmega328P is avr5 "
				"(wrong -mmcu?)", path, (unsigned)(flags & 0x7F));
}

static void load_firmware(const char *path, const char *mcu, uint32_t freq)
{
	check_elf(path);
	if (elf_read_firmware(path, &H.fw) != 0)
		die("simavr could not read firmware ELF %s", path);
	if (H.fw.mmcu[0] && strcmp(H.fw.mmcu, mcu) != 0)
		die("%s declares MCU %s (.mmcu section), the harness simulates %s", path, H.fw.mmcu, mcu);
	H.avr = avr_make_mcu_by_name(mcu);
	if (!H.avr)
		die("simavr does not know MCU %s", mcu);
	if (H.fw.flashsize > H.avr->flashend + 1u)
		die("%s needs %u bytes of flash, the %s has %u", path, H.fw.flashsize, mcu,
				H.avr->flashend + 1u);
	avr_init(H.avr);
	H.fw.frequency = freq;  /* the ELF rarely carries it; the UNO's crystal decides */
	avr_load_firmware(H.avr, &H.fw);
	H.avr->frequency = freq;
	H.avr->log = LOG_WARNING;
	H.avr->sleep = harness_sleep;
}

/* Wire the harness to simavr's UART0, GPIO ports, TWI and the PWM poll. */
static void attach_peripherals(avr_cycle_count_t pwm_period)
{
	avr_t *avr = H.avr;
	uint32_t flags = 0;  /* no usleep() on RX polling, no console echo of UART bytes */
	avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
	H.uart = find_uart0(avr);
	if (!H.uart)
		die("simavr's %s model has no UART0", avr->mmcu);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
			uart_tx_hook, NULL);

	static const char port_names[3] = { 'B', 'C', 'D' };
	for (int i = 0; i < 3; i++) {
		memset(H.pin_level[i], 'Z', 8);  /* reset: every pin is an input */
		for (int irq = IOPORT_IRQ_PIN0; irq <= IOPORT_IRQ_PIN7; irq++)
			avr_irq_register_notify(
					avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(port_names[i]), irq),
					gpio_hook, (void *)(intptr_t)i);
		/* The per-pin IRQs alone miss writes: a timer's compare output raises them too, and
		 * simavr drops a raise that repeats the IRQ's last value -- so a PORT write that clears
		 * a pin the timer already "cleared" would go unseen. The register IRQs see every write. */
		static const int whole_port[] = { IOPORT_IRQ_DIRECTION_ALL, IOPORT_IRQ_REG_PORT,
				IOPORT_IRQ_PIN_ALL };
		for (size_t k = 0; k < sizeof whole_port / sizeof whole_port[0]; k++)
			avr_irq_register_notify(
					avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(port_names[i]), whole_port[k]),
					gpio_hook, (void *)(intptr_t)i);
	}

	H.twi_in = avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT);
	avr_irq_t *twi_out = avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT);
	if (!H.twi_in || !twi_out)
		die("simavr's %s model has no TWI", avr->mmcu);
	avr_irq_register_notify(twi_out, twi_hook, NULL);
	for (avr_io_t *io = avr->io_port; io; io = io->next)
		if (io->kind && strcmp(io->kind, "twi") == 0)
			H.twi = io;
	if (H.twi)
		avr_register_io_write(avr, ((avr_twi_t *)H.twi)->r_twcr, twcr_write_hook, NULL);
	pca_reset(&H.pca);

	H.pwm_period = pwm_period;
	for (size_t i = 0; i < N_PWM; i++)
		H.pwm_last[i] = pwm_read((int)i);
	if (pwm_period)
		avr_cycle_timer_register(avr, pwm_period, pwm_poll_timer, NULL);

	extint_relax(avr);

	/* registered after avr_init()'s own reset, so it only sees resets during the run */
	H.reset_watch = (avr_io_t){ .kind = "mamr-pil-reset-watch", .reset = reset_hook };
	avr_register_io(avr, &H.reset_watch);
}

/* ------------------------------------------------------------------ function profiling */

/* Stack pointer and the return address on top of the stack (a 2-byte PC on the avr5 core). */
static uint16_t avr_sp(const avr_t *avr)
{
	return avr->data[0x5D] | (avr->data[0x5E] << 8);
}

/* After each instruction: a profiled function was entered or returned. An interrupt taken right
 * at the CALL or the RET shifts that edge by the ISR's length: the ISR's cost is in the call. */
static void profile_check(avr_t *avr)
{
	for (int i = 0; i < H.nprof; i++) {
		typeof(H.prof[0]) *f = &H.prof[i];
		if (!f->active && avr->pc == f->entry) {
			uint16_t sp = avr_sp(avr);
			f->ret = 2u * ((uint32_t)avr->data[sp + 1] << 8 | avr->data[sp + 2]);
			f->sp = sp;
			f->start = avr->cycle;
			f->active = 1;
		} else if (f->active && avr->pc == f->ret && avr_sp(avr) == f->sp + 2) {
			f->active = 0;
			emit_event('F', "%" PRIu64 " %s %" PRIu64, (uint64_t)f->start, f->name,
					(uint64_t)(avr->cycle - f->start));
		}
	}
}

/* An ELF symbol by name; "name*" takes the first whose name starts with "name" (LTO renames
 * local functions to e.g. mamr_lut_locate.lto_priv.90, with a suffix that changes per build). */
static const avr_symbol_t *find_symbol(const char *name)
{
	size_t n = strlen(name);
	int prefix = n > 1 && name[n - 1] == '*';
	for (uint32_t i = 0; i < H.fw.symbolcount; i++) {
		const avr_symbol_t *s = H.fw.symbol[i];
		if (s && (prefix ? strncmp(s->symbol, name, n - 1) == 0 : strcmp(s->symbol, name) == 0))
			return s;
	}
	return NULL;
}

/* PROFILE <function>: time every later call of a function (by ELF symbol). */
static void cmd_profile(const char *name)
{
	const avr_symbol_t *sym = find_symbol(name);
	if (!sym || sym->addr >= 0x800000) {
		fprintf(H.out, "ERR no function %s in the ELF (inlined? mark it noinline)\n", name);
		return;
	}
	for (int i = 0; i < H.nprof; i++)
		if (H.prof[i].entry == sym->addr) {
			fprintf(H.out, "OK %x\n", sym->addr);
			return;
		}
	if (H.nprof == MAX_PROFILED) {
		fprintf(H.out, "ERR at most %d functions can be profiled\n", MAX_PROFILED);
		return;
	}
	typeof(H.prof[0]) *f = &H.prof[H.nprof++];
	memset(f, 0, sizeof *f);
	snprintf(f->name, sizeof f->name, "%s", name);
	f->entry = sym->addr;
	fprintf(H.out, "OK %x\n", sym->addr);
}

/* ------------------------------------------------------------------ commands */

static const char *state_name(int state)
{
	switch (state) {
	case cpu_Sleeping: return "sleeping";
	case cpu_Done: return "done";
	case cpu_Crashed: return "crashed";
	default: return "running";
	}
}

static int halted(void)
{
	return H.avr->state == cpu_Done || H.avr->state == cpu_Crashed;
}

/* Timer at the RUN target: bounds a sleeping CPU's jump to the next timer. */
static avr_cycle_count_t target_timer(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)avr;
	(void)when;
	(void)param;
	return 0;
}

/* RUN: the tight loop. Events are produced by the hooks as the CPU runs. */
static void cmd_run(avr_cycle_count_t target, const char *stop_kinds)
{
	avr_t *avr = H.avr;
	H.stop_kinds = stop_kinds && *stop_kinds ? stop_kinds : NULL;
	H.stop_hit = 0;
	H.run_target = target;
	if (target > avr->cycle && !halted())
		avr_cycle_timer_register(avr, target - avr->cycle, target_timer, NULL);
	while (avr->cycle < target && !H.stop_hit && !halted()) {
		avr_cycle_count_t before = avr->cycle;
		avr_run(avr);
		if (H.nprof)
			profile_check(avr);
		if (avr->state == cpu_Sleeping)
			H.sleep_cycles += avr->cycle - before;
	}
	avr_cycle_timer_cancel(avr, target_timer, NULL);
	H.run_target = 0;
	H.stop_kinds = NULL;
	const char *reason = "target";
	if (halted()) {
		reason = "halted";
		if (!H.halted_reported) {
			H.halted_reported = 1;
			fprintf(H.out, "S %" PRIu64 " %s %x\n", (uint64_t)avr->cycle,
					state_name(avr->state), (unsigned)avr->pc);
		}
	} else if (H.stop_hit) {
		reason = "event";
	}
	fprintf(H.out, "OK %" PRIu64 " %s %s\n", (uint64_t)avr->cycle, reason,
			state_name(avr->state));
}

static int hex_value(int c)
{
	if (c >= '0' && c <= '9') return c - '0';
	if (c >= 'a' && c <= 'f') return c - 'a' + 10;
	if (c >= 'A' && c <= 'F') return c - 'A' + 10;
	return -1;
}

static void cmd_rx(const char *hex)
{
	size_t n = strlen(hex);
	if (n % 2) {
		fprintf(H.out, "ERR RX needs an even number of hex digits\n");
		return;
	}
	uint8_t *buf = malloc(n / 2 + 1);
	for (size_t i = 0; i < n / 2; i++) {
		int hi = hex_value(hex[2 * i]), lo = hex_value(hex[2 * i + 1]);
		if (hi < 0 || lo < 0) {
			free(buf);
			fprintf(H.out, "ERR RX: bad hex digit at %zu\n", 2 * i);
			return;
		}
		buf[i] = (uint8_t)(hi << 4 | lo);
	}
	rx_queue(buf, n / 2);
	free(buf);
	fprintf(H.out, "OK %zu\n", H.rx_len - H.rx_pos + (size_t)H.rx_busy);
}

static void cmd_peek(unsigned long addr, unsigned long n)
{
	if (addr > H.avr->ramend || n > H.avr->ramend + 1ul - addr) {
		fprintf(H.out, "ERR PEEK %#lx+%lu is outside data space (RAMEND %#x)\n", addr, n,
				H.avr->ramend);
		return;
	}
	fputs("OK ", H.out);
	for (unsigned long i = 0; i < n; i++)
		fprintf(H.out, "%02x", H.avr->data[addr + i]);
	fputc('\n', H.out);
}

static void cmd_sym(const char *name)
{
	const avr_symbol_t *s = find_symbol(name);
	if (!s)
		fprintf(H.out, "ERR no symbol %s in the ELF\n", name);
	else if (s->addr >= 0x800000 && s->addr < 0x810000)
		/* avr-ld puts data space at 0x800000 in the ELF's address space */
		fprintf(H.out, "OK %x data\n", s->addr - 0x800000);
	else
		fprintf(H.out, "OK %x flash\n", s->addr);
}

static void cmd_info(void)
{
	fprintf(H.out, "OK cycle=%" PRIu64 " state=%s pc=%x sleep_cycles=%" PRIu64
			" rx_queued=%zu rx_lost=%lu resets=%lu uart_cycles_per_byte=%" PRIu64 " twi_stretched=%lu pca9685=%s\n",
			(uint64_t)H.avr->cycle, state_name(H.avr->state), (unsigned)H.avr->pc,
			(uint64_t)H.sleep_cycles, H.rx_len - H.rx_pos + (size_t)H.rx_busy, H.rx_lost,
			H.resets, (uint64_t)uart_cycles_per_byte(H.avr), H.twi_stretched, H.pca.enabled ? "on" : "off");
}

/* Read commands until QUIT or EOF (the parent went away). */
static void command_loop(void)
{
	char *line = NULL;
	size_t cap = 0;
	ssize_t len;
	while ((len = getline(&line, &cap, stdin)) >= 0) {
		while (len > 0 && (line[len - 1] == '\n' || line[len - 1] == '\r'))
			line[--len] = 0;
		char cmd[16] = "", arg1[256] = "", arg2[64] = "";
		char *rest = NULL;
		int n = sscanf(line, "%15s %255s %63s", cmd, arg1, arg2);
		if (n <= 0)
			continue;
		if (strcmp(cmd, "RUN") == 0 && n >= 2) {
			cmd_run(strtoull(arg1, NULL, 10), n >= 3 ? arg2 : NULL);
		} else if (strcmp(cmd, "RX") == 0) {
			rest = line + 2;
			while (*rest == ' ')
				rest++;
			cmd_rx(rest);
		} else if (strcmp(cmd, "PEEK") == 0 && n == 3) {
			cmd_peek(strtoul(arg1, NULL, 16), strtoul(arg2, NULL, 10));
		} else if (strcmp(cmd, "SYM") == 0 && n >= 2) {
			cmd_sym(arg1);
		} else if (strcmp(cmd, "PROFILE") == 0 && n >= 2) {
			cmd_profile(arg1);
		} else if (strcmp(cmd, "PCA") == 0) {
			fputs("OK ", H.out);
			for (int i = 0; i < 256; i++)
				fprintf(H.out, "%02x", H.pca.regs[i]);
			fputc('\n', H.out);
		} else if (strcmp(cmd, "INFO") == 0) {
			cmd_info();
		} else if (strcmp(cmd, "QUIT") == 0) {
			fprintf(H.out, "OK bye\n");
			fflush(H.out);
			break;
		} else {
			fprintf(H.out, "ERR unknown or malformed command: %.60s\n", line);
		}
		fflush(H.out);
	}
	free(line);
}

static void usage(void)
{
	die("usage: mamr-pil-harness [--mcu NAME] [--freq HZ] [--pca9685 ADDR7|off] "
			"[--pwm-poll CYCLES] [--strict-level-int] FIRMWARE.elf");
}

int main(int argc, char **argv)
{
	/* Keep the protocol on the original stdout; anything simavr prints goes to stderr. */
	int proto_fd = dup(STDOUT_FILENO);
	if (proto_fd < 0 || dup2(STDERR_FILENO, STDOUT_FILENO) < 0)
		return 2;
	H.out = fdopen(proto_fd, "w");
	if (!H.out)
		return 2;
	setvbuf(H.out, NULL, _IOFBF, 1 << 16);
	avr_global_logger_set(harness_logger);

	const char *mcu = "atmega328p", *elf = NULL;
	uint32_t freq = 16000000;
	unsigned long pwm_period = 256;
	H.pca.enabled = 1;
	H.pca.addr7 = 0x60;
	for (int i = 1; i < argc; i++) {
		if (strcmp(argv[i], "--mcu") == 0 && i + 1 < argc) {
			mcu = argv[++i];
		} else if (strcmp(argv[i], "--freq") == 0 && i + 1 < argc) {
			freq = (uint32_t)strtoul(argv[++i], NULL, 10);
		} else if (strcmp(argv[i], "--pca9685") == 0 && i + 1 < argc) {
			const char *a = argv[++i];
			H.pca.enabled = strcmp(a, "off") != 0;
			if (H.pca.enabled)
				H.pca.addr7 = (uint8_t)strtoul(a, NULL, 0);
		} else if (strcmp(argv[i], "--strict-level-int") == 0) {
			H.strict_level_int = 1;
		} else if (strcmp(argv[i], "--pwm-poll") == 0 && i + 1 < argc) {
			pwm_period = strtoul(argv[++i], NULL, 10);
		} else if (argv[i][0] == '-' || elf) {
			usage();
		} else {
			elf = argv[i];
		}
	}
	if (!elf)
		usage();
	if (freq == 0)
		die("--freq must be positive");
	load_firmware(elf, mcu, freq);
	attach_peripherals(pwm_period);
	fprintf(H.out, "HELLO mamr-pil 1 mcu=%s freq=%u flash=%u\n", mcu, freq, H.fw.flashsize);
	fflush(H.out);
	command_loop();
	return 0;
}
