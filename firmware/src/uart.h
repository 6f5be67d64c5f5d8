/* UART0 with interrupt-driven ring buffers for both directions. */
#ifndef UART_H
#define UART_H

#include <stdbool.h>
#include <stdint.h>

void uart_init(void);
bool uart_read(uint8_t *byte);          /* the next received byte, if any */
void uart_write(const uint8_t *data, uint8_t n); /* queues; waits while the ring is full */
uint32_t uart_last_rx_ms(void);         /* clock_ms() of the last received byte */

#endif
