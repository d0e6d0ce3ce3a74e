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
 *   RESET [<mcusr hex>]  reset pin / brown-out: restart from the vector with that MCUSR
 *                 (default 02 = EXTRF); RAM, EEPROM and PCA9685 kept -> "OK <cycle>"
 *   HANG <flash addr hex> [cli]  jump to a self-loop there, interrupts on (or off with cli):
 *                 a hung main loop (or one hung in an ISR, a cli section)
 *   BUS ok|gone|stuck <clocks>  inject a bus fault: the PCA9685 stops acknowledging, or a
 *                 slave holds SDA low until <clocks> SCL pulses clocked by hand (0: for ever)
 *   EEPROM [<hex>]  load the EEPROM from address 0 (if given), then dump it -> "OK <hex>"
 *   EEFAIL <addr>   writes to that EEPROM cell do not keep their value (-1: none)
 *   INFO          -> "OK cycle=<n> state=<s> pc=<hex> sleep_cycles=<n> rx_queued=<n> rx_lost=<n>
 *                    resets=<n> uart_cycles_per_byte=<n> twi_stretched=<n> pca9685=<on|off>
 *                    bus=<ok|gone|stuck> scl_pulses=<n> ee_writes=<n>"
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
 *   F <cycle> <fn> <cycles> <isr>  a profiled function, called at <cycle>, returned <cycles>
 *                             later, <isr> of them in interrupt handlers (sent at the return,
 *                             so it may follow events stamped later)
 *   S <cycle> <done|crashed> <pc hex>  the firmware halted (sleep with interrupts off / crash)
 *   S <cycle> reset <pc hex>  the MCU was reset (watchdog); the run goes on from the vector
 *
 * Fidelity notes: UART frames take exactly (1 + data + parity + stop) bit times from UBRR0/U2X0
 * both ways, and RXC stays raised while a received byte is unread (pil_uart.c); TWI address and data bytes take 9 SCL periods from TWBR/TWPS (simavr's own
 * pacing is corrected), SLA+W ends with the datasheet's status 0x18/0x20 (simavr 1.6 says
 * 0x28/0x30, as for a data byte), and writing TWINT = 1 clears TWINT, so polled drivers work.
 */
#include "pil.h"

harness_t H;

/* One line of the protocol; every event goes through here so the stop check is in one place. */
void pil_event(char kind, const char *fmt, ...)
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
void pil_die(const char *fmt, ...)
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

/* An ELF symbol by name; "name*" takes the first whose name starts with "name" (LTO renames
 * local functions to e.g. mamr_lut_locate.lto_priv.90, with a suffix that changes per build). */
const avr_symbol_t *pil_find_symbol(const char *name)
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

/* ------------------------------------------------------------------ MCU reset */

static avr_cycle_count_t target_timer(avr_t *avr, avr_cycle_count_t when, void *param);

/* simavr reset the MCU (watchdog, or a jump through the reset vector is not one): it cleared
 * every IO register without raising IRQs and cancelled all cycle timers, ours included. */
static void reset_hook(avr_io_t *io)
{
	(void)io;
	avr_t *avr = H.avr;
	H.resets++;
	pil_event('S', "%" PRIu64 " reset %x", (uint64_t)avr->cycle, (unsigned)avr->pc);
	pil_gpio_refresh();                              /* outputs fall back to inputs */
	pil_uart_after_reset(avr);
	pil_pwm_after_reset(avr);
	pil_extint_after_reset(avr);
	pil_profile_after_reset();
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
		pil_die("cannot open firmware ELF %s: %s", path, strerror(errno));
	size_t n = fread(hdr, 1, sizeof hdr, f);
	fclose(f);
	if (n < sizeof hdr || memcmp(hdr, "\x7f" "ELF", 4) != 0)
		pil_die("%s is not an ELF file (build the firmware with avr-gcc, -mmcu=atmega328p)", path);
	unsigned machine = hdr[18] | (hdr[19] << 8);
	if (hdr[4] != 1 || machine != EM_AVR_MACHINE)
		pil_die("%s is an ELF for machine %u, not an AVR (83): wrong compiler?", path, machine);
	uint32_t flags = hdr[36] | (hdr[37] << 8) | (hdr[38] << 16) | ((uint32_t)hdr[39] << 24);
	if ((flags & 0x7F) != AVR5_ARCH)
		pil_die("%s is built for AVR architecture avr%u, the ATmega328P is avr5 "
				"(wrong -mmcu?)", path, (unsigned)(flags & 0x7F));
}

static void load_firmware(const char *path, const char *mcu, uint32_t freq)
{
	check_elf(path);
	if (elf_read_firmware(path, &H.fw) != 0)
		pil_die("simavr could not read firmware ELF %s", path);
	if (H.fw.mmcu[0] && strcmp(H.fw.mmcu, mcu) != 0)
		pil_die("%s declares MCU %s (.mmcu section), the harness simulates %s", path, H.fw.mmcu, mcu);
	H.avr = avr_make_mcu_by_name(mcu);
	if (!H.avr)
		pil_die("simavr does not know MCU %s", mcu);
	if (H.fw.flashsize > H.avr->flashend + 1u)
		pil_die("%s needs %u bytes of flash, the %s has %u", path, H.fw.flashsize, mcu,
				H.avr->flashend + 1u);
	avr_init(H.avr);
	H.fw.frequency = freq;  /* the ELF rarely carries it; the UNO's crystal decides */
	avr_load_firmware(H.avr, &H.fw);
	H.avr->frequency = freq;
	H.avr->log = LOG_WARNING;
	H.avr->sleep = harness_sleep;
}

/* Wire the harness to simavr's UART0, GPIO ports, TWI and the PWM poll. */
/* Model the peripherals on top of simavr's, then watch for MCU resets. */
static void attach_peripherals(avr_cycle_count_t pwm_period)
{
	avr_t *avr = H.avr;
	pil_uart_attach(avr);
	pil_gpio_attach(avr);
	pil_twi_attach(avr);
	pil_eeprom_attach(avr);
	pil_pwm_attach(avr, pwm_period);
	pil_extint_attach(avr);
	/* registered after avr_init()'s own reset, so it only sees resets during the run */
	H.reset_watch = (avr_io_t){ .kind = "mamr-pil-reset-watch", .reset = reset_hook };
	avr_register_io(avr, &H.reset_watch);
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
			pil_profile_check(avr);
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
	pil_uart_rx_queue(buf, n / 2);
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
	const avr_symbol_t *s = pil_find_symbol(name);
	if (!s)
		fprintf(H.out, "ERR no symbol %s in the ELF\n", name);
	else if (s->addr >= 0x800000 && s->addr < 0x810000)
		/* avr-ld puts data space at 0x800000 in the ELF's address space */
		fprintf(H.out, "OK %x data\n", s->addr - 0x800000);
	else
		fprintf(H.out, "OK %x flash\n", s->addr);
}

/* RESET <mcusr>: the reset pin (button, DTR) or a brown-out: the MCU restarts from its vector
 * with MCUSR = <mcusr> (hex); RAM, the EEPROM and the PCA9685's registers are kept. */
static void cmd_reset(unsigned long mcusr)
{
	avr_reset(H.avr);
	H.avr->data[0x54] = (uint8_t)mcusr;   /* MCUSR */
	H.halted_reported = 0;
	fprintf(H.out, "OK %" PRIu64 "\n", (uint64_t)H.avr->cycle);
}

/* HANG <flash addr> [cli]: the main loop stops coming round (a firmware bug stand-in): the CPU
 * jumps to a self-loop there with the I flag set (a loop hung with interrupts on: the timer
 * interrupts still run) or, with cli, clear (hung inside an ISR or a cli section: nothing but
 * the hardware runs), so only the watchdog can get it out. */
static void cmd_hang(unsigned long addr, int interrupts)
{
	if (addr >= H.avr->flashend || addr & 1) {
		fprintf(H.out, "ERR HANG %#lx is not a flash word address\n", addr);
		return;
	}
	H.avr->pc = (avr_flashaddr_t)addr;
	avr_sreg_set(H.avr, S_I, interrupts);
	fprintf(H.out, "OK %x\n", (unsigned)H.avr->pc);
}

/* BUS ok | gone | stuck <clocks> (see pil_bus_set). */
static void cmd_bus(const char *mode, const char *arg)
{
	if (strcmp(mode, "ok") == 0)
		pil_bus_set(H.avr, BUS_OK, 0);
	else if (strcmp(mode, "gone") == 0)
		pil_bus_set(H.avr, BUS_GONE, 0);
	else if (strcmp(mode, "stuck") == 0)
		pil_bus_set(H.avr, BUS_STUCK, strtoul(arg, NULL, 10));
	else {
		fprintf(H.out, "ERR BUS wants ok, gone or stuck <clocks>, not %.20s\n", mode);
		return;
	}
	fprintf(H.out, "OK %s\n", mode);
}

/* EEPROM: dump; EEPROM <hex>: load from address 0; EEFAIL <addr>|-1: a worn cell. */
static void cmd_eeprom(const char *hex)
{
	avr_eeprom_t *e = H.eeprom;
	size_t n = strlen(hex) / 2;
	if (n > e->size) {
		fprintf(H.out, "ERR EEPROM holds %u bytes, not %zu\n", e->size, n);
		return;
	}
	for (size_t i = 0; i < n; i++) {
		int hi = hex_value(hex[2 * i]), lo = hex_value(hex[2 * i + 1]);
		if (hi < 0 || lo < 0) {
			fprintf(H.out, "ERR EEPROM: bad hex digit at %zu\n", 2 * i);
			return;
		}
		e->eeprom[i] = (uint8_t)(hi << 4 | lo);
	}
	fputs("OK ", H.out);
	for (unsigned i = 0; i < e->size; i++)
		fprintf(H.out, "%02x", e->eeprom[i]);
	fputc('\n', H.out);
}

static void cmd_info(void)
{
	fprintf(H.out, "OK cycle=%" PRIu64 " state=%s pc=%x sleep_cycles=%" PRIu64
			" rx_queued=%zu rx_lost=%lu resets=%lu uart_cycles_per_byte=%" PRIu64 " twi_stretched=%lu pca9685=%s"
			" bus=%s scl_pulses=%lu ee_writes=%lu\n",
			(uint64_t)H.avr->cycle, state_name(H.avr->state), (unsigned)H.avr->pc,
			(uint64_t)H.sleep_cycles, H.rx_len - H.rx_pos + (size_t)H.rx_busy, H.rx_lost,
			H.resets, (uint64_t)pil_uart_cycles_per_byte(H.avr), H.twi_stretched, H.pca.enabled ? "on" : "off",
			H.bus_mode == BUS_OK ? "ok" : H.bus_mode == BUS_GONE ? "gone" : "stuck", H.bus_scl_total,
			H.ee_writes);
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
			pil_cmd_profile(arg1);
		} else if (strcmp(cmd, "PCA") == 0) {
			fputs("OK ", H.out);
			for (int i = 0; i < 256; i++)
				fprintf(H.out, "%02x", H.pca.regs[i]);
			fputc('\n', H.out);
		} else if (strcmp(cmd, "RESET") == 0) {
			cmd_reset(n >= 2 ? strtoul(arg1, NULL, 16) : 0x02);
		} else if (strcmp(cmd, "HANG") == 0 && n >= 2 && (n < 3 || strcmp(arg2, "cli") == 0)) {
			cmd_hang(strtoul(arg1, NULL, 16), n < 3);
		} else if (strcmp(cmd, "BUS") == 0 && n >= 2) {
			cmd_bus(arg1, n >= 3 ? arg2 : "0");
		} else if (strcmp(cmd, "EEPROM") == 0) {
			rest = line + 6;
			while (*rest == ' ')
				rest++;
			cmd_eeprom(rest);
		} else if (strcmp(cmd, "EEFAIL") == 0 && n >= 2) {
			H.ee_fail_addr = (int)strtol(arg1, NULL, 0);
			fprintf(H.out, "OK %d\n", H.ee_fail_addr);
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
	pil_die("usage: mamr-pil-harness [--mcu NAME] [--freq HZ] [--pca9685 ADDR7|off] "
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
		pil_die("--freq must be positive");
	load_firmware(elf, mcu, freq);
	attach_peripherals(pwm_period);
	fprintf(H.out, "HELLO mamr-pil 1 mcu=%s freq=%u flash=%u\n", mcu, freq, H.fw.flashsize);
	fflush(H.out);
	command_loop();
	return 0;
}
