/* The e-stop button is normally closed to GND with the pull-up on PD0 (INT0): HIGH = stop.
 * INT0 fires on any change and latches at once; control_poll() also checks the level, so a
 * held button keeps the latch and a broken wire counts as pressed. */
#include "control.h"

#include <avr/interrupt.h>
#include <avr/io.h>

#include "clock.h"
#include "config.h"
#include "homing.h"
#include "motion.h"

control_t control;
static volatile bool estop_edge;

ISR(INT0_vect) { estop_edge = true; }

void control_init(void)
{
	control.watchdog_ms = HW_DEFAULT_WATCHDOG_MS;
	DDRD &= (uint8_t)~_BV(ESTOP_BIT);
	ESTOP_PORT |= _BV(ESTOP_BIT);  /* pull-up */
	EICRA = (EICRA & ~(_BV(ISC01) | _BV(ISC00))) | _BV(ISC00); /* any logical change */
	EIFR = _BV(INTF0);
	EIMSK |= _BV(INT0);
}

bool control_estop_input(void) { return ESTOP_PIN & _BV(ESTOP_BIT); }

static void stop_channels(uint8_t mask)
{
	for (uint8_t axis = 0; axis < AXES; axis++)
		if (mask & (1u << (axis % CHANNELS)))
			motion_stop(axis);
}

void control_emergency_stop(void)
{
	homing_abort(0xFF);
	stop_channels(0xFF);
	control.enabled = 0;
	control.estop_latched = true;
}

void control_enable(uint8_t mask)
{
	uint8_t changed = (uint8_t)(mask ^ control.enabled);
	homing_abort(changed & ~mask); /* a disabled channel cannot go on homing */
	stop_channels(changed);        /* no jump to an old target */
	control.enabled = mask;
	if (mask) {
		control.estop_latched = false;
		control.watchdog_tripped = false;
	}
}

void control_home(uint8_t mask)
{
	homing_start(mask);
	control.enabled |= mask;
}

void control_frame_received(uint32_t now_ms) { control.last_frame_ms = now_ms; }

void control_poll(uint32_t now_ms)
{
	if (estop_edge || control_estop_input()) {
		estop_edge = false;
		if (control_estop_input() || !control.estop_latched)
			control_emergency_stop();
	}
	if (control.watchdog_ms && control.enabled && !homing_active() &&
	    now_ms - control.last_frame_ms > control.watchdog_ms) {
		control.watchdog_tripped = true;
		stop_channels(0xFF);
		control.enabled = 0;
	}
}
