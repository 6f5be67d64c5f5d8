/* RX: the receive ISR fills a 256-byte ring; TX: the data-register-empty ISR drains one. */
#include "uart.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#include "clock.h"
#include "config.h"

/* 256-entry rings indexed by uint8_t: the index wraps by itself. */
static volatile uint8_t rx_ring[256], tx_ring[256];
static volatile uint8_t rx_head, rx_tail, tx_head, tx_tail;
static volatile uint32_t last_rx_ms;

ISR(USART0_RX_vect)
{
	uint8_t byte = UDR0;
	uint8_t next = (uint8_t)(rx_head + 1);
	if (next != rx_tail) { /* a full ring drops the byte: the CRC catches it */
		rx_ring[rx_head] = byte;
		rx_head = next;
	}
	last_rx_ms = clock_ms();
}

ISR(USART0_UDRE_vect)
{
	if (tx_tail == tx_head) {
		UCSR0B &= (uint8_t)~_BV(UDRIE0);
		return;
	}
	UDR0 = tx_ring[tx_tail];
	tx_tail = (uint8_t)(tx_tail + 1);
}

void uart_init(void)
{
	UBRR0 = UART_BAUD_UBRR;
	UCSR0A = _BV(U2X0);
	UCSR0C = _BV(UCSZ01) | _BV(UCSZ00); /* 8N1 */
	UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

bool uart_read(uint8_t *byte)
{
	if (rx_tail == rx_head)
		return false;
	*byte = rx_ring[rx_tail];
	rx_tail = (uint8_t)(rx_tail + 1);
	return true;
}

void uart_write(const uint8_t *data, uint8_t n)
{
	while (n--) {
		uint8_t next = (uint8_t)(tx_head + 1);
		while (next == tx_tail)
			; /* the UDRE ISR makes room */
		tx_ring[tx_head] = *data++;
		tx_head = next;
		UCSR0B |= _BV(UDRIE0);
	}
}

uint32_t uart_last_rx_ms(void)
{
	uint32_t when;
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { when = last_rx_ms; }
	return when;
}
