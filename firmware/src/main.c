/* The table's microcontroller: eight channels of a slide and a spin stepper motor behind
 * docs/protocol.md. Three levels: the step ISR (Timer1 COMPA), the planner (Timer1 COMPB with
 * interrupts enabled: it fills the next motion segment the moment one is free), and this main
 * loop, which decodes frames, applies them with the planner locked out for the few tens of
 * microseconds that takes, and polls the e-stop input; the CPU idles between interrupts.
 * Frame handling can therefore never make the step generator miss a segment. */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>

#include "clock.h"
#include "config.h"
#include "control.h"
#include "frame.h"
#include "homing.h"
#include "motion.h"
#include "protocol.h"
#include "stepper.h"
#include "uart.h"

#define BYTES_PER_PASS 32 /* bounded work between the e-stop/timeout checks */

static void inputs_init(void)
{
	HOME_SWITCH_DDR = 0x00;
	HOME_SWITCH_PORT = 0xFF; /* pull-ups: LOW = at the switch */
	INDEX_SENSOR_DDR = 0x00;
	INDEX_SENSOR_PORT = 0xFF;
}

/* One segment: the steps a late planner let the generator repeat, homing, then the plan. */
void planner_segment(void)
{
	const segment_t *repeated_segment;
	uint8_t repeated = stepper_take_repeats(&repeated_segment);
	if (repeated)
		motion_advance(repeated_segment, repeated);
	homing_update();
	motion_plan(control.enabled);
}

int main(void)
{
	inputs_init();
	clock_init();
	uart_init();
	motion_init();
	stepper_init();
	control_init();
	frame_init(protocol_handle);
	set_sleep_mode(SLEEP_MODE_IDLE);
	sei();
	for (;;) {
		uint8_t byte;
		uint16_t arrived_ms;
		for (uint8_t n = 0; n < BYTES_PER_PASS && uart_read(&byte, &arrived_ms); n++)
			frame_feed(byte, arrived_ms);
		uint32_t last_byte = uart_last_rx_ms();
		frame_check_timeout(clock_ms(), last_byte);
		if (control_estop_input() || stepper_halted()) { /* rare: no lock on every pass */
			planner_lock();
			control_poll();
			planner_unlock();
		}
		cli();
		if (!uart_pending() && !stepper_halted()) {
			sleep_enable();
			sei();
			sleep_cpu(); /* until the next interrupt */
			sleep_disable();
		}
		sei();
	}
}
