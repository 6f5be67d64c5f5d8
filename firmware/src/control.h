/* The firmware's state and its actions: enabling, emergency stop (message and INT0 input),
 * the host watchdog, targets and limits. protocol.c decides what a frame may do; this module
 * does it. */
#ifndef CONTROL_H
#define CONTROL_H

#include <stdbool.h>
#include <stdint.h>

typedef struct {
	uint8_t enabled;          /* channel mask */
	bool estop_latched;
	bool watchdog_tripped;
	uint16_t watchdog_ms;     /* 0 = off */
	uint32_t last_frame_ms;   /* clock_ms() of the last frame with a valid CRC */
} control_t;

extern control_t control;

void control_init(void);
bool control_estop_input(void);        /* the e-stop input is HIGH (pressed or wire broken) */
void control_emergency_stop(void);     /* stop, disable, abort homing, latch */
void control_enable(uint8_t mask);     /* the others disabled; changed channels hold */
void control_home(uint8_t mask);
void control_frame_received(uint32_t now_ms);
void control_poll(uint32_t now_ms);    /* e-stop input and watchdog */

#endif
