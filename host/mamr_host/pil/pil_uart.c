/* mamr PIL harness: UART0 -- frames at the firmware's baud rate, both ways. */
#include "pil.h"

/* simavr declares the UART FIFO type in its header; the accessors are static inlines we define. */
DEFINE_FIFO(uint16_t, uart_fifo);

/* ------------------------------------------------------------------ UART timing */

/* Cycles one UART0 frame takes on the wire, from UBRR0, U2X0 and the frame format. */
avr_cycle_count_t pil_uart_cycles_per_byte(avr_t *avr)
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
		pil_event('U', "%" PRIu64 " %02x", (uint64_t)s->done, s->byte);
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
	avr_cycle_count_t cpb = pil_uart_cycles_per_byte(avr);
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
	avr_cycle_timer_register(avr, delay_from_now + pil_uart_cycles_per_byte(avr), rx_bit_timer, NULL);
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
		pil_event('X', "%" PRIu64 " %02x rx_off", (uint64_t)when, b);
	} else if (uart_fifo_get_read_size(&u->input) >= RX_HW_BUFFER) {
		H.rx_lost++;
		pil_event('X', "%" PRIu64 " %02x overrun", (uint64_t)when, b);
	} else {
		uart_fifo_write(&u->input, b);
		/* simavr's UDR read throttles "too fast" reads relative to these two fields */
		u->rxc_raise_time = when;
		u->rx_cnt = 0;
		avr_raise_interrupt(avr, &u->rxc);
		pil_event('R', "%" PRIu64 " %02x", (uint64_t)when, b);
	}
	if (H.rx_pos < H.rx_len) {
		/* back to back: the next start bit follows this stop bit */
		H.rx_busy = 1;
		H.rx_byte = H.rxq[H.rx_pos++];
		return when + pil_uart_cycles_per_byte(avr);
	}
	H.rx_pos = H.rx_len = 0;
	return 0;
}

/* RXC is a level on the real part: while an unread byte waits in the two-byte receive buffer
 * the flag stays set and the interrupt fires again after RETI. simavr raises it as an edge per
 * byte and clears it when serviced; its own RX pump re-raises it while bytes wait, but that pump
 * is bypassed here (rx_bit_timer). So after a UDR0 read that leaves a byte behind (two had
 * arrived before the ISR ran: interrupts off or another ISR running for over a byte-time), raise
 * RXC again, or that byte waits for the next one to arrive: a POSE frame's end byte then waited
 * for the next frame (seen at 1 MBd: the last POSE of a burst was never answered). */
static avr_io_read_t udr_read_simavr;
static void *udr_read_param;

static uint8_t udr_read_hook(avr_t *avr, avr_io_addr_t addr, void *param)
{
	(void)param;
	uint8_t v = udr_read_simavr(avr, addr, udr_read_param);
	avr_uart_t *u = H.uart;
	if (!uart_fifo_isempty(&u->input) && (avr->data[REG_UCSR0B] & (1 << BIT_RXEN0)))
		avr_raise_interrupt(avr, &u->rxc);
	return v;
}

/* Append host bytes to the RX queue and start the wire if it is idle. */
void pil_uart_rx_queue(const uint8_t *data, size_t n)
{
	if (H.rx_pos > 0 && H.rx_pos == H.rx_len)
		H.rx_pos = H.rx_len = 0;
	if (H.rx_len + n > H.rx_cap) {
		size_t cap = H.rx_cap ? H.rx_cap : 256;
		while (cap < H.rx_len + n)
			cap *= 2;
		H.rxq = realloc(H.rxq, cap);
		if (!H.rxq)
			pil_die("out of memory for the RX queue");
		H.rx_cap = cap;
	}
	memcpy(H.rxq + H.rx_len, data, n);
	H.rx_len += n;
	rx_start_next(H.avr, 0);
}

/* ------------------------------------------------------------------ attach and reset */

/* Quiet simavr's UART (no usleep() when the firmware polls RX, no console echo), hook TX. */
void pil_uart_attach(avr_t *avr)
{
	uint32_t flags = 0;
	avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
	H.uart = find_uart0(avr);
	if (!H.uart)
		pil_die("simavr's %s model has no UART0", avr->mmcu);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
			uart_tx_hook, NULL);
	/* simavr keeps one read handler per register and refuses a second: wrap its UDR0 one. */
	avr_io_addr_t a = AVR_DATA_TO_IO(H.uart->r_udr);
	if (avr->io[a].r.c == udr_read_hook)
		return; /* attached already */
	if (!avr->io[a].r.c)
		pil_die("simavr's UART0 has no UDR0 read handler");
	udr_read_simavr = avr->io[a].r.c;
	udr_read_param = avr->io[a].r.param;
	avr->io[a].r.c = udr_read_hook;
}

/* After an MCU reset: frames on the wire are cut off, the byte being received is lost. */
void pil_uart_after_reset(avr_t *avr)
{
	H.tx_tail = H.tx_head;
	H.tx_line_free = avr->cycle;
	if (H.rx_busy) {
		H.rx_busy = 0;
		H.rx_lost++;
		pil_event('X', "%" PRIu64 " %02x reset", (uint64_t)avr->cycle, H.rx_byte);
		rx_start_next(avr, 0);
	}
}
