/* CRC-16/CCITT-FALSE with avr-libc's table-free update (crc16("123456789") == 0x29B1). */
#include "crc16.h"

#include <util/crc16.h>

uint16_t crc16(const uint8_t *data, size_t n)
{
	uint16_t crc = 0xFFFF;
	while (n--)
		crc = _crc_xmodem_update(crc, *data++); /* same polynomial, MSB first */
	return crc;
}
