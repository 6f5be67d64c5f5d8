/* Timer0 in CTC mode: 16 MHz / 64 / 250 = 1 kHz; each tick also checks the host watchdog. */
#include "clock.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#include "control.h"

volatile uint32_t clock_milliseconds;

ISR(TIMER0_COMPA_vect)
{
	uint32_t now = clock_milliseconds + 1;
	clock_milliseconds = now;
	control_watchdog_tick(now); /* the host watchdog at millisecond resolution */
}

void clock_init(void)
{
	TCCR0A = _BV(WGM01);             /* CTC */
	TCCR0B = _BV(CS01) | _BV(CS00); /* clk / 64 */
	OCR0A = 249;
	TIMSK0 = _BV(OCIE0A);
}

uint32_t clock_expand_ms(uint16_t low)
{
	uint32_t now = clock_ms();
	return now - (uint16_t)((uint16_t)now - low);
}

uint32_t clock_ms(void)
{
	uint32_t now;
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { now = clock_milliseconds; }
	return now;
}
