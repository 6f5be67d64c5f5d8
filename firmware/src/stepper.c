/* The ISR ends the previous STEP pulses first (STEP is high for one tick minus the ISR's
 * run time), switches to the next segment at a boundary (DIR and ENABLE change there, well
 * before the rising edges at the ISR's end) and raises the STEP bits whose DDA accumulator
 * overflowed. With increment = n * 65536 / ticks and a power-of-two tick count, an axis makes
 * exactly n steps per segment, so the planner's position is the motors' position. PE3 is
 * HIGH while the ISR body runs (the load probe). */
#include "stepper.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <stddef.h>
#include <util/atomic.h>

static segment_t segments[2];
static segment_t idle; /* no steps: runs when the planner was late */
static const segment_t *volatile running = &idle;
static volatile bool next_ready;
static uint8_t filling; /* index of the segment the planner fills */
static uint16_t accumulator[AXES];
static uint8_t ticks_left = 1;
static volatile boundary_t boundary;
static volatile uint16_t underruns;

#define DDA(axis, bits, mask)                                                         \
	do {                                                                          \
		uint16_t before = accumulator[axis];                                  \
		uint16_t after = before + segment->increment[axis];                   \
		accumulator[axis] = after;                                            \
		if (after < before)                                                   \
			bits |= (mask);                                               \
	} while (0)

static void begin_segment(void)
{
	const segment_t *segment;
	if (next_ready) {
		segment = &segments[filling];
		filling ^= 1;
		next_ready = false;
		DIR_SLIDE_PORT = segment->dir_slide;
		DIR_SPIN_PORT = segment->dir_spin;
		PORTH = (PORTH & ~ENABLE_H_MASK) | segment->enable_h;
		PORTG = (PORTG & ~ENABLE_G_MASK) | segment->enable_g;
	} else {
		segment = &idle;
		if (underruns != UINT16_MAX)
			underruns++;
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
	if (--ticks_left == 0) {
		ticks_left = HW_TICKS_PER_SEGMENT;
		begin_segment();
	}
	const segment_t *segment = running;
	uint8_t slide = 0, spin = 0;
	if (segment->slides_move) {
		DDA(0, slide, 0x01); DDA(1, slide, 0x02); DDA(2, slide, 0x04); DDA(3, slide, 0x08);
		DDA(4, slide, 0x10); DDA(5, slide, 0x20); DDA(6, slide, 0x40); DDA(7, slide, 0x80);
	}
	if (segment->spins_move) {
		DDA(8, spin, 0x01); DDA(9, spin, 0x02); DDA(10, spin, 0x04); DDA(11, spin, 0x08);
		DDA(12, spin, 0x10); DDA(13, spin, 0x20); DDA(14, spin, 0x40); DDA(15, spin, 0x80);
	}
	STEP_SLIDE_PORT = slide;
	STEP_SPIN_PORT = spin;
	PROBE_PORT &= (uint8_t)~_BV(PROBE_BIT);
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
	idle.enable_h = ENABLE_H_MASK;
	idle.enable_g = ENABLE_G_MASK;
	TCCR1A = 0;
	TCCR1B = _BV(WGM12) | _BV(CS10); /* CTC, clk / 1 */
	OCR1A = (uint16_t)(F_CPU / HW_TICK_HZ - 1);
	TIMSK1 = _BV(OCIE1A);
}

segment_t *stepper_free_segment(void) { return next_ready ? NULL : &segments[filling]; }

void stepper_commit(void) { next_ready = true; }

void stepper_last_boundary(boundary_t *out)
{
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
	{
		out->home = boundary.home;
		out->index = boundary.index;
		out->steps = boundary.steps;
		out->count = boundary.count;
	}
}

uint16_t stepper_underruns(void)
{
	uint16_t n;
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { n = underruns; }
	return n;
}
