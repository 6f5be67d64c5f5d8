/* Which NACK wins follows the reference (foosball_bridge.emulator): the payload size first
 * (BAD_LENGTH, BAD_CHANNEL), then the state; SET_TARGETS checks ESTOPPED, then per channel
 * in ascending order BUSY, NOT_HOMED, DISABLED, OUT_OF_RANGE, and applies nothing unless
 * every channel passes. Every NACK counts in rx_bad_frames. */
#include "protocol.h"

#include <string.h>
#include <util/atomic.h>

#include "clock.h"
#include "config.h"
#include "control.h"
#include "crc16.h"
#include "homing.h"
#include "motion.h"
#include "stepper.h"
#include "uart.h"

enum {
	HELLO = 0x01, SET_TARGETS = 0x02, HOME = 0x03, ENABLE = 0x04, ESTOP = 0x05,
	HEARTBEAT = 0x06, CONFIGURE = 0x07, ACK = 0x80, NACK = 0x81, STATUS = 0x82,
};
enum {
	OK = 0, UNKNOWN_TYPE = 0x01, BAD_LENGTH = 0x02, BAD_CHANNEL = 0x03, OUT_OF_RANGE = 0x04,
	NOT_HOMED = 0x05, DISABLED = 0x06, ESTOPPED = 0x07, BUSY = 0x08, UNSUPPORTED_VERSION = 0x09,
};
#define STATUS_ESTOP 0x01
#define STATUS_WATCHDOG 0x02
#define CONFIGURE_SIZE 33

static uint16_t bad_frames;

static int32_t get_i32(const uint8_t *p)
{
	return (int32_t)((uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 |
	                 (uint32_t)p[3] << 24);
}

static void put_u32(uint8_t *p, uint32_t v)
{
	for (uint8_t i = 0; i < 4; i++)
		p[i] = (uint8_t)(v >> (8 * i));
}

static void reply(uint8_t type, uint8_t seq, const uint8_t *payload, uint8_t length)
{
	uint8_t frame[4 + 16 + 2];
	frame[0] = FRAME_START;
	frame[1] = length;
	frame[2] = type;
	frame[3] = seq;
	memcpy(frame + 4, payload, length);
	uint16_t crc = crc16(frame + 1, 3 + length);
	frame[4 + length] = (uint8_t)crc;
	frame[5 + length] = (uint8_t)(crc >> 8);
	uart_write(frame, (uint8_t)(6 + length));
}

static void reply_status(uint8_t seq)
{
	uint8_t p[16];
	p[0] = PROTOCOL_VERSION;
	p[1] = FIRMWARE_MAJOR;
	p[2] = FIRMWARE_MINOR;
	p[3] = FIRMWARE_PATCH;
	p[4] = (control.estop_latched ? STATUS_ESTOP : 0) | (control.watchdog_tripped ? STATUS_WATCHDOG : 0);
	p[5] = control.enabled;
	p[6] = homing_done();
	p[7] = homing_active();
	put_u32(p + 8, clock_ms());
	uint16_t crc_errors = frame_crc_errors();
	p[12] = (uint8_t)crc_errors;
	p[13] = (uint8_t)(crc_errors >> 8);
	p[14] = (uint8_t)bad_frames;
	p[15] = (uint8_t)(bad_frames >> 8);
	reply(STATUS, seq, p, sizeof p);
}

static uint8_t hello(const frame_t *f)
{
	if (f->length < 3) /* newer hosts may append fields */
		return BAD_LENGTH;
	if (f->payload[0] < 1)
		return UNSUPPORTED_VERSION; /* there is no protocol 0 */
	uint16_t watchdog_ms = (uint16_t)(f->payload[1] | f->payload[2] << 8);
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { control.watchdog_ms = watchdog_ms; }
	return OK;
}

static uint8_t set_targets(const frame_t *f)
{
	if (f->length < 1)
		return BAD_LENGTH;
	uint8_t mask = f->payload[0];
	uint8_t count = 0;
	for (uint8_t m = mask; m; m >>= 1)
		count += m & 1;
	if (f->length != 1 + 8 * count)
		return BAD_LENGTH;
	if (control.estop_latched)
		return ESTOPPED;
	const uint8_t *p = f->payload + 1;
	for (uint8_t channel = 0; channel < CHANNELS; channel++) {
		uint8_t bit = (uint8_t)(1u << channel);
		if (!(mask & bit))
			continue;
		if (homing_active() & bit)
			return BUSY;
		if (!(homing_done() & bit))
			return NOT_HOMED;
		if (!(control.enabled & bit))
			return DISABLED;
		if (!motion_in_range(channel, get_i32(p)) ||
		    !motion_in_range(CHANNELS + channel, get_i32(p + 4)))
			return OUT_OF_RANGE;
		p += 8;
	}
	p = f->payload + 1;
	for (uint8_t channel = 0; channel < CHANNELS; channel++) {
		if (!(mask & (1u << channel)))
			continue;
		motion_set_target(channel, get_i32(p));
		motion_set_target(CHANNELS + channel, get_i32(p + 4));
		p += 8;
	}
	return OK;
}

static uint8_t configure(const frame_t *f)
{
	if (f->length != CONFIGURE_SIZE)
		return BAD_LENGTH;
	uint8_t channel = f->payload[0];
	if (channel >= CHANNELS)
		return BAD_CHANNEL;
	/* A speed the step generator cannot make is refused, not silently capped. */
	for (uint8_t i = 0; i < 2; i++)
		if ((uint32_t)get_i32(f->payload + 1 + 16 * i + 8) > HW_MAX_STEP_RATE)
			return OUT_OF_RANGE;
	for (uint8_t i = 0; i < 2; i++) {
		const uint8_t *p = f->payload + 1 + 16 * i;
		motion_configure((uint8_t)(channel + CHANNELS * i), get_i32(p), get_i32(p + 4),
		                 (uint32_t)get_i32(p + 8), (uint32_t)get_i32(p + 12));
	}
	return OK;
}

static uint8_t apply(const frame_t *f)
{
	switch (f->type) {
	case HELLO:
		return hello(f);
	case HEARTBEAT:
		return f->length ? BAD_LENGTH : OK;
	case SET_TARGETS:
		return set_targets(f);
	case HOME:
		if (f->length != 1)
			return BAD_LENGTH;
		if (control.estop_latched)
			return ESTOPPED;
		control_home(f->payload[0]);
		return OK;
	case ENABLE:
		if (f->length != 1)
			return BAD_LENGTH;
		if (f->payload[0] && control_estop_active(clock_ms()))
			return ESTOPPED; /* the button is still pressed (or was within 10 ms) */
		control_enable(f->payload[0]);
		return OK;
	case ESTOP:
		if (f->length)
			return BAD_LENGTH;
		control_emergency_stop();
		return OK;
	case CONFIGURE:
		return configure(f);
	default:
		return UNKNOWN_TYPE; /* also replies and the reserved 0x80-0xFF */
	}
}

void protocol_handle(const frame_t *frame)
{
	/* The watchdog counts from the frame's arrival, not from when the loop got to it. */
	control_frame_received(clock_expand_ms(frame->arrived_ms));
	planner_lock(); /* the planner does not see a half-applied frame */
	control_settle();
	uint8_t error = apply(frame);
	planner_unlock();
	if (error) {
		if (bad_frames != UINT16_MAX)
			bad_frames++;
		uint8_t p[2] = {frame->type, error};
		reply(NACK, frame->seq, p, 2);
	} else if (frame->type == HELLO || frame->type == HEARTBEAT) {
		reply_status(frame->seq);
	} else {
		uint8_t p[1] = {frame->type};
		reply(ACK, frame->seq, p, 1);
	}
}
