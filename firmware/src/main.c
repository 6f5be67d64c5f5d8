/* Placeholder firmware: the UART at 1 Mbaud and nothing else (replaced by the real one). */
#include <avr/io.h>

int main(void)
{
	UBRR0 = 1;
	UCSR0A = _BV(U2X0);
	UCSR0B = _BV(RXEN0) | _BV(TXEN0);
	for (;;) {
		if (UCSR0A & _BV(RXC0)) {
			uint8_t byte = UDR0;
			while (!(UCSR0A & _BV(UDRE0)))
				;
			UDR0 = byte; /* echo */
		}
	}
}
