/* Frame decoder: 0xA5 | length | type | seq | payload | crc16 (docs/protocol.md), with the
 * specification's resynchronisation and the 20 ms partial-frame timeout. */
#ifndef FRAME_H
#define FRAME_H

#include <stdint.h>

#define FRAME_START 0xA5
#define FRAME_HEADER 4
#define FRAME_CRC 2
#define FRAME_MAX (FRAME_HEADER + 255 + FRAME_CRC)

typedef struct {
	uint8_t type, seq, length;
	const uint8_t *payload;
	uint16_t arrived_ms; /* low 16 bits of clock_ms() when its last byte came */
} frame_t;

/* Called for every frame with a valid CRC, in the order they arrived. */
typedef void (*frame_handler_t)(const frame_t *frame);

void frame_init(frame_handler_t handler);
void frame_feed(uint8_t byte, uint16_t arrived_ms);
void frame_check_timeout(uint32_t now_ms, uint32_t last_byte_ms);
uint16_t frame_crc_errors(void); /* saturating */

#endif
