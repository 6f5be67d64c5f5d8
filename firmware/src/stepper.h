/* Step generation: a Timer1 ISR at HW_TICK_HZ runs a DDA over the 16 axes and writes the STEP
 * bits of all slides (PORTA) and all spins (PORTC) at once. The planner hands it segments of
 * HW_TICKS_PER_SEGMENT ticks; a segment makes exactly |steps| steps per axis, evenly spread,
 * and carries the DIR and ENABLE port bits that apply from its first tick.
 *
 * The planner runs in the Timer1 COMPB interrupt with interrupts enabled (below the step ISR,
 * above the main loop, which handles frames): it fills the free segment as soon as one is
 * free (up to two ahead of the running one), whatever the main loop is doing.
 * An axis' accumulator carries over from segment to segment: it is the fraction of the
 * position (in the frame of the direction), so the steps fall exactly where the planned
 * position crosses whole steps. The main loop excludes it with planner_lock() while it
 * changes motion state. A boundary with no segment ready repeats the running one (no speed
 * jump) and is counted; the planner then adds the repeated steps to its positions. */
#ifndef STEPPER_H
#define STEPPER_H

#include <stdbool.h>
#include <stdint.h>

#include "config.h"

typedef struct {
	uint8_t increment[AXES]; /* DDA increment per tick, 1/256 steps (<= 252: 25 200 steps/s) */
	int8_t steps[AXES];      /* the signed steps it makes (the planner's arithmetic) */
	uint8_t dir_slide, dir_spin, enable_h, enable_g; /* port values from its first tick */
	uint8_t flip_slide, flip_spin; /* axes whose direction turns here: accumulator = ~itself */
	bool slides_move, spins_move; /* any increment of the 8 slides / spins (else skipped) */
} segment_t;

typedef struct {
	uint8_t home, index;   /* PINK and PINB when the segment began */
	const int8_t *steps;   /* the steps of the segment that began then (NULL: idle) */
	uint16_t count;        /* increments at every segment boundary */
	const int8_t *queued;  /* the steps of the segment ready after it, if any (at most one
	                          while the planner runs: the third slot is the one it fills) */
} boundary_t;

void stepper_init(void);
/* Planner context only: the segment to fill next, or NULL (none free, or halted). */
segment_t *stepper_free_segment(void);
void stepper_commit(void);           /* the filled segment is ready */
void stepper_last_boundary(boundary_t *out);
/* Planner context: boundaries that repeated the running segment since the last call, and
 * that segment's steps (each repeat made them once more). */
uint8_t stepper_take_repeats(const segment_t **segment);
uint16_t stepper_underruns(void);    /* boundaries where no segment was ready (repeats) */

/* Stop at once (any context, interrupts off): every ENABLE HIGH, the running segment cut,
 * nothing more starts until stepper_resume(). Idempotent. */
void stepper_halt(void);
bool stepper_halted(void);
/* Main loop, planner locked, after a halt: the planned steps per axis that were not made
 * (the rest of the cut segment and the one queued), then the generator runs again. */
void stepper_resume(int16_t unmade[AXES]);

/* The planner, called from the COMPB interrupt (main.c). */
void planner_segment(void);
void planner_lock(void);   /* main loop: the planner does not run until planner_unlock() */
void planner_unlock(void);

#endif
