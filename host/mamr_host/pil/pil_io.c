/* mamr PIL harness: GPIO pins, PWM registers, INT0/INT1, cycles per function call. */
#include "pil.h"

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
	/* a stuck slave holds SDA (PC4) low: simavr would let the pull-up win at every PORT write */
	if (i == 1 && H.bus_mode == BUS_STUCK)
		H.avr->data[0x26] &= (uint8_t)~0x10;
	uint8_t port = H.avr->data[ports[i].port], ddr = H.avr->data[ports[i].ddr];
	for (int bit = 0; bit < 8; bit++) {
		char level = (ddr >> bit) & 1 ? (char)('0' + ((port >> bit) & 1)) : 'Z';
		if (level != H.pin_level[i][bit]) {
			/* SCL (PC5) let go after being pulled low by hand: one clock of a bus clear */
			if (i == 1 && bit == 5 && H.pin_level[i][bit] == '0' && level == 'Z')
				pil_bus_scl_released(H.avr);
			H.pin_level[i][bit] = level;
			pil_event('P', "%" PRIu64 " %c%d %c", (uint64_t)H.avr->cycle, ports[i].name, bit,
					level);
		}
	}
}

/* PWM-related registers polled for the H-bridge build. */
static const struct { const char *name; uint16_t lo, hi; } pwm_regs[N_PWM] = {
	{ "TCCR0A", 0x44, 0 }, { "OCR0A", 0x47, 0 }, { "OCR0B", 0x48, 0 },
	{ "TCCR1A", 0x80, 0 }, { "OCR1A", 0x88, 0x89 }, { "OCR1B", 0x8A, 0x8B },
	{ "TCCR2A", 0xB0, 0 }, { "OCR2A", 0xB3, 0 }, { "OCR2B", 0xB4, 0 },
};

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
			pil_event('W', "%" PRIu64 " %s %u", (uint64_t)when, pwm_regs[i].name, v);
		}
	}
	return when + H.pwm_period;
}

/* ------------------------------------------------------------------ INT0/INT1 */

/* simavr polls a low INT0/INT1 pin every single cycle while its sense control is "low level"
 * (ISC = 00, the reset value), even with the interrupt disabled in EIMSK: a firmware that just
 * drives PD2 or PD3 low as an output runs three times slower. Unless --strict-level-int asks
 * for it, INT0/INT1 low level fires once per falling edge instead (firmware that holds a
 * level-triggered INTx low and expects it to fire again and again needs the flag). */
void pil_extint_attach(avr_t *avr)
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
	pil_extint_attach(avr);
	return 0;
}

/* ------------------------------------------------------------------ function profiling */

/* Stack pointer and the return address on top of the stack (a 2-byte PC on the avr5 core). */
static uint16_t avr_sp(const avr_t *avr)
{
	return avr->data[0x5D] | (avr->data[0x5E] << 8);
}

/* The ATmega328P's vector table: 26 vectors of 4 bytes (a JMP each) from address 0. */
#define PIL_VECTORS_END (26u * 4u)

/* The PC is at an interrupt vector (not the reset vector): simavr has just taken an interrupt,
 * pushing the return address. Nothing else jumps into the table. */
static int at_interrupt_vector(const avr_t *avr)
{
	return avr->pc >= 4u && avr->pc < PIL_VECTORS_END;
}

/* After each instruction: an interrupt handler was entered or returned (its cycles, from the
 * vector to the RETI, are counted apart), then a profiled function was entered or returned.
 * The handler's edges come first: an interrupt taken right at a function's RET returns to the
 * caller, where the call's end is seen, in the same check. An interrupt taken right at the CALL
 * or the RET shifts that edge by the handler's length; the CPU's few cycles of taking an
 * interrupt (pushing the PC) stay with what it interrupted. Handlers do not nest here (the
 * firmware's do not re-enable interrupts). */
void pil_profile_check(avr_t *avr)
{
	if (!H.isr.active && at_interrupt_vector(avr)) {
		uint16_t sp = avr_sp(avr);
		H.isr.ret = 2u * ((uint32_t)avr->data[sp + 1] << 8 | avr->data[sp + 2]);
		H.isr.sp = sp;
		H.isr.start = avr->cycle;
		H.isr.active = 1;
	} else if (H.isr.active && avr->pc == H.isr.ret && avr_sp(avr) == H.isr.sp + 2) {
		H.isr.active = 0;
		H.isr_cycles += avr->cycle - H.isr.start;
	}
	for (int i = 0; i < H.nprof; i++) {
		typeof(H.prof[0]) *f = &H.prof[i];
		if (!f->active && avr->pc == f->entry) {
			uint16_t sp = avr_sp(avr);
			f->ret = 2u * ((uint32_t)avr->data[sp + 1] << 8 | avr->data[sp + 2]);
			f->sp = sp;
			f->start = avr->cycle;
			f->isr_at_start = H.isr_cycles;
			f->active = 1;
		} else if (f->active && avr->pc == f->ret && avr_sp(avr) == f->sp + 2) {
			f->active = 0;
			pil_event('F', "%" PRIu64 " %s %" PRIu64 " %" PRIu64, (uint64_t)f->start, f->name,
					(uint64_t)(avr->cycle - f->start),
					(uint64_t)(H.isr_cycles - f->isr_at_start));
		}
	}
}

/* A reset abandons the handler and the calls being run. */
void pil_profile_after_reset(void)
{
	H.isr.active = 0;
	for (int i = 0; i < H.nprof; i++)
		H.prof[i].active = 0;
}

/* PROFILE <function>: time every later call of a function (by ELF symbol). */
void pil_cmd_profile(const char *name)
{
	const avr_symbol_t *sym = pil_find_symbol(name);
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

/* ------------------------------------------------------------------ attach and reset */

/* Ports B, C, D: every pin IRQ and the whole-port ones. */
void pil_gpio_attach(avr_t *avr)
{
	static const char port_names[3] = { 'B', 'C', 'D' };
	/* The per-pin IRQs alone miss writes: a timer's compare output raises them too, and simavr
	 * drops a raise that repeats the IRQ's last value -- so a PORT write that clears a pin the
	 * timer already "cleared" would go unseen. The register IRQs see every write. */
	static const int whole_port[] = { IOPORT_IRQ_DIRECTION_ALL, IOPORT_IRQ_REG_PORT,
			IOPORT_IRQ_PIN_ALL };
	for (int i = 0; i < 3; i++) {
		memset(H.pin_level[i], 'Z', 8);  /* reset: every pin is an input */
		for (int irq = IOPORT_IRQ_PIN0; irq <= IOPORT_IRQ_PIN7; irq++)
			avr_irq_register_notify(
					avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(port_names[i]), irq),
					gpio_hook, (void *)(intptr_t)i);
		for (size_t k = 0; k < sizeof whole_port / sizeof whole_port[0]; k++)
			avr_irq_register_notify(
					avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(port_names[i]), whole_port[k]),
					gpio_hook, (void *)(intptr_t)i);
	}
}

/* Timer: for the first 50 ms after a reset, look at the ports every 32 cycles as well. */
static avr_cycle_count_t gpio_poll_timer(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)avr;
	avr_cycle_count_t until = (avr_cycle_count_t)(uintptr_t)param;
	for (int i = 0; i < 3; i++)
		gpio_hook(NULL, 0, (void *)(intptr_t)i);
	return when < until ? when + 32 : 0;
}

/* After an MCU reset cleared PORT and DDR without IRQs: report what changed. simavr drops a
 * raise that repeats an IRQ's last value, and its port IRQs still hold the values from before
 * the reset, so the firmware's first DDR write after it (the same value as before) may go
 * unseen: the IRQs are put back to the registers' reset value, 0, and the ports are also
 * polled for the next 50 ms (a pin set up then is stamped up to 32 cycles late). */
void pil_gpio_refresh(void)
{
	avr_cycle_count_t until = H.avr->cycle + H.avr->frequency / 20;
	avr_cycle_timer_cancel(H.avr, gpio_poll_timer, (void *)(uintptr_t)0);
	avr_cycle_timer_register(H.avr, 32, gpio_poll_timer, (void *)(uintptr_t)until);
	static const char port_names[3] = { 'B', 'C', 'D' };
	for (int i = 0; i < 3; i++) {
		gpio_hook(NULL, 0, (void *)(intptr_t)i);
		for (int irq = 0; irq <= IOPORT_IRQ_REG_PIN; irq++) {
			avr_irq_t *q = avr_io_getirq(H.avr, AVR_IOCTL_IOPORT_GETIRQ(port_names[i]), irq);
			if (q && irq >= IOPORT_IRQ_PIN_ALL)
				avr_raise_irq(q, 0);
		}
	}
}

/* Start the PWM register poll (period 0: none). */
void pil_pwm_attach(avr_t *avr, avr_cycle_count_t period)
{
	H.pwm_period = period;
	for (size_t i = 0; i < N_PWM; i++)
		H.pwm_last[i] = pwm_read((int)i);
	if (period)
		avr_cycle_timer_register(avr, period, pwm_poll_timer, NULL);
}

/* An MCU reset cancelled the poll's timer: start it again (changes show at the next poll). */
void pil_pwm_after_reset(avr_t *avr)
{
	if (H.pwm_period)
		avr_cycle_timer_register(avr, H.pwm_period, pwm_poll_timer, NULL);
}

/* simavr's extint reset switches strict polling back on after ours: undo it just after. */
void pil_extint_after_reset(avr_t *avr)
{
	avr_cycle_timer_register(avr, 0, extint_relax_timer, NULL);
}
