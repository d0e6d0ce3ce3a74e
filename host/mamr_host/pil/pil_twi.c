/* mamr PIL harness: TWI as the datasheet has it, and the Motor Shield's PCA9685 on it. */
#include "pil.h"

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

/* Stuck bus: cancel simavr's timer for this bus action, so it never completes. */
static avr_cycle_count_t twi_stuck_timer(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)when;
	(void)param;
	for (avr_cycle_timer_slot_p t = avr->cycle_timers.timer; t; t = t->next) {
		if (t->param == H.twi) {
			avr_cycle_timer_cancel(avr, t->timer, H.twi);
			break;
		}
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
	if (H.bus_mode == BUS_STUCK) {
		/* SDA is held low: the TWI can neither send START nor clock a byte; TWINT never
		 * comes (the datasheet's bus-busy case), so the firmware's wait must time out */
		avr_cycle_timer_register(H.avr, 0, twi_stuck_timer, NULL);
		return;
	}
	avr_cycle_timer_register(H.avr, 0, twi_stretch_timer, NULL);
	pca9685_t *p = &H.pca;
	avr_twi_msg_irq_t m;
	m.u.v = value;
	uint8_t msg = m.u.twi.msg, addr = m.u.twi.addr, data = m.u.twi.data;
	uint64_t now = H.avr->cycle;

	if (msg & TWI_COND_STOP) {
		if (p->selected)
			pil_event('I', "%" PRIu64 " %02x E", now, p->addr7);
		p->selected = 0;
	}
	if (msg & TWI_COND_START) {
		p->selected = 0;
		if (addr == 0)
			return;         /* bare START condition: the address byte follows */
		if (p->enabled && H.bus_mode != BUS_GONE && (addr >> 1) == p->addr7) {
			p->selected = 1;
			p->have_ptr = 0;
			avr_raise_irq(H.twi_in, avr_twi_irq_msg(TWI_COND_ACK, addr, 1));
		} else {
			pil_event('I', "%" PRIu64 " %02x N", now, addr >> 1);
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
		/* as the chip: PRE_SCALE is writable only while asleep, and never below 3 */
		if (reg != 0xFE)
			p->regs[reg] = data;
		else if (p->regs[0x00] & 0x10)
			p->regs[reg] = data < 3 ? 3 : data;
		pil_event('I', "%" PRIu64 " %02x W %02x %02x", now, p->addr7, reg, data);
		pca_advance(p);
	} else if (msg & TWI_COND_READ) {
		uint8_t reg = p->ptr;
		avr_raise_irq(H.twi_in, avr_twi_irq_msg(TWI_COND_READ, addr, p->regs[reg]));
		pil_event('I', "%" PRIu64 " %02x R %02x %02x", now, p->addr7, reg, p->regs[reg]);
		pca_advance(p);
	}
}

/* ------------------------------------------------------------------ injected bus faults */

/* SDA (PC4) as the slave drives it: low while stuck, released (pulled up) otherwise. */
static void bus_sda(avr_t *avr, int level)
{
	avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('C'), 4), level);
}

/* BUS ok|gone|stuck: "gone" = the PCA9685 stops acknowledging (wire off, chip still powered:
 * it keeps its registers); "stuck" = a slave holds SDA low until `clocks` SCL pulses (0: for
 * ever), as one that lost a clock mid-byte does. */
void pil_bus_set(avr_t *avr, int mode, unsigned long clocks)
{
	H.bus_mode = mode;
	H.bus_stuck_clocks = clocks;
	H.bus_scl_pulses = 0;
	bus_sda(avr, mode == BUS_STUCK ? 0 : 1);
}

/* Timer: the stuck slave lets SDA go (not from inside the port's IRQ hook, which simavr does
 * not re-enter). */
static avr_cycle_count_t bus_release_timer(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)when;
	(void)param;
	bus_sda(avr, 1);
	if (!(avr->data[0x27] & 0x10) && (avr->data[0x28] & 0x10))
		avr->data[0x26] |= 0x10;    /* an input with its pull-up on reads high again */
	return 0;
}

/* The firmware released SCL (a pulse clocked by hand, TWI off): a stuck slave moves on. */
void pil_bus_scl_released(avr_t *avr)
{
	H.bus_scl_total++;
	if (H.bus_mode != BUS_STUCK)
		return;
	H.bus_scl_pulses++;
	if (H.bus_stuck_clocks && H.bus_scl_pulses >= H.bus_stuck_clocks) {
		H.bus_mode = BUS_OK;
		avr_cycle_timer_register(avr, 1, bus_release_timer, NULL);
	}
}

/* ------------------------------------------------------------------ EEPROM timing */

/* After simavr's EECR handler: simavr has written the cell at once and cleared EEPE; the chip
 * keeps EEPE set for the whole write (ATmega328P datasheet, "EEPROM programming time": 26,368
 * cycles of the 8 MHz calibrated RC oscillator, 3.3 ms). Put EEPE back and clear it then, so
 * firmware that polls EEPE sees the real write time. A worn cell keeps a wrong value. */
static avr_cycle_count_t ee_done_timer(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)when;
	(void)param;
	avr_regbit_clear(avr, H.eeprom->eepe);
	return 0;
}

static void eecr_write_hook(avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
	(void)addr;
	(void)param;
	avr_eeprom_t *e = H.eeprom;
	uint8_t eempe_bit = 1u << e->eempe.bit, eepe_bit = 1u << e->eepe.bit;
	if ((v & eempe_bit) && !(v & eepe_bit)) {
		H.eempe_cycle = avr->cycle;
		return;
	}
	if (!(v & eepe_bit) || avr->cycle - H.eempe_cycle > 4)
		return;
	uint16_t ee_addr = (uint16_t)(avr->data[e->r_eearl] | (avr->data[e->r_eearh] << 8));
	if (ee_addr < e->size && (int)ee_addr == H.ee_fail_addr)
		e->eeprom[ee_addr] ^= 0x10;   /* the cell did not take the value */
	H.ee_writes++;
	avr_regbit_set(avr, e->eepe);
	avr_cycle_timer_cancel(avr, ee_done_timer, NULL);
	avr_cycle_timer_register_usec(avr, 3296, ee_done_timer, NULL);
}

void pil_eeprom_attach(avr_t *avr)
{
	H.ee_fail_addr = -1;
	for (avr_io_t *io = avr->io_port; io; io = io->next)
		if (io->kind && strcmp(io->kind, "eeprom") == 0)
			H.eeprom = (avr_eeprom_t *)io;
	if (!H.eeprom)
		pil_die("simavr's %s model has no EEPROM", avr->mmcu);
	avr_register_io_write(avr, H.eeprom->r_eecr, eecr_write_hook, NULL);
}

/* ------------------------------------------------------------------ attach */

/* Hook the bus (the emulated PCA9685 answers on it) and simavr's TWCR handler. */
void pil_twi_attach(avr_t *avr)
{
	H.twi_in = avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT);
	avr_irq_t *twi_out = avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT);
	if (!H.twi_in || !twi_out)
		pil_die("simavr's %s model has no TWI", avr->mmcu);
	avr_irq_register_notify(twi_out, twi_hook, NULL);
	for (avr_io_t *io = avr->io_port; io; io = io->next)
		if (io->kind && strcmp(io->kind, "twi") == 0)
			H.twi = io;
	if (H.twi)
		avr_register_io_write(avr, ((avr_twi_t *)H.twi)->r_twcr, twcr_write_hook, NULL);
	pca_reset(&H.pca);
}
