# bench-server: the reference bench server in C (hw/README.md, protocol version 2).
# Only libc and libm. `make` builds build/bench-server; `make BUILD=/tmp/x` builds elsewhere.
CC ?= cc
CFLAGS ?= -O2
CFLAGS += -std=c11 -Wall -Wextra -Werror
LDLIBS = -lm
BUILD ?= build

SRC = server.c device_sim.c device_daq.c
HDR = protocol.h device.h

all: $(BUILD)/bench-server

$(BUILD)/bench-server: $(SRC) $(HDR)
	mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -o $@ $(SRC) $(LDLIBS)

clean:
	rm -rf $(BUILD)

.PHONY: all clean
