/* Homing: each slide drives towards its home switch, backs off and creeps onto the switch's
 * edge, which becomes step 0; each spin does the same onto its index sensor's edge. Inputs
 * are sampled at every segment boundary and debounced, so bouncing switches are tolerated. */
#ifndef HOMING_H
#define HOMING_H

#include <stdint.h>

void homing_start(uint8_t mask);
void homing_abort(uint8_t mask); /* the channels stay not homed */
void homing_update(void);        /* once per segment, before it is planned */
uint8_t homing_active(void);     /* channels homing */
uint8_t homing_done(void);       /* channels homed since power-up (cleared by a HOME) */

#endif
