/*
 * foosball_sim: the table's firmware, unmodified, in an ATmega2560 simulated by libsimavr.
 *
 *   foosball_sim --firmware ELF --link PATH [--pins-log FILE] [--speed 1.0] [--bounce-us 0]
 *                [--start P0,...,P15] [--seed N]
 *
 * UART0 is connected to a new pty whose slave side the symlink PATH points at (bridge_node
 * opens PATH). A model of the table's 16 motors turns STEP/DIR/ENABLE pin changes into true
 * positions and drives the home switches and index sensors from them; commands on stdin press
 * the emergency stop and read the model (see the contract in firmware/README.md). Simulated
 * time is paced to wall time times --speed (0 = as fast as possible); the lag when the
 * simulation cannot keep up is counted. --pins-log records every port change and every UART
 * byte with its simulated time as 16-byte little-endian records.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <simavr/avr_extint.h>
#include <simavr/avr_ioport.h>
#include <simavr/avr_uart.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>
#include <simavr/sim_irq.h>
#include <simavr/sim_time.h>

#include "hardware.h"

#define AXES 16
#define CHANNELS 8
#define F_CPU_HZ 16000000UL
/* simavr's UART delivers a received byte to the AVR every 352 cycles at UBRR 1 with U2X
 * (measured: it counts 11 bits of 32 cycles); bytes are fed to RX at that pace, so the pin
 * log's 'R' record is when the AVR gets the byte (a faster feed queues them in simavr's FIFO
 * and the AVR sees each up to a millisecond after its record). */
#define RX_BYTE_CYCLES 352
#define POLL_CYCLES 4000          /* 250 us of simulated time between I/O polls */
/* Behind the wall clock by up to this much (a scheduling stall on a busy machine), the
 * simulation runs flat out until it has caught up (it runs several times real time); behind by
 * more, the deficit is counted as lag and pacing goes on from there. */
#define LAG_REANCHOR_NS 50000000LL
#define QUEUE_SIZE 65536

/* --- options and state ------------------------------------------------------------------ */

static struct {
	const char *firmware, *link, *pins_log;
	double speed;
	uint32_t bounce_us;
	uint64_t seed;
	int32_t start[AXES];
} opt = {.speed = 1.0, .seed = 1};

static avr_t *avr;
static FILE *pins_log;
static volatile sig_atomic_t quit_requested;
static int pty_master = -1, pty_slave = -1;

typedef struct {
	uint8_t data[QUEUE_SIZE];
	size_t head, count;
} queue_t;
static queue_t rx_queue, tx_queue; /* host -> AVR, AVR -> host */
static int uart_xon = 1, rx_pump_running;

static uint8_t port_out[128], port_ddr[128]; /* by port letter */
static int64_t position[AXES];

typedef struct {
	char port;
	int bit;
	int model; /* the true level (1 = HIGH) */
	int level; /* what the pin shows now (differs while bouncing) */
	avr_cycle_count_t bounce_end;
	int bouncing;
} input_t;
static input_t inputs[AXES + 1]; /* home switches 0-7, index sensors 8-15, e-stop 16 */
static uint8_t input_byte[128];  /* K, B, D as the harness drives them */

static struct timespec wall_start;
static int64_t lag_ns;

/* --- small helpers ----------------------------------------------------------------------- */

static uint64_t rng_state;
static uint32_t random_u32(void) /* xorshift64*: seeded, reproducible bounce */
{
	rng_state ^= rng_state >> 12;
	rng_state ^= rng_state << 25;
	rng_state ^= rng_state >> 27;
	return (uint32_t)((rng_state * 2685821657736338717ULL) >> 32);
}

static int64_t now_ns(void)
{
	struct timespec t;
	clock_gettime(CLOCK_MONOTONIC, &t);
	return (int64_t)(t.tv_sec - wall_start.tv_sec) * 1000000000LL + (t.tv_nsec - wall_start.tv_nsec);
}

static uint64_t sim_ns(void) { return avr->cycle * 1000ULL / (F_CPU_HZ / 1000000ULL); }

static void log_record(char kind, uint8_t value)
{
	if (!pins_log)
		return;
	uint8_t record[16] = {0};
	uint64_t t = sim_ns();
	for (int i = 0; i < 8; i++)
		record[i] = (uint8_t)(t >> (8 * i));
	record[8] = (uint8_t)kind;
	record[9] = value;
	fwrite(record, sizeof record, 1, pins_log);
}

static void queue_push(queue_t *q, uint8_t byte)
{
	if (q->count == QUEUE_SIZE) { /* nobody reads: drop the oldest */
		q->head = (q->head + 1) % QUEUE_SIZE;
		q->count--;
	}
	q->data[(q->head + q->count++) % QUEUE_SIZE] = byte;
}

static uint8_t queue_pop(queue_t *q)
{
	uint8_t byte = q->data[q->head];
	q->head = (q->head + 1) % QUEUE_SIZE;
	q->count--;
	return byte;
}

/* --- inputs: switches, sensors, e-stop (with bounce) ------------------------------------- */

static void drive_pin(input_t *in, int level)
{
	in->level = level;
	uint8_t mask = (uint8_t)(1u << in->bit);
	uint8_t before = input_byte[(int)in->port];
	input_byte[(int)in->port] = level ? (before | mask) : (before & ~mask);
	avr_ioport_external_t external = {
		.name = in->port, .mask = in->port == 'D' ? 0x01 : 0xFF,
		.value = input_byte[(int)in->port]};
	avr_ioctl(avr, AVR_IOCTL_IOPORT_SET_EXTERNAL(in->port), &external);
	avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(in->port), in->bit), level);
	if (input_byte[(int)in->port] != before)
		log_record(in->port, input_byte[(int)in->port]);
}

static avr_cycle_count_t bounce_timer(avr_t *a, avr_cycle_count_t when, void *param)
{
	input_t *in = param;
	if (when >= in->bounce_end) {
		in->bouncing = 0;
		drive_pin(in, in->model);
		return 0;
	}
	drive_pin(in, !in->level); /* chatter: toggle after a random 1 .. bounce/4 us */
	uint32_t span = opt.bounce_us / 4 ? opt.bounce_us / 4 : 1;
	avr_cycle_count_t next = when + avr_usec_to_cycles(a, 1 + random_u32() % span);
	return next < in->bounce_end ? next : in->bounce_end;
}

static void set_input(input_t *in, int model)
{
	if (model == in->model)
		return;
	in->model = model;
	if (opt.bounce_us == 0) {
		drive_pin(in, model);
		return;
	}
	drive_pin(in, model); /* the first contact is at the true change */
	in->bounce_end = avr->cycle + avr_usec_to_cycles(avr, opt.bounce_us);
	if (!in->bouncing) {
		in->bouncing = 1;
		uint32_t span = opt.bounce_us / 4 ? opt.bounce_us / 4 : 1;
		avr_cycle_timer_register(avr, avr_usec_to_cycles(avr, 1 + random_u32() % span),
		                         bounce_timer, in);
	}
}

/* The sensor level of an axis from its true position (LOW = at the switch or the index). */
static int sensor_level(int axis)
{
	int64_t p = position[axis];
	if (axis < CHANNELS)
		return p > 0;
	int64_t phase = ((p % HW_SPIN_STEPS_PER_TURN) + HW_SPIN_STEPS_PER_TURN) % HW_SPIN_STEPS_PER_TURN;
	return phase >= HW_INDEX_WIDTH;
}

/* --- the motor model ---------------------------------------------------------------------- */

static int channel_enabled(int channel)
{
	static const char port[CHANNELS] = {'H', 'H', 'H', 'H', 'G', 'G', 'G', 'G'};
	static const int bit[CHANNELS] = {ENABLE0_BIT, ENABLE1_BIT, ENABLE2_BIT, ENABLE3_BIT,
	                                  ENABLE4_BIT, ENABLE5_BIT, ENABLE6_BIT, ENABLE7_BIT};
	uint8_t mask = (uint8_t)(1u << bit[channel]);
	return (port_ddr[(int)port[channel]] & mask) && !(port_out[(int)port[channel]] & mask);
}

static void steps(char step_port, char dir_port, int first_axis, uint8_t rising)
{
	for (int bit = 0; bit < 8; bit++) {
		if (!(rising & (1u << bit)) || !(port_ddr[(int)step_port] & (1u << bit)))
			continue;
		if (!channel_enabled(bit))
			continue; /* a disabled driver ignores STEP */
		int axis = first_axis + bit;
		position[axis] += (port_out[(int)dir_port] >> bit) & 1 ? 1 : -1;
		set_input(&inputs[axis], sensor_level(axis));
	}
}

static void port_written(struct avr_irq_t *irq, uint32_t value, void *param)
{
	char port = (char)(intptr_t)param;
	uint8_t before = port_out[(int)port];
	port_out[(int)port] = (uint8_t)value;
	if ((uint8_t)value == before)
		return;
	log_record(port, (uint8_t)value);
	uint8_t rising = (uint8_t)value & ~before;
	if (port == STEP_SLIDE_LETTER)
		steps(STEP_SLIDE_LETTER, DIR_SLIDE_LETTER, 0, rising);
	else if (port == STEP_SPIN_LETTER)
		steps(STEP_SPIN_LETTER, DIR_SPIN_LETTER, CHANNELS, rising);
}

static void ddr_written(struct avr_irq_t *irq, uint32_t value, void *param)
{
	port_ddr[(intptr_t)param] = (uint8_t)value;
}

/* --- UART0 <-> pty ------------------------------------------------------------------------ */

static void uart_output(struct avr_irq_t *irq, uint32_t value, void *param)
{
	log_record('T', (uint8_t)value);
	queue_push(&tx_queue, (uint8_t)value);
}

static avr_cycle_count_t rx_pump(avr_t *a, avr_cycle_count_t when, void *param)
{
	if (rx_queue.count && uart_xon) {
		uint8_t byte = queue_pop(&rx_queue);
		log_record('R', byte);
		avr_raise_irq(avr_io_getirq(a, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT), byte);
	}
	if (!rx_queue.count) {
		rx_pump_running = 0;
		return 0;
	}
	return when + RX_BYTE_CYCLES;
}

static void uart_xon_hook(struct avr_irq_t *irq, uint32_t value, void *param) { uart_xon = 1; }
static void uart_xoff_hook(struct avr_irq_t *irq, uint32_t value, void *param) { uart_xon = 0; }

static int open_pty(void)
{
	pty_master = posix_openpt(O_RDWR | O_NOCTTY);
	if (pty_master < 0 || grantpt(pty_master) || unlockpt(pty_master))
		return -1;
	const char *slave = ptsname(pty_master);
	pty_slave = open(slave, O_RDWR | O_NOCTTY); /* held open: the master never reads EIO */
	if (pty_slave < 0)
		return -1;
	struct termios tio;
	tcgetattr(pty_slave, &tio);
	cfmakeraw(&tio);
	tcsetattr(pty_slave, TCSANOW, &tio);
	fcntl(pty_master, F_SETFL, fcntl(pty_master, F_GETFL) | O_NONBLOCK);
	char temporary[4096];
	snprintf(temporary, sizeof temporary, "%s.new", opt.link);
	unlink(temporary);
	if (symlink(slave, temporary) || rename(temporary, opt.link)) /* atomic replace */
		return -1;
	printf("READY %s\n", slave);
	fflush(stdout);
	return 0;
}

/* --- stdin commands --------------------------------------------------------------------- */

static void command(char *line)
{
	char *end = line + strlen(line);
	while (end > line && (end[-1] == '\n' || end[-1] == '\r' || end[-1] == ' '))
		*--end = 0;
	unsigned long value;
	if (sscanf(line, "estop %lu", &value) == 1) {
		set_input(&inputs[AXES], value != 0);
		puts("OK");
	} else if (sscanf(line, "bounce %lu", &value) == 1) {
		opt.bounce_us = (uint32_t)value;
		puts("OK");
	} else if (strcmp(line, "position") == 0) {
		printf("POSITION %llu", (unsigned long long)sim_ns());
		for (int axis = 0; axis < AXES; axis++)
			printf(" %lld", (long long)position[axis]);
		putchar('\n');
	} else if (strcmp(line, "time") == 0) {
		printf("TIME %llu %lld\n", (unsigned long long)sim_ns(), (long long)lag_ns);
	} else if (strcmp(line, "quit") == 0) {
		quit_requested = 1;
		return;
	} else if (line[0]) {
		printf("ERROR unknown command: %s\n", line);
	} else {
		return;
	}
	fflush(stdout);
	if (pins_log)
		fflush(pins_log);
}

static void read_stdin(void)
{
	static char line[4096];
	static size_t length;
	for (;;) {
		ssize_t n = read(STDIN_FILENO, line + length, 1);
		if (n == 0) {
			quit_requested = 1; /* EOF */
			return;
		}
		if (n < 0)
			return;
		if (line[length] == '\n' || length + 2 >= sizeof line) {
			line[length + 1] = 0;
			length = 0;
			command(line);
		} else {
			length++;
		}
	}
}

/* --- I/O poll and pacing ------------------------------------------------------------------ */

static avr_cycle_count_t poll_io(avr_t *a, avr_cycle_count_t when, void *param)
{
	uint8_t buffer[4096];
	ssize_t n;
	while ((n = read(pty_master, buffer, sizeof buffer)) > 0)
		for (ssize_t i = 0; i < n; i++)
			queue_push(&rx_queue, buffer[i]);
	if (rx_queue.count && !rx_pump_running) {
		rx_pump_running = 1;
		avr_cycle_timer_register(a, RX_BYTE_CYCLES, rx_pump, NULL);
	}
	while (tx_queue.count) {
		size_t run = tx_queue.count;
		if (tx_queue.head + run > QUEUE_SIZE)
			run = QUEUE_SIZE - tx_queue.head;
		n = write(pty_master, tx_queue.data + tx_queue.head, run);
		if (n <= 0)
			break;
		tx_queue.head = (tx_queue.head + (size_t)n) % QUEUE_SIZE;
		tx_queue.count -= (size_t)n;
	}
	read_stdin();
	if (opt.speed > 0) {
		int64_t due = (int64_t)((double)sim_ns() / opt.speed) + lag_ns; /* wall ns */
		int64_t ahead = due - now_ns();
		if (ahead > 0) {
			struct timespec pause = {ahead / 1000000000LL, ahead % 1000000000LL};
			nanosleep(&pause, NULL);
		} else if (-ahead > LAG_REANCHOR_NS) {
			lag_ns += -ahead; /* too far behind to make up: count it, go on from here */
		}
	}
	static int64_t last_flush;
	if (pins_log && now_ns() - last_flush > 100000000LL) {
		fflush(pins_log);
		last_flush = now_ns();
	}
	return when + POLL_CYCLES;
}

/* --- set-up ---------------------------------------------------------------------------- */

static void on_signal(int signum) { quit_requested = 1; }
static void sleep_nothing(avr_t *a, avr_cycle_count_t how_long) {}

static void usage(void)
{
	fprintf(stderr, "usage: foosball_sim --firmware ELF --link PATH [--pins-log FILE] "
	                "[--speed 1.0] [--bounce-us 0] [--start P0,...,P15] [--seed N]\n");
	exit(2);
}

static void parse_arguments(int argc, char **argv)
{
	static const int32_t centre[CHANNELS] = HW_SLIDE_ZERO_OFFSET;
	for (int axis = 0; axis < AXES; axis++)
		opt.start[axis] = axis < CHANNELS ? centre[axis] : 1000; /* 1000 steps past an index */
	for (int i = 1; i < argc; i++) {
		const char *name = argv[i], *value = i + 1 < argc ? argv[i + 1] : NULL;
		if (!value)
			usage();
		i++;
		if (!strcmp(name, "--firmware"))
			opt.firmware = value;
		else if (!strcmp(name, "--link"))
			opt.link = value;
		else if (!strcmp(name, "--pins-log"))
			opt.pins_log = value;
		else if (!strcmp(name, "--speed"))
			opt.speed = atof(value);
		else if (!strcmp(name, "--bounce-us"))
			opt.bounce_us = (uint32_t)strtoul(value, NULL, 10);
		else if (!strcmp(name, "--seed"))
			opt.seed = strtoull(value, NULL, 10);
		else if (!strcmp(name, "--start")) {
			char *cursor = (char *)value;
			for (int axis = 0; axis < AXES; axis++) {
				char *end;
				opt.start[axis] = (int32_t)strtol(cursor, &end, 10);
				if (end == cursor || (axis < AXES - 1 && *end != ',')) {
					fprintf(stderr, "foosball_sim: --start needs 16 comma-separated steps\n");
					exit(2);
				}
				cursor = end + 1;
			}
		} else
			usage();
	}
	if (!opt.firmware || !opt.link)
		usage();
}

int main(int argc, char **argv)
{
	parse_arguments(argc, argv);
	rng_state = opt.seed * 0x9E3779B97F4A7C15ULL + 1;
	fflush(stdout);
	int real_stdout = dup(STDOUT_FILENO); /* simavr chats on stdout: READY is the only line */
	dup2(STDERR_FILENO, STDOUT_FILENO);
	elf_firmware_t firmware;
	memset(&firmware, 0, sizeof firmware);
	if (elf_read_firmware(opt.firmware, &firmware)) {
		fprintf(stderr, "foosball_sim: cannot read %s\n", opt.firmware);
		return 1;
	}
	avr = avr_make_mcu_by_name("atmega2560");
	if (!avr) {
		fprintf(stderr, "foosball_sim: simavr has no atmega2560\n");
		return 1;
	}
	avr_init(avr);
	avr_load_firmware(avr, &firmware);
	fflush(stdout);
	dup2(real_stdout, STDOUT_FILENO);
	close(real_stdout);
	avr->frequency = F_CPU_HZ;
	avr->log = LOG_ERROR;
	avr->sleep = sleep_nothing; /* pacing is ours, not simavr's usleep */

	if (opt.pins_log && !(pins_log = fopen(opt.pins_log, "wb"))) {
		fprintf(stderr, "foosball_sim: cannot write %s: %s\n", opt.pins_log, strerror(errno));
		return 1;
	}
	static const char outputs[] = {'A', 'C', 'L', 'F', 'G', 'H', 'E'};
	for (size_t i = 0; i < sizeof outputs; i++) {
		intptr_t port = outputs[i];
		avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(port),
		                                      IOPORT_IRQ_REG_PORT), port_written, (void *)port);
		avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(port),
		                                      IOPORT_IRQ_DIRECTION_ALL), ddr_written, (void *)port);
	}
	uint32_t flags = 0; /* no stdio echo, no usleep while the firmware polls */
	avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
	                        uart_output, NULL);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON),
	                        uart_xon_hook, NULL);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF),
	                        uart_xoff_hook, NULL);

	/* simavr polls a low INTn pin on every cycle while "strict" level triggering is on (its
	 * default), whatever ISC mode the firmware chose: the e-stop input (INT0, closed = LOW)
	 * and the probe outputs PE4/PE5 (INT4/INT5) made that poll most of the simulation's cost.
	 * The firmware uses INT0 on any edge and no other INTn. */
	for (uint8_t extint = 0; extint < 8; extint++)
		avr_extint_set_strict_lvl_trig(avr, extint, 0);
	input_byte['K'] = input_byte['B'] = 0xFF;
	input_byte['D'] = 0xFE; /* e-stop closed (LOW); PD1-7 are not modelled */
	for (int axis = 0; axis < AXES; axis++) {
		position[axis] = opt.start[axis];
		inputs[axis] = (input_t){.port = axis < CHANNELS ? HOME_SWITCH_LETTER : INDEX_SENSOR_LETTER,
		                         .bit = axis % CHANNELS, .model = -1};
		inputs[axis].model = sensor_level(axis);
		drive_pin(&inputs[axis], inputs[axis].model);
	}
	inputs[AXES] = (input_t){.port = 'D', .bit = ESTOP_BIT, .model = 0};
	drive_pin(&inputs[AXES], 0);

	if (open_pty()) {
		fprintf(stderr, "foosball_sim: cannot set up the pty at %s: %s\n", opt.link,
		        strerror(errno));
		return 1;
	}
	fcntl(STDIN_FILENO, F_SETFL, fcntl(STDIN_FILENO, F_GETFL) | O_NONBLOCK);
	signal(SIGTERM, on_signal);
	signal(SIGINT, on_signal);
	signal(SIGPIPE, SIG_IGN);
	clock_gettime(CLOCK_MONOTONIC, &wall_start);
	avr_cycle_timer_register(avr, POLL_CYCLES, poll_io, NULL);

	int state = cpu_Running;
	while (!quit_requested && (state == cpu_Running || state == cpu_Sleeping))
		state = avr_run(avr);
	if (state == cpu_Crashed)
		fprintf(stderr, "foosball_sim: the firmware crashed at pc 0x%06x\n", avr->pc);
	if (pins_log)
		fclose(pins_log);
	unlink(opt.link);
	return state == cpu_Crashed ? 1 : 0;
}
