/* Milliseconds since reset (Timer0 at 1 kHz): uptime, watchdog and frame timeout. */
#ifndef CLOCK_H
#define CLOCK_H

#include <stdint.h>

void clock_init(void);
uint32_t clock_ms(void);
/* The time (at most 65 s ago) whose low 16 bits are `low`. */
uint32_t clock_expand_ms(uint16_t low);
/* The counter itself, for ISRs (interrupts off: read it directly, no call). */
extern volatile uint32_t clock_milliseconds;

#endif
