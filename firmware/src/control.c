/* The e-stop button is normally closed to GND with the pull-up on PD0 (INT0): HIGH = stop.
 * INT0 fires on any change and halts and latches at once; control_poll() also checks the
 * level, so a held button keeps the latch and a broken wire counts as pressed. */
#include "control.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#include "clock.h"
#include "config.h"
#include "homing.h"
#include "motion.h"
#include "stepper.h"

control_t control;
static volatile bool estop_pending, watchdog_pending; /* halted by an ISR, not settled yet */
static volatile uint32_t estop_changed_ms;

ISR(INT0_vect)
{
	stepper_halt(); /* every ENABLE HIGH before anything else */
	control.estop_latched = true;
	estop_pending = true;
	estop_changed_ms = clock_ms();
}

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

bool control_estop_active(uint32_t now_ms)
{
	uint32_t changed;
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { changed = estop_changed_ms; }
	return control_estop_input() || (changed && now_ms - changed < ESTOP_SETTLE_MS);
}

static void stop_channels(uint8_t mask)
{
	for (uint8_t axis = 0; axis < AXES; axis++)
		if (mask & (1u << (axis % CHANNELS)))
			motion_stop(axis);
}

void control_watchdog_tick(uint32_t now_ms)
{
	if (control.watchdog_ms && control.enabled && !homing_active() && !watchdog_pending &&
	    now_ms - control.last_frame_ms > control.watchdog_ms) {
		stepper_halt();
		watchdog_pending = true;
	}
}

void control_settle(void)
{
	if (!stepper_halted())
		return;
	bool estop, watchdog;
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
	{
		estop = estop_pending;
		watchdog = watchdog_pending;
		estop_pending = watchdog_pending = false;
	}
	int16_t unmade[AXES];
	stepper_resume(unmade); /* the planner is locked: nothing is planned before the stop */
	motion_resume(unmade);  /* positions are the steps the motors made */
	if (estop) {
		homing_abort(0xFF);
		control.estop_latched = true;
	}
	if (watchdog)
		control.watchdog_tripped = true;
	stop_channels(0xFF);
	control.enabled = 0;
}

void control_emergency_stop(void)
{
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
	{
		stepper_halt();
		control.estop_latched = true;
		estop_pending = true;
	}
	control_settle();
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

void control_frame_received(uint32_t now_ms)
{
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { control.last_frame_ms = now_ms; }
}

void control_poll(void)
{
	/* A held button or a broken wire (HIGH without an edge, e.g. from power-up). */
	if (control_estop_input() && (!control.estop_latched || control.enabled))
		control_emergency_stop();
	control_settle();
}
