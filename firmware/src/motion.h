/* Motion planner: a trapezoidal profile per axis (speed and acceleration limits of
 * CONFIGURE), integrated once per segment in fixed point; each segment's whole steps go to
 * the step generator. Positions are in steps and are exactly the steps made. */
#ifndef MOTION_H
#define MOTION_H

#include <stdbool.h>
#include <stdint.h>

#include "config.h"
#include "stepper.h"

void motion_init(void);
void motion_configure(uint8_t axis, int32_t minimum, int32_t maximum, uint32_t max_speed,
                      uint32_t max_acceleration);
bool motion_in_range(uint8_t axis, int32_t target);
void motion_set_target(uint8_t axis, int32_t target);
void motion_stop(uint8_t axis);       /* at once: the position becomes the target */
void motion_halt(uint8_t axis);       /* brake at the acceleration limit, then stay */
void motion_jog(uint8_t axis, int8_t direction, uint32_t speed); /* until halted */
bool motion_at_rest(uint8_t axis);    /* not moving and at its target */
int32_t motion_position(uint8_t axis);
void motion_shift(uint8_t axis, int32_t origin); /* position origin becomes 0 */
/* After a halt: the planned steps the motors did not make come off the positions, and the
 * fractions and directions are the step generator's again (stepper_resume()). */
void motion_resume(const int16_t unmade[AXES]);
/* A segment the step generator ran `times` more (a late planner): the positions go on. */
void motion_advance(const segment_t *segment, uint8_t times);

/* Plans one segment if the step generator has room; channels outside enabled_mask are
 * disabled and do not move. Returns whether it planned one. */
bool motion_plan(uint8_t enabled_mask);

#endif
