/* UART0 with interrupt-driven ring buffers for both directions. */
#ifndef UART_H
#define UART_H

#include <stdbool.h>
#include <stdint.h>

void uart_init(void);
/* The next received byte, if any, and the low 16 bits of clock_ms() when it came. */
bool uart_read(uint8_t *byte, uint16_t *arrived_ms);
void uart_write(const uint8_t *data, uint8_t n); /* queues; waits while the ring is full */
bool uart_pending(void);                /* a received byte waits */
uint32_t uart_last_rx_ms(void);         /* clock_ms() of the last received byte */

#endif
