/* CRC-16/CCITT-FALSE (polynomial 0x1021, init 0xFFFF), as docs/protocol.md specifies. */
#ifndef CRC16_H
#define CRC16_H

#include <stddef.h>
#include <stdint.h>

uint16_t crc16(const uint8_t *data, size_t n);

#endif
