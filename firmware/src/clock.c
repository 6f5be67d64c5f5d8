/* Timer0 in CTC mode: 16 MHz / 64 / 250 = 1 kHz. */
#include "clock.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

static volatile uint32_t milliseconds;

ISR(TIMER0_COMPA_vect) { milliseconds++; }

void clock_init(void)
{
	TCCR0A = _BV(WGM01);             /* CTC */
	TCCR0B = _BV(CS01) | _BV(CS00); /* clk / 64 */
	OCR0A = 249;
	TIMSK0 = _BV(OCIE0A);
}

uint32_t clock_ms(void)
{
	uint32_t now;
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { now = milliseconds; }
	return now;
}
