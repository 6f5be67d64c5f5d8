/* The ISR ends the previous STEP pulses first (STEP is high for one tick minus the ISR's
 * run time), switches to the next segment at a boundary (DIR and ENABLE change there, well
 * before the rising edges at the ISR's end; accumulators of axes that turn round are
 * complemented) and raises the STEP bits whose 8-bit DDA accumulator overflowed. The planner
 * computes the same sums (motion.c), so its position is the motors' position. PE3 is HIGH
 * while the ISR body runs (the load probe). */
#include "stepper.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <stddef.h>
#include <string.h>
#include <util/atomic.h>

/* Probes beside PE3 (the step ISR): PE4 HIGH while the planner runs, PE5 toggles at every
 * boundary that found no segment ready (a repeated segment). */
#define PLANNER_PROBE_BIT 4
#define UNDERRUN_PROBE_BIT 5
#define INCREMENT_SHIFT 2 /* 256 / HW_TICKS_PER_SEGMENT */
_Static_assert(HW_TICKS_PER_SEGMENT << INCREMENT_SHIFT == 256, "8-bit DDA needs 64 ticks");

/* A ring of SLOTS: the running segment and up to SLOTS - 1 = 2 ready ones (5 ms of plan
 * ahead: the planner's deadline, whatever else the CPU does). */
#define SLOTS 3
#define AHEAD (SLOTS - 1)
static segment_t segments[SLOTS];
static segment_t idle; /* no steps, every driver disabled: before the first and after a halt */
static const segment_t *volatile running = &idle;
static volatile bool halted;
static volatile uint8_t ready;  /* segments ready after the running one */
static volatile uint8_t oldest; /* index of the next to run; the planner fills oldest + ready */
uint8_t dda_accumulator[AXES] __attribute__((used)); /* named in the DDA's asm */
static volatile uint8_t ticks_left = 1;
static volatile boundary_t boundary;
static volatile uint16_t underruns;
static volatile uint8_t repeats;
static volatile bool planner_busy, planner_locked;
/* What a halt cut: the running segment and how many of its ticks had run. */
static const segment_t *cut_segment;
static uint8_t cut_ticks;

/* Eight axes of the DDA: each adds its increment to its dda_accumulator, and the carry of that
 * add, rotated into `bits`, is its STEP bit (axis first + 7 first, so bit k = axis first + k):
 * 8 cycles an axis, no branch. Z points at the segment's increments. */
#define DDA_AXIS(k)                                                                   \
	"lds __tmp_reg__, dda_accumulator+" #k "\n\t"                                     \
	"ldd %[sum], Z+" #k "\n\t"                                                    \
	"add %[sum], __tmp_reg__\n\t"                                                 \
	"sts dda_accumulator+" #k ", %[sum]\n\t"                                          \
	"rol %[bits]\n\t"

static inline uint8_t dda_slides(const uint8_t *increment)
{
	uint8_t bits, sum;
	__asm__ volatile(DDA_AXIS(7) DDA_AXIS(6) DDA_AXIS(5) DDA_AXIS(4)
	                 DDA_AXIS(3) DDA_AXIS(2) DDA_AXIS(1) DDA_AXIS(0)
	                 : [bits] "=&r"(bits), [sum] "=&r"(sum)
	                 : "z"(increment)
	                 : "memory");
	return bits;
}

static inline uint8_t dda_spins(const uint8_t *increment)
{
	uint8_t bits, sum;
	__asm__ volatile(DDA_AXIS(15) DDA_AXIS(14) DDA_AXIS(13) DDA_AXIS(12)
	                 DDA_AXIS(11) DDA_AXIS(10) DDA_AXIS(9) DDA_AXIS(8)
	                 : [bits] "=&r"(bits), [sum] "=&r"(sum)
	                 : "z"(increment)
	                 : "memory");
	return bits;
}

static inline void request_plan(void)
{
	if (!planner_busy && !planner_locked)
		TIMSK1 |= _BV(OCIE1B); /* COMPB is pending every tick: it runs right after us */
}

/* Axes that turn round: the fraction in the new direction's frame is 255 - the old one. */
static void flip(const segment_t *segment)
{
	uint8_t slides = segment->flip_slide, spins = segment->flip_spin;
	for (uint8_t axis = 0; axis < CHANNELS; axis++, slides >>= 1, spins >>= 1) {
		if (slides & 1)
			dda_accumulator[axis] = (uint8_t)~dda_accumulator[axis];
		if (spins & 1)
			dda_accumulator[CHANNELS + axis] = (uint8_t)~dda_accumulator[CHANNELS + axis];
	}
}

static inline void begin_segment(void)
{
	const segment_t *segment = running;
	if (halted) {
		segment = &idle;
	} else if (ready) {
		uint8_t next = oldest;
		segment = &segments[next];
		oldest = next == SLOTS - 1 ? 0 : next + 1;
		ready--;
		DIR_SLIDE_PORT = segment->dir_slide;
		DIR_SPIN_PORT = segment->dir_spin;
		PORTH = (PORTH & ~ENABLE_H_MASK) | segment->enable_h;
		PORTG = (PORTG & ~ENABLE_G_MASK) | segment->enable_g;
		if (segment->flip_slide | segment->flip_spin)
			flip(segment);
		request_plan();
	} else {
		/* The planner is late: run the same segment again, at the same rate. */
		if (underruns != UINT16_MAX)
			underruns++;
		PORTE ^= _BV(UNDERRUN_PROBE_BIT); /* visible in the pin log */
		if (segment != &idle && repeats != UINT8_MAX)
			repeats++;
		request_plan();
	}
	running = segment;
	boundary.home = HOME_SWITCH_PIN;
	boundary.index = INDEX_SENSOR_PIN;
	boundary.steps = segment == &idle ? NULL : segment->steps;
	boundary.count++;
}

ISR(TIMER1_COMPA_vect)
{
	PROBE_PORT |= _BV(PROBE_BIT);
	STEP_SLIDE_PORT = 0;
	STEP_SPIN_PORT = 0;
	uint8_t left = ticks_left - 1;
	if (left == 0) {
		left = HW_TICKS_PER_SEGMENT;
		begin_segment();
	}
	ticks_left = left;
	const segment_t *segment = running;
	if (segment->slides_move)
		STEP_SLIDE_PORT = dda_slides(segment->increment);
	if (segment->spins_move)
		STEP_SPIN_PORT = dda_spins(segment->increment);
	PROBE_PORT &= (uint8_t)~_BV(PROBE_BIT);
}

/* The planner: below the step ISR (interrupts on), above the main loop. It plans until no
 * segment is free; the last check and the end of planner_busy are atomic, so a boundary
 * that frees a segment meanwhile is never missed. */
ISR(TIMER1_COMPB_vect)
{
	TIMSK1 &= (uint8_t)~_BV(OCIE1B);
	planner_busy = true;
	PORTE |= _BV(PLANNER_PROBE_BIT);
	for (;;) {
		if (planner_locked || !stepper_free_segment())
			break;
		sei();
		planner_segment();
		cli();
	}
	PORTE &= (uint8_t)~_BV(PLANNER_PROBE_BIT);
	planner_busy = false;
}

void planner_lock(void) { planner_locked = true; }

void planner_unlock(void)
{
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
	{
		planner_locked = false;
		if (ready < AHEAD && !halted)
			request_plan(); /* a segment freed while locked */
	}
}

void stepper_init(void)
{
	STEP_SLIDE_DDR = 0xFF;
	STEP_SPIN_DDR = 0xFF;
	DIR_SLIDE_DDR = 0xFF;
	DIR_SPIN_DDR = 0xFF;
	PORTH |= ENABLE_H_MASK; /* HIGH = disabled */
	PORTG |= ENABLE_G_MASK;
	DDRH |= ENABLE_H_MASK;
	DDRG |= ENABLE_G_MASK;
	PROBE_DDR |= _BV(PROBE_BIT);
	DDRE |= _BV(PLANNER_PROBE_BIT) | _BV(UNDERRUN_PROBE_BIT);
	idle.enable_h = ENABLE_H_MASK;
	idle.enable_g = ENABLE_G_MASK;
	TCCR1A = 0;
	TCCR1B = _BV(WGM12) | _BV(CS10); /* CTC, clk / 1 */
	OCR1A = (uint16_t)(F_CPU / HW_TICK_HZ - 1);
	OCR1B = OCR1A / 2; /* the planner's interrupt, enabled when a segment is free */
	TIMSK1 = _BV(OCIE1A) | _BV(OCIE1B);
}

static uint8_t slot_after(uint8_t first, uint8_t n)
{
	uint8_t slot = (uint8_t)(first + n);
	return slot >= SLOTS ? (uint8_t)(slot - SLOTS) : slot;
}

segment_t *stepper_free_segment(void)
{
	uint8_t slot;
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
	{
		slot = ready < AHEAD && !halted ? slot_after(oldest, ready) : SLOTS;
	}
	return slot == SLOTS ? NULL : &segments[slot];
}

void stepper_commit(void)
{
	/* Also while halted (a halt during planning): stepper_resume() counts it as unmade. */
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { ready++; }
}

void stepper_halt(void)
{
	PORTH |= ENABLE_H_MASK;
	PORTG |= ENABLE_G_MASK;
	if (halted)
		return;
	halted = true;
	cut_segment = running == &idle ? NULL : running;
	cut_ticks = (uint8_t)(HW_TICKS_PER_SEGMENT + 1 - ticks_left);
	running = &idle;
	boundary.steps = NULL;
}

bool stepper_halted(void) { return halted; }

void stepper_resume(int16_t unmade[AXES])
{
	for (uint8_t axis = 0; axis < AXES; axis++) {
		int16_t n = 0;
		uint8_t bit = (uint8_t)(1u << (axis % CHANNELS));
		bool up = (axis < CHANNELS ? DIR_SLIDE_PORT : DIR_SPIN_PORT) & bit;
		if (cut_segment) {
			/* the overflows the rest of the cut segment would have made */
			uint16_t rest = dda_accumulator[axis] +
			                (uint16_t)(HW_TICKS_PER_SEGMENT - cut_ticks) *
			                        cut_segment->increment[axis];
			n = (int16_t)(rest >> 8);
			if (!up)
				n = (int16_t)-n;
		}
		for (uint8_t i = 0; i < ready; i++)
			n += segments[slot_after(oldest, i)].steps[axis];
		unmade[axis] = n;
	}
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
	{
		for (uint8_t axis = 0; axis < AXES; axis++) /* fraction 0 in the DIR's frame */
			dda_accumulator[axis] =
			        (axis < CHANNELS ? DIR_SLIDE_PORT : DIR_SPIN_PORT) & (1u << (axis % CHANNELS))
			                ? 0 : 255;
		ready = 0;
		cut_segment = NULL;
		repeats = 0;
		halted = false;
	}
}

uint8_t stepper_take_repeats(const segment_t **segment)
{
	uint8_t n;
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
	{
		n = repeats;
		repeats = 0;
		*segment = running == &idle ? NULL : running;
	}
	return *segment ? n : 0;
}

void stepper_last_boundary(boundary_t *out)
{
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
	{
		out->home = boundary.home;
		out->index = boundary.index;
		out->steps = boundary.steps;
		out->count = boundary.count;
		out->queued = ready ? segments[oldest].steps : NULL;
	}
}

uint16_t stepper_underruns(void)
{
	uint16_t n;
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { n = underruns; }
	return n;
}
