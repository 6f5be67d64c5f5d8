/* RX: the receive ISR fills a 256-byte ring; TX: the data-register-empty ISR drains one. */
#include "uart.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#include "clock.h"
#include "config.h"

/* 256-entry rings indexed by uint8_t: the index wraps by itself. */
static volatile uint8_t rx_ring[256], tx_ring[256];
static volatile uint16_t rx_time[256]; /* low 16 bits of clock_ms() when each byte came */
static volatile uint8_t rx_head, rx_tail, tx_head, tx_tail;
static volatile uint32_t last_rx_ms;

ISR(USART0_RX_vect)
{
	uint8_t byte = UDR0;
	uint8_t head = rx_head;
	uint8_t next = (uint8_t)(head + 1);
	uint32_t now = clock_milliseconds; /* no call: this ISR runs for every byte */
	if (next != rx_tail) { /* a full ring drops the byte: the CRC catches it */
		rx_ring[head] = byte;
		rx_time[head] = (uint16_t)now;
		rx_head = next;
	}
	last_rx_ms = now;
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

bool uart_read(uint8_t *byte, uint16_t *arrived_ms)
{
	uint8_t tail = rx_tail;
	if (tail == rx_head)
		return false;
	*byte = rx_ring[tail];
	*arrived_ms = rx_time[tail];
	rx_tail = (uint8_t)(tail + 1);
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

bool uart_pending(void) { return rx_tail != rx_head; }

uint32_t uart_last_rx_ms(void)
{
	uint32_t when;
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { when = last_rx_ms; }
	return when;
}
