/* Messages of protocol version 1: decodes each valid frame, applies it through control.c and
 * sends exactly one reply (STATUS, ACK or NACK) with the request's seq. */
#ifndef PROTOCOL_H
#define PROTOCOL_H

#include "frame.h"

void protocol_handle(const frame_t *frame);

#endif
