/* Per axis: SEEK (jog towards the sensor until it is active), LEAVE (jog away until it is
 * inactive), BACKOFF (a few steps further), APPROACH (creep back at HW_HOMING_APPROACH_SPEED,
 * at most one step per several segments, so the position where the sensor first reads active
 * is the edge even while it bounces), SETTLE (stop; the edge becomes 0). A sensor level counts
 * once DEBOUNCE_SAMPLES boundaries in a row show it. */
#include "homing.h"

#include <stdbool.h>
#include <stddef.h>

#include "config.h"
#include "motion.h"
#include "stepper.h"

#define DEBOUNCE_SAMPLES 4
#define BACKOFF_STEPS 40
#define TIMEOUT_SEGMENTS (20U * (HW_TICK_HZ / HW_TICKS_PER_SEGMENT)) /* 20 s */

enum phase { IDLE, START, SEEK, STOP_AFTER_SEEK, LEAVE, BACKOFF, APPROACH, SETTLE, DONE, FAILED };

typedef struct {
	uint8_t phase;
	bool stable;        /* debounced: sensor active */
	uint8_t run;        /* samples in a row that differ from stable */
	int32_t run_start;  /* position at the first of them */
	int32_t edge;
} homing_axis_t;

static homing_axis_t axes[AXES];
static uint8_t active_mask, done_mask;
static uint16_t elapsed[CHANNELS];
static uint16_t last_boundary;

uint8_t homing_active(void) { return active_mask; }
uint8_t homing_done(void) { return done_mask; }

void homing_start(uint8_t mask)
{
	for (uint8_t channel = 0; channel < CHANNELS; channel++) {
		if (!(mask & (1u << channel)))
			continue;
		for (uint8_t axis = channel; axis < AXES; axis += CHANNELS) {
			motion_stop(axis);
			axes[axis].phase = START;
		}
		elapsed[channel] = 0;
	}
	active_mask |= mask;
	done_mask &= (uint8_t)~mask;
}

void homing_abort(uint8_t mask)
{
	for (uint8_t axis = 0; axis < AXES; axis++)
		if ((mask & active_mask) & (1u << (axis % CHANNELS))) {
			axes[axis].phase = IDLE;
			motion_stop(axis);
		}
	active_mask &= (uint8_t)~mask;
}

static uint32_t seek_speed(uint8_t axis) { return axis < CHANNELS ? HW_SLIDE_HOMING_SPEED : HW_SPIN_HOMING_SPEED; }

/* Debounce one sample; true when the debounced level just changed. */
static bool debounce(homing_axis_t *h, bool active, int32_t position)
{
	if (active == h->stable) {
		h->run = 0;
		return false;
	}
	if (h->run++ == 0)
		h->run_start = position;
	if (h->run < DEBOUNCE_SAMPLES)
		return false;
	h->stable = active;
	h->run = 0;
	return true;
}

static void step_axis(uint8_t axis, bool active, int32_t position)
{
	homing_axis_t *h = &axes[axis];
	int8_t toward = axis < CHANNELS ? -1 : 1; /* switches at step 0, index ahead of a spin */
	if (h->phase == START) {
		h->stable = active;
		h->run = 0;
		h->phase = active ? LEAVE : SEEK;
		if (active)
			motion_jog(axis, (int8_t)-toward, seek_speed(axis) / 2);
		else
			motion_jog(axis, toward, seek_speed(axis));
		return;
	}
	bool changed = debounce(h, active, position);
	switch (h->phase) {
	case SEEK:
		if (changed && h->stable) {
			motion_halt(axis);
			h->phase = STOP_AFTER_SEEK;
		}
		break;
	case STOP_AFTER_SEEK:
		if (motion_at_rest(axis)) {
			motion_jog(axis, (int8_t)-toward, seek_speed(axis) / 2);
			h->phase = LEAVE;
		}
		break;
	case LEAVE:
		if (changed && !h->stable) {
			motion_halt(axis);
			motion_set_target(axis, h->run_start - toward * BACKOFF_STEPS);
			h->phase = BACKOFF;
		}
		break;
	case BACKOFF:
		if (motion_at_rest(axis)) {
			motion_jog(axis, toward, HW_HOMING_APPROACH_SPEED);
			h->phase = APPROACH;
		}
		break;
	case APPROACH:
		if (changed && h->stable) {
			h->edge = h->run_start;
			motion_halt(axis);
			h->phase = SETTLE;
		}
		break;
	case SETTLE:
		if (motion_at_rest(axis)) {
			motion_shift(axis, h->edge);
			h->phase = DONE;
		}
		break;
	default:
		break;
	}
}

void homing_update(void)
{
	boundary_t b;
	stepper_last_boundary(&b);
	if (b.count == last_boundary || !active_mask)
		return;
	last_boundary = b.count;
	for (uint8_t channel = 0; channel < CHANNELS; channel++) {
		uint8_t bit = (uint8_t)(1u << channel);
		if (!(active_mask & bit))
			continue;
		bool finished = true, failed = ++elapsed[channel] > TIMEOUT_SEGMENTS;
		for (uint8_t axis = channel; axis < AXES; axis += CHANNELS) {
			/* The sample was taken when the running segment began: before its steps
			 * and those of the one queued after it. */
			int32_t position = motion_position(axis) - (b.steps ? b.steps[axis] : 0) -
			                   (b.queued ? b.queued[axis] : 0);
			bool active = axis < CHANNELS ? !(b.home & bit) : !(b.index & bit);
			step_axis(axis, active, position);
			finished = finished && axes[axis].phase == DONE;
		}
		if (failed) {
			homing_abort(bit);
		} else if (finished) {
			active_mask &= (uint8_t)~bit;
			done_mask |= bit;
		}
	}
}
