# The table's firmware (Arduino Mega 2560) and its simulator harness; see README.md.
#   make            build/foosball_firmware.elf (+ .hex): avr-gcc, avr-libc
#   make sim        build/foosball_sim: the simavr harness (host gcc, libsimavr)
#   make flash      avrdude onto a Mega on PORT (default /dev/ttyACM0)
# Both builds use build/generated/hardware.h, generated from HARDWARE (+ config/table.yaml).
ROOT     := $(abspath $(CURDIR)/..)
PYTHON   ?= $(if $(wildcard $(ROOT)/.venv/bin/python),$(ROOT)/.venv/bin/python,python3)
HARDWARE ?= $(CURDIR)/config/hardware.yaml
TABLE    ?= $(ROOT)/config/table.yaml
PORT     ?= /dev/ttyACM0
BUILD    := build
HEADER   := $(BUILD)/generated/hardware.h

MCU      := atmega2560
F_CPU    := 16000000UL
AVR_CC   := avr-gcc
AVR_CFLAGS := -mmcu=$(MCU) -DF_CPU=$(F_CPU) -Os -std=gnu11 -Wall -Wextra -Werror \
              -ffunction-sections -fdata-sections -I$(BUILD)/generated -Isrc
AVR_LDFLAGS := -mmcu=$(MCU) -Wl,--gc-sections
SOURCES  := $(wildcard src/*.c)
OBJECTS  := $(SOURCES:src/%.c=$(BUILD)/avr/%.o)

SIM_CFLAGS := -O2 -std=gnu11 -Wall -Wextra -Wno-unused-parameter -I$(BUILD)/generated \
              $(shell pkg-config --cflags simavr 2>/dev/null || echo -I/usr/include/simavr)
SIM_LIBS   := $(shell pkg-config --libs simavr 2>/dev/null || echo -lsimavr) -lelf -lutil

.PHONY: all sim flash clean size FORCE

all: $(BUILD)/foosball_firmware.elf $(BUILD)/foosball_firmware.hex

sim: $(BUILD)/foosball_sim

# Generated every time (rewritten only when its text changes), so another HARDWARE is seen.
$(HEADER): FORCE
	$(PYTHON) tools/gen_hardware_header.py --hardware $(HARDWARE) --table $(TABLE) --output $@

$(BUILD)/avr/%.o: src/%.c $(wildcard src/*.h) $(HEADER)
	@mkdir -p $(dir $@)
	$(AVR_CC) $(AVR_CFLAGS) -c $< -o $@

$(BUILD)/foosball_firmware.elf: $(OBJECTS)
	$(AVR_CC) $(AVR_LDFLAGS) $^ -o $@
	avr-size $@

$(BUILD)/foosball_firmware.hex: $(BUILD)/foosball_firmware.elf
	avr-objcopy -O ihex -R .eeprom $< $@

$(BUILD)/foosball_sim: sim/foosball_sim.c $(HEADER)
	@mkdir -p $(dir $@)
	$(CC) $(SIM_CFLAGS) $< -o $@ $(SIM_LIBS)

flash: $(BUILD)/foosball_firmware.hex
	avrdude -p $(MCU) -c wiring -P $(PORT) -b 115200 -D -U flash:w:$<:i

size: $(BUILD)/foosball_firmware.elf
	avr-size -C --mcu=$(MCU) $<

clean:
	rm -rf $(BUILD)
