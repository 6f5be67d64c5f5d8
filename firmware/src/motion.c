/* Fixed point, per segment of T = HW_TICKS_PER_SEGMENT / HW_TICK_HZ seconds:
 *   velocity in steps per segment * 65536 (Q16), acceleration in steps per segment^2 * 65536,
 *   position = whole steps + a fraction in 1/256 steps, which is the DDA accumulator's state.
 * Each segment an axis accelerates towards its target, cruises at its speed limit, or brakes
 * when v^2 >= 2 a d (d the distance left); it lands exactly on the target once it can stop
 * within a segment. Each segment moves at a whole DDA increment (1/256 step per tick, 100
 * steps/s), so the motors' steps fall exactly where this position crosses whole steps: no step
 * train runs ahead of the profile by more than the one step of counting. */
#include "motion.h"

#include <avr/io.h>
#include <stddef.h>
#include <string.h>

#define SEGMENT_HZ (HW_TICK_HZ / HW_TICKS_PER_SEGMENT)
#define MAX_STEPS_PER_SEGMENT (HW_TICKS_PER_SEGMENT - 1)
#define INCREMENT_PER_STEP (256U / HW_TICKS_PER_SEGMENT)
#define JOG_DISTANCE 100000L
#define MAX_ACCELERATION_Q16 (1UL << 24)

typedef struct {
	int32_t position, target, minimum, maximum;
	uint8_t fraction;     /* 1/256 steps: the DDA accumulator's state (up frame) */
	int32_t velocity;     /* Q16 steps per segment */
	uint32_t speed_limit; /* Q16 steps per segment: the configured one */
	uint32_t cruise;      /* Q16: the limit now (lower while jogging) */
	uint32_t acceleration;   /* Q16 steps per segment^2 */
	uint32_t brake_horizon;  /* beyond this distance no braking is needed */
	int8_t jog;           /* -1/+1 while jogging, else 0 */
} axis_t;

static axis_t axes[AXES];
static uint8_t dir_slide, dir_spin;

static uint32_t speed_to_q16(uint32_t steps_per_second)
{
	if (steps_per_second > HW_MAX_STEP_RATE)
		steps_per_second = HW_MAX_STEP_RATE; /* what the board sustains (README) */
	uint32_t q = (uint32_t)(((uint64_t)steps_per_second << 16) / SEGMENT_HZ);
	uint32_t most = (uint32_t)MAX_STEPS_PER_SEGMENT << 16;
	return q > most ? most : (q ? q : 1);
}

static uint32_t acceleration_to_q16(uint32_t steps_per_second2)
{
	uint64_t q = ((uint64_t)steps_per_second2 << 16) / ((uint32_t)SEGMENT_HZ * SEGMENT_HZ);
	return q > MAX_ACCELERATION_Q16 ? MAX_ACCELERATION_Q16 : (q ? (uint32_t)q : 1);
}

void motion_configure(uint8_t axis, int32_t minimum, int32_t maximum, uint32_t max_speed,
                      uint32_t max_acceleration)
{
	axis_t *a = &axes[axis];
	a->minimum = minimum;
	a->maximum = maximum;
	a->speed_limit = speed_to_q16(max_speed);
	if (!a->jog)
		a->cruise = a->speed_limit;
	a->acceleration = acceleration_to_q16(max_acceleration);
	a->brake_horizon = 0x7FFFFFFFUL / (2 * a->acceleration);
}

void motion_init(void)
{
	static const uint32_t speed[2][CHANNELS] = {HW_SLIDE_MAX_SPEED, HW_SPIN_MAX_SPEED};
	static const uint32_t acceleration[2][CHANNELS] = {HW_SLIDE_MAX_ACCELERATION,
	                                                   HW_SPIN_MAX_ACCELERATION};
	memset(axes, 0, sizeof axes);
	dir_slide = dir_spin = 0xFF; /* every DDA frame up: accumulator 0 = fraction 0 */
	/* Until CONFIGURE: no position limits (docs/protocol.md), the config's speed limits. */
	for (uint8_t axis = 0; axis < AXES; axis++)
		motion_configure(axis, INT32_MIN, INT32_MAX, speed[axis / CHANNELS][axis % CHANNELS],
		                 acceleration[axis / CHANNELS][axis % CHANNELS]);
}

bool motion_in_range(uint8_t axis, int32_t target)
{
	return axes[axis].minimum <= target && target <= axes[axis].maximum;
}

void motion_set_target(uint8_t axis, int32_t target) { axes[axis].target = target; }

int32_t motion_position(uint8_t axis) { return axes[axis].position; }

bool motion_at_rest(uint8_t axis)
{
	return axes[axis].velocity == 0 && axes[axis].position == axes[axis].target && !axes[axis].jog;
}

static void end_jog(axis_t *a)
{
	a->jog = 0;
	a->cruise = a->speed_limit;
}

void motion_stop(uint8_t axis)
{
	axis_t *a = &axes[axis];
	end_jog(a);
	a->velocity = 0; /* the fraction stays: it is the DDA's state */
	a->target = a->position;
}

void motion_halt(uint8_t axis)
{
	axis_t *a = &axes[axis];
	end_jog(a);
	/* Stop where braking at the limit ends: v^2 / 2a steps ahead (rare: float is fine). */
	float v = (float)a->velocity / 65536.0f, acc = (float)a->acceleration / 65536.0f;
	int32_t ahead = (int32_t)(v * v / (2.0f * acc) + 1.0f);
	a->target = a->position + (a->velocity >= 0 ? ahead : -ahead);
}

void motion_jog(uint8_t axis, int8_t direction, uint32_t speed)
{
	axis_t *a = &axes[axis];
	a->jog = direction;
	uint32_t cruise = speed_to_q16(speed);
	a->cruise = cruise < a->speed_limit ? cruise : a->speed_limit;
}

void motion_shift(uint8_t axis, int32_t origin)
{
	axis_t *a = &axes[axis];
	a->position -= origin;
	a->target -= origin;
}

/* The velocity for the next segment, in the frame where the target lies ahead (d >= 0). */
static int32_t next_velocity(const axis_t *a, int32_t v, uint32_t d)
{
	int32_t acc = (int32_t)a->acceleration;
	if (v < 0)
		return v + acc; /* moving away: turn round */
	bool brake = false;
	if (d <= a->brake_horizon) {
		uint32_t v8 = (uint32_t)v >> 8; /* steps/segment * 256 */
		brake = v8 * v8 >= 2 * a->acceleration * d;
	}
	if (brake)
		return v > acc ? v - acc : 0;
	if ((uint32_t)v > a->cruise) { /* slower limit (jog ended, CONFIGURE): brake to it */
		int32_t slower = v - acc;
		return slower > (int32_t)a->cruise ? slower : (int32_t)a->cruise;
	}
	v += acc;
	return (uint32_t)v > a->cruise ? (int32_t)a->cruise : v;
}

/* Travel of one segment at `increment` (1/256 step per tick) in direction `up`: the DDA's
 * accumulator is the position's fraction in the frame of the direction (up: f, down: 255 - f,
 * so a step falls exactly where the position crosses a whole step); returns the signed steps
 * and leaves the fraction where the DDA's accumulator ends. */
static int8_t travel(axis_t *a, uint8_t increment, bool up)
{
	uint8_t accumulator = up ? a->fraction : (uint8_t)~a->fraction;
	uint16_t total = accumulator + ((uint16_t)increment << 6);
	uint8_t end = (uint8_t)total;
	a->fraction = up ? end : (uint8_t)~end;
	int8_t steps = (int8_t)(total >> 8);
	a->position += up ? steps : -steps;
	return up ? steps : (int8_t)-steps;
}

/* One segment of one axis: its DDA increment and direction (the steps follow from them). */
static uint8_t plan_axis(axis_t *a, bool *up)
{
	if (a->jog)
		a->target = a->position + a->jog * JOG_DISTANCE;
	if (a->velocity == 0 && a->position == a->target)
		return 0;
	int32_t distance = a->target - a->position;
	bool reverse = distance < 0 || (distance == 0 && a->velocity < 0);
	uint32_t d = (uint32_t)(reverse ? -distance : distance);
	int32_t before = reverse ? -a->velocity : a->velocity;
	int32_t v = next_velocity(a, before, d);
	*up = !reverse;
	/* Land once the target is within this segment's travel and the axis can stop in it: the
	 * least increment that makes exactly d steps (the fraction ends below a quarter step). */
	if (d < 64 && v >= 0 && before >= 0 && (uint32_t)before <= a->acceleration) {
		uint8_t accumulator = reverse ? (uint8_t)~a->fraction : a->fraction;
		int32_t left = ((int32_t)d << 16) - ((int32_t)accumulator << 8);
		if (v >= left) {
			a->velocity = 0;
			int16_t needed = (int16_t)((d << 8) - accumulator); /* 1/256 steps */
			return needed > 0 ? (uint8_t)((needed + 63) >> 6) : 0;
		}
	}
	a->velocity = reverse ? -v : v;
	*up = a->velocity > 0; /* (v < 0: still moving away from the target) */
	uint32_t speed = (uint32_t)(v < 0 ? -v : v);
	uint8_t increment = (uint8_t)(speed >> 14); /* Q16 per segment -> 1/256 per tick */
	return increment || !speed ? increment : 1; /* slowest motion: 100 steps/s */
}

void motion_advance(const segment_t *segment, uint8_t times)
{
	while (times--)
		for (uint8_t axis = 0; axis < AXES; axis++) {
			uint8_t dir = axis < CHANNELS ? segment->dir_slide : segment->dir_spin;
			if (segment->increment[axis])
				travel(&axes[axis], segment->increment[axis],
				       dir & (1u << (axis % CHANNELS)));
		}
}

void motion_resume(const int16_t unmade[AXES])
{
	dir_slide = DIR_SLIDE_PORT; /* the queued segments' directions never applied */
	dir_spin = DIR_SPIN_PORT;
	for (uint8_t axis = 0; axis < AXES; axis++) {
		axes[axis].position -= unmade[axis];
		axes[axis].fraction = 0; /* stepper_resume() set the accumulators to match */
	}
}

bool motion_plan(uint8_t enabled_mask)
{
	segment_t *segment = stepper_free_segment();
	if (!segment)
		return false; /* a halt came while planning */
	uint8_t flip_slide = 0, flip_spin = 0;
	bool slides_move = false, spins_move = false;
	for (uint8_t axis = 0; axis < AXES; axis++) {
		uint8_t channel_bit = (uint8_t)(1u << (axis % CHANNELS));
		bool slide = axis < CHANNELS;
		uint8_t *dir = slide ? &dir_slide : &dir_spin;
		uint8_t increment = 0;
		bool up = *dir & channel_bit;
		if (enabled_mask & channel_bit)
			increment = plan_axis(&axes[axis], &up);
		else if (axes[axis].velocity || axes[axis].jog)
			motion_stop(axis);
		int8_t steps = 0;
		if (increment) {
			if (up != (bool)(*dir & channel_bit)) { /* the DDA's frame turns round */
				*dir ^= channel_bit;
				*(slide ? &flip_slide : &flip_spin) |= channel_bit;
			}
			steps = travel(&axes[axis], increment, up);
			*(slide ? &slides_move : &spins_move) = true;
		}
		segment->steps[axis] = steps;
		segment->increment[axis] = increment;
	}
	segment->flip_slide = flip_slide;
	segment->flip_spin = flip_spin;
	segment->slides_move = slides_move;
	segment->spins_move = spins_move;
	segment->dir_slide = dir_slide;
	segment->dir_spin = dir_spin;
	uint8_t enable_h = ENABLE_H_MASK, enable_g = ENABLE_G_MASK; /* LOW = enabled */
	static const uint8_t bit[CHANNELS] = {ENABLE0_BIT, ENABLE1_BIT, ENABLE2_BIT, ENABLE3_BIT,
	                                      ENABLE4_BIT, ENABLE5_BIT, ENABLE6_BIT, ENABLE7_BIT};
	for (uint8_t channel = 0; channel < CHANNELS; channel++) {
		if (!(enabled_mask & (1u << channel)))
			continue;
		if (channel < 4)
			enable_h &= (uint8_t)~_BV(bit[channel]);
		else
			enable_g &= (uint8_t)~_BV(bit[channel]);
	}
	segment->enable_h = enable_h;
	segment->enable_g = enable_g;
	stepper_commit();
	return true;
}
