/* The firmware's state and its actions: enabling, emergency stop (message and INT0 input),
 * the host watchdog, targets and limits. protocol.c decides what a frame may do; this module
 * does it. Stops are immediate: the INT0 ISR, the watchdog (checked every millisecond in the
 * clock's ISR) and the ESTOP message halt the step generator at once (every ENABLE HIGH, the
 * queued segments dropped); control_settle() then brings the motion state in line. */
#ifndef CONTROL_H
#define CONTROL_H

#include <stdbool.h>
#include <stdint.h>

/* After the e-stop input changes, ENABLE stays refused this long (a release that bounces). */
#define ESTOP_SETTLE_MS 10

typedef struct {
	volatile uint8_t enabled;       /* channel mask */
	volatile bool estop_latched;
	bool watchdog_tripped;
	volatile uint16_t watchdog_ms;  /* 0 = off */
	volatile uint32_t last_frame_ms; /* clock_ms() of the last frame with a valid CRC */
} control_t;

extern control_t control;

void control_init(void);
bool control_estop_input(void);        /* the e-stop input is HIGH (pressed or wire broken) */
/* The input is HIGH or changed less than ESTOP_SETTLE_MS ago: ENABLE is refused. */
bool control_estop_active(uint32_t now_ms);
/* The rest below: main loop with the planner locked. */
void control_emergency_stop(void);     /* stop at once, disable, abort homing, latch */
void control_enable(uint8_t mask);     /* the others disabled; changed channels hold */
void control_home(uint8_t mask);
void control_frame_received(uint32_t now_ms);
void control_settle(void);             /* finish a halt made by an ISR */
void control_poll(void);               /* the e-stop input's level, then control_settle() */
void control_watchdog_tick(uint32_t now_ms); /* the clock's ISR, every millisecond */

#endif
