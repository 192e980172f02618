/*
 * LapTrace simulated board: runs a firmware ELF on libsimavr's ATmega328P at 16 MHz, answers
 * its ADC conversions with voltages from a file, and connects its UART to a pty of its own.
 *
 *   gcc harness.c $(pkg-config --cflags --libs simavr) -lelf -lutil -o harness
 *   harness FIRMWARE.elf [--voltages FILE] [--seconds S] [--aref-mv MV] [--wait] [--verbose]
 *
 * stdout, one line each:  "pty /dev/pts/N"   as soon as the pty exists
 *                         "done key=value..." when the simulated time is over
 * With --wait it starts the firmware only after a line on stdin (so a reader can open the
 * pty first and miss nothing), stops early if stdin closes (its parent died), and after
 * "done" waits for stdin to close before closing the pty (so the reader can drain it).
 *
 * Why not simavr's uart_pty part: it links a fixed /tmp/simavr-uart0, so parallel runs
 * collide. Here each run has its own pty, in raw mode, and bytes go both ways: firmware
 * output to the pty, and whatever is written to the pty into the simulated UART's input.
 *
 * Voltage file (text):
 *   laptrace-adc-voltages 1
 *   period_us 1000
 *   channels 6
 *   mv0 mv1 mv2 mv3 mv4 mv5        one row per sample period, integer millivolts
 * Row k answers the conversions that start in [k - 1/8, k + 7/8) periods after the first
 * conversion: row k is the k-th sampling period of a firmware that samples from boot,
 * whose conversions all start within 7/8 of a period after the period's first one (the
 * 1/8 takes up interrupt latency). After the last row the last one holds. Without a file
 * every input reads 1650 mV.
 *
 * simavr turns millivolts into codes as ADC = mV * 1023 / AREF_mV (truncated), not the
 * datasheet's * 1024; tests that predict codes must do the same.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <pty.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <unistd.h>

#include <avr_adc.h>
#include <avr_uart.h>
#include <sim_avr.h>
#include <sim_elf.h>
#include <sim_irq.h>

#define F_CPU_HZ 16000000ULL
#define MAX_CHANNELS 8
/* How often (simulated) the pty and stdin are serviced: 1 ms, i.e. about 50 bytes at 500000 baud. */
#define SERVICE_CYCLES (F_CPU_HZ / 1000)

static avr_t *avr;

/* ---- ADC ---- */
static uint16_t *rows; /* row-major, channels per row, millivolts */
static size_t row_count;
static unsigned channels = 6;
static uint64_t period_cycles = F_CPU_HZ / 1000;
static int origin_set;
static uint64_t origin_cycle;
static uint64_t conversions;
static uint64_t rows_past_end;
static uint32_t aref_mv = 3300;
static uint64_t clipped;
static int verbose;
static avr_irq_t *adc_inputs;

static void adc_trigger(struct avr_irq_t *irq, uint32_t value, void *param) {
	(void)irq;
	(void)param;
	union {
		avr_adc_mux_t mux;
		uint32_t v;
	} e = {.v = value};
	if (e.mux.kind != ADC_MUX_SINGLE || e.mux.src >= MAX_CHANNELS)
		return;
	unsigned ch = e.mux.src;
	if (!origin_set) {
		origin_set = 1;
		origin_cycle = avr->cycle;
	}
	uint64_t row = (avr->cycle - origin_cycle + period_cycles / 8) / period_cycles;
	uint32_t mv = 1650;
	if (rows) {
		if (row >= row_count) {
			rows_past_end++;
			row = row_count - 1;
		}
		mv = ch < channels ? rows[row * channels + ch] : 0;
	}
	if (mv > aref_mv)
		clipped++;
	if (verbose && conversions < 64)
		fprintf(stderr, "adc: cycle %llu (+%llu) ch %u row %llu mv %u\n",
			(unsigned long long)avr->cycle,
			(unsigned long long)(avr->cycle - origin_cycle), ch,
			(unsigned long long)row, mv);
	conversions++;
	avr_raise_irq(adc_inputs + ch, mv);
}

static int load_voltages(const char *path) {
	FILE *f = fopen(path, "r");
	if (!f) {
		fprintf(stderr, "harness: cannot open voltage file %s: %s\n", path, strerror(errno));
		return -1;
	}
	unsigned version = 0, period_us = 0;
	if (fscanf(f, " laptrace-adc-voltages %u period_us %u channels %u", &version, &period_us,
		   &channels) != 3 ||
	    version != 1 || period_us == 0 || channels == 0 || channels > MAX_CHANNELS) {
		fprintf(stderr, "harness: %s: expected header 'laptrace-adc-voltages 1', "
				"'period_us N', 'channels N' (1..8)\n", path);
		fclose(f);
		return -1;
	}
	period_cycles = (uint64_t)period_us * (F_CPU_HZ / 1000000);
	size_t cap = 4096;
	rows = malloc(cap * channels * sizeof *rows);
	for (;;) {
		if (row_count == cap) {
			cap *= 2;
			rows = realloc(rows, cap * channels * sizeof *rows);
		}
		unsigned c = 0;
		for (; c < channels; c++) {
			unsigned mv;
			if (fscanf(f, "%u", &mv) != 1)
				break;
			rows[row_count * channels + c] = (uint16_t)mv;
		}
		if (c == 0 && feof(f))
			break;
		if (c != channels) {
			fprintf(stderr, "harness: %s: row %zu has %u of %u values\n", path,
				row_count + 1, c, channels);
			fclose(f);
			return -1;
		}
		row_count++;
	}
	fclose(f);
	if (row_count == 0) {
		fprintf(stderr, "harness: %s holds no rows\n", path);
		return -1;
	}
	return 0;
}

/* ---- UART <-> pty ---- */
static int pty_master = -1;
static uint8_t tx_buf[1 << 16];
static size_t tx_len;
static uint64_t tx_total;
static uint8_t rx_buf[1 << 12];
static size_t rx_head, rx_tail; /* ring, head = next write */
static uint64_t rx_total;
static int uart_xon;
static avr_irq_t *uart_input;

static void flush_tx(void) {
	size_t done = 0;
	while (done < tx_len) {
		ssize_t n = write(pty_master, tx_buf + done, tx_len - done);
		if (n < 0) {
			if (errno == EINTR)
				continue;
			if (errno == EAGAIN) {
				struct pollfd p = {.fd = pty_master, .events = POLLOUT};
				poll(&p, 1, 100);
				continue;
			}
			fprintf(stderr, "harness: writing the pty: %s\n", strerror(errno));
			exit(2);
		}
		done += (size_t)n;
	}
	tx_len = 0;
}

static void uart_output(struct avr_irq_t *irq, uint32_t value, void *param) {
	(void)irq;
	(void)param;
	if (tx_len == sizeof tx_buf)
		flush_tx();
	tx_buf[tx_len++] = (uint8_t)value;
	tx_total++;
}

static void uart_xon_cb(struct avr_irq_t *irq, uint32_t value, void *param) {
	(void)irq;
	(void)value;
	(void)param;
	uart_xon = 1;
}

static void uart_xoff_cb(struct avr_irq_t *irq, uint32_t value, void *param) {
	(void)irq;
	(void)param;
	if (value)
		uart_xon = 0;
}

static void service_rx(void) {
	for (;;) {
		struct pollfd p = {.fd = pty_master, .events = POLLIN};
		if (poll(&p, 1, 0) <= 0 || !(p.revents & POLLIN))
			break;
		size_t room = (rx_tail + sizeof rx_buf - rx_head - 1) % sizeof rx_buf;
		if (room == 0)
			break;
		uint8_t tmp[256];
		ssize_t n = read(pty_master, tmp, room < sizeof tmp ? room : sizeof tmp);
		if (n <= 0)
			break; /* EIO while no one has the slave open: nothing to read */
		for (ssize_t i = 0; i < n; i++) {
			rx_buf[rx_head] = tmp[i];
			rx_head = (rx_head + 1) % sizeof rx_buf;
		}
	}
	/* simavr's XOFF comes synchronously from inside avr_raise_irq when its FIFO fills. */
	while (uart_xon && rx_tail != rx_head) {
		avr_raise_irq(uart_input, rx_buf[rx_tail]);
		rx_tail = (rx_tail + 1) % sizeof rx_buf;
		rx_total++;
	}
}

/* ---- stdin, for --wait ---- */
static int stdin_closed(void) {
	struct pollfd p = {.fd = STDIN_FILENO, .events = POLLIN};
	if (poll(&p, 1, 0) <= 0)
		return 0;
	char tmp[64];
	return read(STDIN_FILENO, tmp, sizeof tmp) <= 0;
}

/* simavr's default sleep callback usleep()s for the simulated sleep, which pins a sleeping
 * firmware to wall-clock speed; the harness has no reason to wait. */
static void sleep_not(struct avr_t *a, avr_cycle_count_t how_long) {
	(void)a;
	(void)how_long;
}

static void usage(void) {
	fprintf(stderr, "usage: harness FIRMWARE.elf [--voltages FILE] [--seconds S] "
			"[--aref-mv MV] [--wait] [--verbose]\n");
	exit(64);
}

int main(int argc, char **argv) {
	const char *elf_path = NULL, *voltages_path = NULL;
	double seconds = 10.0;
	int wait_for_go = 0;
	for (int i = 1; i < argc; i++) {
		if (!strcmp(argv[i], "--voltages") && i + 1 < argc)
			voltages_path = argv[++i];
		else if (!strcmp(argv[i], "--seconds") && i + 1 < argc)
			seconds = atof(argv[++i]);
		else if (!strcmp(argv[i], "--aref-mv") && i + 1 < argc)
			aref_mv = (uint32_t)atoi(argv[++i]);
		else if (!strcmp(argv[i], "--wait"))
			wait_for_go = 1;
		else if (!strcmp(argv[i], "--verbose"))
			verbose = 1;
		else if (argv[i][0] != '-' && !elf_path)
			elf_path = argv[i];
		else
			usage();
	}
	if (!elf_path || seconds <= 0)
		usage();
	if (voltages_path && load_voltages(voltages_path))
		return 2;

	elf_firmware_t fw;
	memset(&fw, 0, sizeof fw);
	if (elf_read_firmware(elf_path, &fw)) {
		fprintf(stderr, "harness: cannot read firmware %s\n", elf_path);
		return 2;
	}
	avr = avr_make_mcu_by_name("atmega328p");
	if (!avr) {
		fprintf(stderr, "harness: this libsimavr has no atmega328p\n");
		return 2;
	}
	avr_init(avr);
	avr_load_firmware(avr, &fw);
	avr->frequency = F_CPU_HZ;
	avr->log = LOG_ERROR;
	avr->sleep = sleep_not;
	avr->vcc = 5000;
	avr->avcc = 5000;
	avr->aref = aref_mv;

	/* Raw bytes, not simavr's console echo, and no usleep when the firmware polls UCSR0A. */
	uint32_t flags = 0;
	avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
	flags &= ~(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
	avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
				uart_output, NULL);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON),
				uart_xon_cb, NULL);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF),
				uart_xoff_cb, NULL);
	uart_input = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_OUT_TRIGGER),
				adc_trigger, NULL);
	adc_inputs = avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0);

	/* The harness keeps the slave open too, so the pty never hangs up between readers. */
	int slave;
	char slave_name[256];
	if (openpty(&pty_master, &slave, slave_name, NULL, NULL)) {
		fprintf(stderr, "harness: openpty: %s\n", strerror(errno));
		return 2;
	}
	struct termios tio;
	tcgetattr(slave, &tio);
	cfmakeraw(&tio);
	tcsetattr(slave, TCSANOW, &tio);
	printf("pty %s\n", slave_name);
	fflush(stdout);

	if (wait_for_go) {
		char line[64];
		if (!fgets(line, sizeof line, stdin))
			return 3;
	}

	const uint64_t end_cycle = (uint64_t)(seconds * (double)F_CPU_HZ);
	uint64_t next_service = 0;
	int state = cpu_Running;
	int stopped_early = 0;
	for (;;) {
		state = avr_run(avr);
		if (state == cpu_Done || state == cpu_Crashed)
			break;
		if (avr->cycle >= next_service) {
			next_service = avr->cycle + SERVICE_CYCLES;
			flush_tx();
			service_rx();
			if (wait_for_go && stdin_closed()) {
				stopped_early = 1;
				break;
			}
			if (avr->cycle >= end_cycle)
				break;
		}
	}
	flush_tx();
	printf("done cycles=%llu seconds=%.6f tx_bytes=%llu rx_bytes=%llu adc_conversions=%llu "
	       "rows=%zu rows_past_end=%llu clipped=%llu state=%s\n",
	       (unsigned long long)avr->cycle, (double)avr->cycle / (double)F_CPU_HZ,
	       (unsigned long long)tx_total, (unsigned long long)rx_total,
	       (unsigned long long)conversions, row_count, (unsigned long long)rows_past_end,
	       (unsigned long long)clipped,
	       state == cpu_Crashed ? "crashed" : state == cpu_Done ? "halted" : "running");
	fflush(stdout);
	if (state == cpu_Crashed) {
		fprintf(stderr, "harness: the firmware crashed at pc 0x%x\n", avr->pc);
		return 4;
	}
	if (wait_for_go && !stopped_early) {
		char tmp[64];
		while (read(STDIN_FILENO, tmp, sizeof tmp) > 0) {
		}
	}
	close(pty_master);
	close(slave);
	return 0;
}
