/* The table's microcontroller: eight channels of a slide and a spin stepper motor behind
 * docs/protocol.md. The main loop plans the next motion segment as soon as the step
 * generator has room (it must be ready within one segment), then serves the UART, the
 * e-stop input and the watchdog; the CPU idles between interrupts. */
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

static void inputs_init(void)
{
	HOME_SWITCH_DDR = 0x00;
	HOME_SWITCH_PORT = 0xFF; /* pull-ups: LOW = at the switch */
	INDEX_SENSOR_DDR = 0x00;
	INDEX_SENSOR_PORT = 0xFF;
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
		if (stepper_free_segment()) {
			homing_update();
			motion_plan(control.enabled);
		}
		uint8_t byte;
		while (!stepper_free_segment() && uart_read(&byte))
			frame_feed(byte);
		uint32_t last_byte = uart_last_rx_ms();
		uint32_t now = clock_ms();
		frame_check_timeout(now, last_byte);
		control_poll(now);
		cli();
		if (!stepper_free_segment()) {
			sleep_enable();
			sei();
			sleep_cpu(); /* until the next interrupt */
			sleep_disable();
		}
		sei();
	}
}
