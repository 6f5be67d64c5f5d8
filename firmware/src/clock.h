/* Milliseconds since reset (Timer0 at 1 kHz): uptime, watchdog and frame timeout. */
#ifndef CLOCK_H
#define CLOCK_H

#include <stdint.h>

void clock_init(void);
uint32_t clock_ms(void);

#endif
