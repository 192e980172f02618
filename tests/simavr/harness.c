/*
 * LapTrace simulated board: runs a firmware ELF on libsimavr's ATmega328P at 16 MHz, answers
 * its ADC conversions with voltages from a file, puts MPU-6050 register models on its TWI
 * (I2C) bus, and connects its UART to a pty of its own.
 *
 *   gcc harness.c $(pkg-config --cflags --libs simavr) -lelf -lutil -o harness
 *   harness FIRMWARE.elf [--voltages FILE] [--mpu ADDR[=COUNTS_FILE]]...
 *           [--mpu-silent-from ADDR:S] [--seconds S] [--aref-mv MV] [--wait] [--verbose]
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
 *
 * MPU-6050 model (--mpu 0x68, --mpu 0x69: one per AD0 level, up to two), written from
 * InvenSense "MPU-6000 and MPU-6050 Register Map and Descriptions", RM-MPU-6000A-00 rev 4.2:
 * a 128-byte register file on simavr's TWI messages (avr_twi.h; the pattern of simavr's
 * examples/parts/i2c_eeprom.c). It ACKs its address, takes the first byte written as the
 * register pointer and auto-increments it over burst writes and reads (section 3). Reset
 * values are 0x00 except PWR_MGMT_1 = 0x40 (SLEEP) and WHO_AM_I = 0x68 (section 3);
 * DEVICE_RESET (PWR_MGMT_1 bit 7) restores them and clears itself (4.28). WHO_AM_I (0x75)
 * and the data registers ACCEL_XOUT_H..GYRO_ZOUT_L (0x3B..0x48: accel x y z, TEMP_OUT,
 * gyro x y z, big-endian int16, 4.17-4.19) are read-only. SMPLRT_DIV, CONFIG, GYRO_CONFIG,
 * ACCEL_CONFIG are stored as written and reported in the "done" line, so a test can check
 * what the firmware configured. No FIFO (the firmware reads the data registers directly),
 * no interrupts, no I2C master, no self-test.
 *
 * Counts: a read transaction that starts at ACCEL_XOUT_H latches the next row of its
 * counts file into the data registers (4.17: the user-facing registers copy the internal
 * ones while the serial interface is idle, so one burst reads one sampling instant). So
 * the n-th burst reads row n whatever the timing, and a test predicts every count exactly;
 * the real part updates at the sample rate instead, so the model also reports the shortest
 * gap between two bursts, to compare with 1 kHz / (1 + SMPLRT_DIV) (4.2). While SLEEP is
 * set the data registers read 0 and the read is counted. TEMP_OUT reads -3920 (25 C:
 * T = TEMP_OUT / 340 + 36.53, 4.18), so a firmware that skips it at the wrong offset shows.
 *   laptrace-mpu-counts 1
 *   ax ay az gx gy gz             one row per burst, signed counts; after the last the last holds
 * Without a file every burst reads ax = ay = 0, az = 8192 (1 g at +-4 g), gyro 0.
 * An address not given has no device: nothing ACKs it. --mpu-silent-from ADDR:S makes the
 * model at ADDR stop answering (no ACK, as if unplugged) from simulated second S on; simavr's
 * TWI has no line levels, so a slave holding SDA low (the classic lock-up) is not modelled.
 * Bus timing is libsimavr's, not the model's: simavr 1.6 times a TWI bit as 1 us whatever
 * TWBR says (its avr_twi.c: "it cheats and uses one twi cycle == one usec"), 2.5 times
 * faster than 400 kHz (measured: a 17-byte burst, 153 bit times, takes ~253 us here, under
 * the 383 us its bits alone take at 400 kHz); the "done" line's burst_us_* (START of the
 * pointer write to STOP of the read) show it, and a rate that fits here needs ~13.5 us more
 * per byte (9 bits) on hardware.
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
#include <avr_twi.h>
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

/* ---- MPU-6050 on the TWI bus (see the header; RM-MPU-6000A-00 rev 4.2) ---- */
#define MPU_MAX 2
enum {
	MPU_SMPLRT_DIV = 0x19,   /* 4.2 */
	MPU_CONFIG = 0x1A,       /* 4.3 */
	MPU_GYRO_CONFIG = 0x1B,  /* 4.4 */
	MPU_ACCEL_CONFIG = 0x1C, /* 4.5 */
	MPU_ACCEL_XOUT_H = 0x3B, /* 4.17 */
	MPU_TEMP_OUT_H = 0x41,   /* 4.18 */
	MPU_GYRO_XOUT_H = 0x43,  /* 4.19 */
	MPU_GYRO_ZOUT_L = 0x48,
	MPU_PWR_MGMT_1 = 0x6B, /* 4.28: DEVICE_RESET bit 7, SLEEP bit 6, CLKSEL bits 2:0 */
	MPU_WHO_AM_I = 0x75,   /* 4.32: 0x68 whatever AD0 is */
};
#define MPU_PWR_RESET 0x80
#define MPU_PWR_SLEEP 0x40
#define MPU_TEMP_25C (-3920)

struct mpu {
	uint8_t addr7; /* 0x68 (AD0 low) or 0x69 (AD0 high) */
	uint8_t regs[128];
	uint8_t ptr;
	enum { MPU_IDLE, MPU_WRITING, MPU_READING } selected;
	int pointer_set; /* this write transaction has set the register pointer */
	int16_t (*rows)[6];
	size_t row_count;
	uint64_t bursts, rows_past_end, reads_asleep, resets, bytes_read, bytes_written;
	uint64_t last_burst_cycle, min_burst_gap_cycles;
	/* Bus time of a burst, from the START of the write that sets the pointer to the STOP. */
	uint64_t write_start_cycle, burst_start_cycle, burst_cycles_sum, burst_cycles_max, bursts_timed;
	int in_burst;
	uint64_t silent_from_cycle; /* 0: always answers */
	uint64_t ignored_starts;    /* addressed while silent */
	uint8_t who_am_i;           /* what WHO_AM_I reads: 0x68, or a clone's (--mpu-who-am-i) */
};
static struct mpu mpus[MPU_MAX];
static unsigned mpu_count;
static avr_irq_t *twi_input;

static void mpu_reset_registers(struct mpu *m) {
	memset(m->regs, 0, sizeof m->regs);
	m->regs[MPU_PWR_MGMT_1] = MPU_PWR_SLEEP;
	m->regs[MPU_WHO_AM_I] = m->who_am_i;
}

static void mpu_put16(struct mpu *m, uint8_t reg, int16_t v) {
	m->regs[reg] = (uint8_t)((uint16_t)v >> 8);
	m->regs[reg + 1] = (uint8_t)v;
}

/* A burst from ACCEL_XOUT_H: copy the next sampling instant into the data registers. */
static void mpu_latch(struct mpu *m) {
	if (m->bursts > 0) {
		uint64_t gap = avr->cycle - m->last_burst_cycle;
		if (m->bursts == 1 || gap < m->min_burst_gap_cycles)
			m->min_burst_gap_cycles = gap;
	}
	m->last_burst_cycle = avr->cycle;
	static const int16_t one_g[6] = {0, 0, 8192, 0, 0, 0};
	const int16_t *row = one_g;
	if (m->rows) {
		size_t k = m->bursts;
		if (k >= m->row_count) {
			m->rows_past_end++;
			k = m->row_count - 1;
		}
		row = m->rows[k];
	}
	m->bursts++;
	int asleep = (m->regs[MPU_PWR_MGMT_1] & MPU_PWR_SLEEP) != 0;
	for (int i = 0; i < 3; i++) {
		mpu_put16(m, MPU_ACCEL_XOUT_H + 2 * i, asleep ? 0 : row[i]);
		mpu_put16(m, MPU_GYRO_XOUT_H + 2 * i, asleep ? 0 : row[3 + i]);
	}
	mpu_put16(m, MPU_TEMP_OUT_H, asleep ? 0 : MPU_TEMP_25C);
	if (asleep)
		m->reads_asleep++;
}

static void mpu_write_register(struct mpu *m, uint8_t reg, uint8_t v) {
	if (reg == MPU_WHO_AM_I || (reg >= MPU_ACCEL_XOUT_H && reg <= MPU_GYRO_ZOUT_L))
		return; /* read-only */
	if (reg == MPU_PWR_MGMT_1 && (v & MPU_PWR_RESET)) {
		mpu_reset_registers(m); /* the bit clears itself once done (4.28) */
		m->resets++;
		return;
	}
	m->regs[reg] = v;
}

static void mpu_reply(struct mpu *m, uint8_t msg, uint8_t data) {
	avr_raise_irq(twi_input, avr_twi_irq_msg(msg, (uint8_t)(m->addr7 << 1), data));
}

/* simavr's TWI master sends START with the address byte (SLA+R/W, 8 bits), then WRITE or
 * READ per byte, and STOP; a slave ACKs synchronously, from inside this callback. */
static void mpu_twi(struct avr_irq_t *irq, uint32_t value, void *param) {
	(void)irq;
	struct mpu *m = param;
	avr_twi_msg_irq_t v = {.u.v = value};
	uint8_t msg = v.u.twi.msg;
	if ((msg & TWI_COND_STOP) && m->selected != MPU_IDLE) {
		if (m->in_burst) {
			uint64_t c = avr->cycle - m->burst_start_cycle;
			m->burst_cycles_sum += c;
			m->burst_cycles_max = c > m->burst_cycles_max ? c : m->burst_cycles_max;
			m->bursts_timed++;
		}
		m->in_burst = 0;
		m->selected = MPU_IDLE;
	}
	if (msg & TWI_COND_START) {
		m->selected = MPU_IDLE;
		m->in_burst = 0;
		if ((v.u.twi.addr >> 1) != m->addr7)
			return;
		if (m->silent_from_cycle && avr->cycle >= m->silent_from_cycle) {
			m->ignored_starts++;
			return;
		}
		int read = v.u.twi.addr & 1;
		m->selected = read ? MPU_READING : MPU_WRITING;
		m->pointer_set = 0;
		if (!read)
			m->write_start_cycle = avr->cycle;
		if (read && m->ptr == MPU_ACCEL_XOUT_H) {
			mpu_latch(m);
			m->in_burst = 1;
			m->burst_start_cycle = m->write_start_cycle;
		}
		mpu_reply(m, TWI_COND_ACK, 1);
		return;
	}
	if (m->selected == MPU_WRITING && (msg & TWI_COND_WRITE)) {
		mpu_reply(m, TWI_COND_ACK, 1);
		m->bytes_written++;
		if (!m->pointer_set) {
			m->ptr = v.u.twi.data & 0x7F;
			m->pointer_set = 1;
		} else {
			mpu_write_register(m, m->ptr, v.u.twi.data);
			m->ptr = (m->ptr + 1) & 0x7F;
		}
	} else if (m->selected == MPU_READING && (msg & TWI_COND_READ)) {
		m->bytes_read++;
		mpu_reply(m, TWI_COND_READ, m->regs[m->ptr]);
		m->ptr = (m->ptr + 1) & 0x7F;
	}
}

/* --mpu ADDR[=FILE] */
static int add_mpu(const char *spec) {
	if (mpu_count == MPU_MAX) {
		fprintf(stderr, "harness: at most %d --mpu\n", MPU_MAX);
		return -1;
	}
	char *end;
	unsigned long addr = strtoul(spec, &end, 0);
	if (addr != 0x68 && addr != 0x69) {
		fprintf(stderr, "harness: --mpu %s: the MPU-6050's addresses are 0x68 and 0x69\n", spec);
		return -1;
	}
	struct mpu *m = &mpus[mpu_count++];
	memset(m, 0, sizeof *m);
	m->addr7 = (uint8_t)addr;
	m->who_am_i = 0x68;
	mpu_reset_registers(m);
	if (*end != '=')
		return *end ? -1 : 0;
	const char *path = end + 1;
	FILE *f = fopen(path, "r");
	unsigned version = 0;
	if (!f || fscanf(f, " laptrace-mpu-counts %u", &version) != 1 || version != 1) {
		fprintf(stderr, "harness: %s: cannot open it or no 'laptrace-mpu-counts 1' header\n",
			path);
		if (f)
			fclose(f);
		return -1;
	}
	size_t cap = 4096;
	m->rows = malloc(cap * sizeof *m->rows);
	for (;;) {
		if (m->row_count == cap) {
			cap *= 2;
			m->rows = realloc(m->rows, cap * sizeof *m->rows);
		}
		int c = 0;
		for (; c < 6; c++) {
			int n;
			if (fscanf(f, "%d", &n) != 1 || n < -32768 || n > 32767)
				break;
			m->rows[m->row_count][c] = (int16_t)n;
		}
		if (c == 0 && feof(f))
			break;
		if (c != 6) {
			fprintf(stderr, "harness: %s: row %zu is not six int16 counts\n", path,
				m->row_count + 1);
			fclose(f);
			return -1;
		}
		m->row_count++;
	}
	fclose(f);
	if (m->row_count == 0) {
		fprintf(stderr, "harness: %s holds no rows\n", path);
		return -1;
	}
	return 0;
}

static void print_mpus(void) {
	for (unsigned i = 0; i < mpu_count; i++) {
		struct mpu *m = &mpus[i];
		printf(" mpu%02x_bursts=%llu mpu%02x_rows_past_end=%llu mpu%02x_reads_asleep=%llu "
		       "mpu%02x_resets=%llu mpu%02x_min_burst_gap_us=%.3f mpu%02x_bytes_read=%llu "
		       "mpu%02x_bytes_written=%llu mpu%02x_pwr_mgmt_1=%u mpu%02x_smplrt_div=%u "
		       "mpu%02x_config=%u mpu%02x_gyro_config=%u mpu%02x_accel_config=%u "
		       "mpu%02x_burst_us_mean=%.3f mpu%02x_burst_us_max=%.3f mpu%02x_ignored_starts=%llu",
		       m->addr7, (unsigned long long)m->bursts, m->addr7,
		       (unsigned long long)m->rows_past_end, m->addr7,
		       (unsigned long long)m->reads_asleep, m->addr7, (unsigned long long)m->resets,
		       m->addr7, (double)m->min_burst_gap_cycles / (double)(F_CPU_HZ / 1000000),
		       m->addr7, (unsigned long long)m->bytes_read, m->addr7,
		       (unsigned long long)m->bytes_written, m->addr7, m->regs[MPU_PWR_MGMT_1],
		       m->addr7, m->regs[MPU_SMPLRT_DIV], m->addr7, m->regs[MPU_CONFIG], m->addr7,
		       m->regs[MPU_GYRO_CONFIG], m->addr7, m->regs[MPU_ACCEL_CONFIG], m->addr7,
		       m->bursts_timed ? (double)m->burst_cycles_sum / (double)m->bursts_timed /
						 (double)(F_CPU_HZ / 1000000)
				       : 0.0,
		       m->addr7, (double)m->burst_cycles_max / (double)(F_CPU_HZ / 1000000),
		       m->addr7, (unsigned long long)m->ignored_starts);
	}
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
	fprintf(stderr, "usage: harness FIRMWARE.elf [--voltages FILE] [--mpu ADDR[=FILE]]... "
			"[--mpu-silent-from ADDR:S] [--mpu-who-am-i ADDR:VALUE] [--seconds S] [--aref-mv MV] "
			"[--wait] [--verbose]\n");
	exit(64);
}

int main(int argc, char **argv) {
	const char *elf_path = NULL, *voltages_path = NULL;
	double seconds = 10.0;
	int wait_for_go = 0;
	for (int i = 1; i < argc; i++) {
		if (!strcmp(argv[i], "--voltages") && i + 1 < argc)
			voltages_path = argv[++i];
		else if (!strcmp(argv[i], "--mpu-silent-from") && i + 1 < argc) {
			unsigned addr = 0;
			double at_s = 0;
			if (sscanf(argv[++i], "%i:%lf", &addr, &at_s) != 2 || at_s <= 0)
				usage();
			int found = 0;
			for (unsigned k = 0; k < mpu_count; k++) {
				if (mpus[k].addr7 == addr) {
					mpus[k].silent_from_cycle = (uint64_t)(at_s * (double)F_CPU_HZ);
					found = 1;
				}
			}
			if (!found) {
				fprintf(stderr, "harness: --mpu-silent-from %s: no --mpu at that address "
						"before it\n", argv[i]);
				return 2;
			}
		} else if (!strcmp(argv[i], "--mpu-who-am-i") && i + 1 < argc) {
			/* ADDR:VALUE: the part at ADDR answers VALUE (MPU-6500 0x70, MPU-9250 0x71,
			 * ICM-20689 0x98, ...), as register-compatible parts and clones do. */
			unsigned addr = 0, value = 0;
			if (sscanf(argv[++i], "%i:%i", &addr, &value) != 2 || value > 0xff)
				usage();
			int found = 0;
			for (unsigned k = 0; k < mpu_count; k++) {
				if (mpus[k].addr7 == addr) {
					mpus[k].who_am_i = (uint8_t)value;
					mpu_reset_registers(&mpus[k]);
					found = 1;
				}
			}
			if (!found) {
				fprintf(stderr, "harness: --mpu-who-am-i %s: no --mpu at that address "
						"before it\n", argv[i]);
				return 2;
			}
		} else if (!strcmp(argv[i], "--mpu") && i + 1 < argc) {
			if (add_mpu(argv[++i]))
				return 2;
		} else if (!strcmp(argv[i], "--seconds") && i + 1 < argc)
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
	twi_input = avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT);
	if (mpu_count && !twi_input) {
		fprintf(stderr, "harness: this libsimavr's atmega328p has no TWI\n");
		return 2;
	}
	for (unsigned i = 0; i < mpu_count; i++)
		avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT),
					mpu_twi, &mpus[i]);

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
	       "rows=%zu rows_past_end=%llu clipped=%llu state=%s",
	       (unsigned long long)avr->cycle, (double)avr->cycle / (double)F_CPU_HZ,
	       (unsigned long long)tx_total, (unsigned long long)rx_total,
	       (unsigned long long)conversions, row_count, (unsigned long long)rows_past_end,
	       (unsigned long long)clipped,
	       state == cpu_Crashed ? "crashed" : state == cpu_Done ? "halted" : "running");
	print_mpus();
	printf("\n");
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
