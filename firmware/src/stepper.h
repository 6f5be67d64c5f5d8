/* Step generation: a Timer1 ISR at HW_TICK_HZ runs a DDA over the 16 axes and writes the STEP
 * bits of all slides (PORTA) and all spins (PORTC) at once. The planner hands it segments of
 * HW_TICKS_PER_SEGMENT ticks; a segment makes exactly |steps| steps per axis, evenly spread,
 * and carries the DIR and ENABLE port bits that apply from its first tick. */
#ifndef STEPPER_H
#define STEPPER_H

#include <stdbool.h>
#include <stdint.h>

#include "config.h"

typedef struct {
	uint16_t increment[AXES]; /* DDA phase increment per tick: |steps| * 65536 / ticks */
	int8_t steps[AXES];       /* signed steps this segment makes */
	uint8_t dir_slide, dir_spin, enable_h, enable_g; /* port values from its first tick */
	bool slides_move, spins_move; /* any increment of the 8 slides / spins (else skipped) */
} segment_t;

typedef struct {
	uint8_t home, index;   /* PINK and PINB when the segment began */
	const int8_t *steps;   /* the steps of the segment that began then (NULL: idle) */
	uint16_t count;        /* increments at every segment boundary */
} boundary_t;

void stepper_init(void);
/* The segment to fill next, or NULL while the one filled before has not started. */
segment_t *stepper_free_segment(void);
void stepper_commit(void);           /* the filled segment is ready */
void stepper_last_boundary(boundary_t *out);
uint16_t stepper_underruns(void);    /* boundaries where no segment was ready */

#endif
