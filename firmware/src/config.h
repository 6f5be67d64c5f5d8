/* Firmware-wide constants: versions and sizes (the table's numbers are in hardware.h). */
#ifndef CONFIG_H
#define CONFIG_H

#include "hardware.h"

#define FIRMWARE_MAJOR 1
#define FIRMWARE_MINOR 0
#define FIRMWARE_PATCH 0
#define PROTOCOL_VERSION 1

#define CHANNELS 8
#define AXES 16             /* 0-7 slide of channel 0-7, 8-15 spin of channel 0-7 */
#define UART_BAUD_UBRR 1    /* 1 000 000 baud with U2X at 16 MHz */
#define FRAME_TIMEOUT_MS 20 /* a partial frame is dropped after this much silence */

#endif
