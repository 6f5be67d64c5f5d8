/* The receiver of docs/protocol.md, "Receiving and resynchronising":
 *  1. drop bytes up to the next 0xA5;
 *  2. wait for 4 + length + 2 bytes, check the CRC; a valid frame is handed on and dropped;
 *  3. a bad CRC counts an error and drops only the start byte (a frame inside is found);
 *  4. while waiting, a complete valid frame starting at a later 0xA5 of the buffer wins over
 *     the incomplete candidate (tracked for up to MAX_LATER_STARTS later start bytes).
 * A partial frame is dropped after FRAME_TIMEOUT_MS without a byte. */
#include "frame.h"

#include <string.h>

#include "config.h"
#include "crc16.h"

/* Room for an incomplete candidate and a whole frame behind it (rule 4). */
#define BUFFER_SIZE (2 * FRAME_MAX)
#define MAX_LATER_STARTS 8

static uint8_t buffer[BUFFER_SIZE];
static uint16_t buffered;
static uint16_t later_starts[MAX_LATER_STARTS]; /* offsets > 0 of 0xA5 bytes in buffer */
static uint8_t later_count;
static uint16_t crc_errors;
static frame_handler_t on_frame;
static uint16_t last_arrival; /* of the byte fed last: it completes any frame delivered */

void frame_init(frame_handler_t handler) { on_frame = handler; }

uint16_t frame_crc_errors(void) { return crc_errors; }

static uint16_t frame_size_at(uint16_t offset) { return FRAME_HEADER + buffer[offset + 1] + FRAME_CRC; }

/* Whether the frame at offset is complete (all its bytes are buffered) with a valid CRC. */
static int8_t check_at(uint16_t offset)
{
	if (buffered < offset + 2 || buffered < offset + frame_size_at(offset))
		return 0; /* incomplete */
	uint16_t size = frame_size_at(offset);
	uint16_t expected = buffer[offset + size - 2] | (uint16_t)buffer[offset + size - 1] << 8;
	return crc16(buffer + offset + 1, size - 1 - FRAME_CRC) == expected ? 1 : -1;
}

static void remember_later_starts(void)
{
	later_count = 0;
	for (uint16_t i = 1; i < buffered && later_count < MAX_LATER_STARTS; i++)
		if (buffer[i] == FRAME_START)
			later_starts[later_count++] = i;
}

static void drop(uint16_t n)
{
	memmove(buffer, buffer + n, buffered - n);
	buffered -= n;
	uint16_t skip = 0; /* rule 1: up to the next start byte */
	while (skip < buffered && buffer[skip] != FRAME_START)
		skip++;
	if (skip) {
		memmove(buffer, buffer + skip, buffered - skip);
		buffered -= skip;
	}
	remember_later_starts();
}

static void deliver(void)
{
	frame_t frame = {.type = buffer[2], .seq = buffer[3], .length = buffer[1],
	                 .payload = buffer + FRAME_HEADER, .arrived_ms = last_arrival};
	on_frame(&frame);
}

/* Run rules 2-4 on the buffer until it waits for more bytes. */
static void process(void)
{
	while (buffered) {
		int8_t state = check_at(0);
		if (state > 0) {
			deliver();
			drop(frame_size_at(0));
			continue;
		}
		if (state < 0) {
			if (crc_errors != UINT16_MAX)
				crc_errors++;
			drop(1);
			continue;
		}
		/* Rule 4: a complete valid frame behind the incomplete candidate. */
		uint16_t later = 0;
		for (uint8_t i = 0; i < later_count && !later; i++)
			if (check_at(later_starts[i]) > 0)
				later = later_starts[i];
		if (!later)
			return;
		drop(later);
	}
}

void frame_feed(uint8_t byte, uint16_t arrived_ms)
{
	last_arrival = arrived_ms;
	if (!buffered && byte != FRAME_START)
		return; /* rule 1 */
	if (buffered == BUFFER_SIZE)
		drop(1); /* cannot happen with valid lengths; keeps the buffer bounded */
	buffer[buffered++] = byte;
	if (byte == FRAME_START && buffered > 1 && later_count < MAX_LATER_STARTS)
		later_starts[later_count++] = buffered - 1;
	/* Only a frame whose last byte just arrived can have become complete. */
	if (buffered >= 2 && buffered == frame_size_at(0)) {
		process();
		return;
	}
	for (uint8_t i = 0; i < later_count; i++) {
		uint16_t start = later_starts[i];
		if (buffered >= start + 2 && buffered == start + frame_size_at(start)) {
			process();
			return;
		}
	}
}

void frame_check_timeout(uint32_t now_ms, uint32_t last_byte_ms)
{
	/* Signed: a byte that arrived after now_ms was read must not count as 49 days ago. */
	if (buffered && (int32_t)(now_ms - last_byte_ms) >= FRAME_TIMEOUT_MS) {
		buffered = 0;
		later_count = 0;
	}
}
