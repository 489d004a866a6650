/* The bench protocol, version 2, as specified in hw/README.md ("Messages", "Sessions").
 * Little-endian on the wire whatever the host; see put_* / get_* in server.c. */
#ifndef BENCH_PROTOCOL_H
#define BENCH_PROTOCOL_H

#define PZ_MAGIC "PZRG"
#define PZ_VERSION 2
#define PZ_HEADER_SIZE 24
#define PZ_MAX_PAYLOAD 65000

enum pz_type {
    PZ_HELLO = 0x01,
    PZ_RESET = 0x02,
    PZ_STEP = 0x03,
    PZ_STATS = 0x04,
    PZ_CLOSE = 0x05,
    PZ_SAFE = 0x06,
    PZ_ERROR = 0x7F,
    PZ_REPLY = 0x80,
};

enum pz_status {
    PZ_ST_CLIPPED = 0x1,
    PZ_ST_SAFE = 0x2,
    PZ_ST_LATE = 0x4,
    PZ_ST_DUPLICATE = 0x8,
    PZ_ST_RESTART = 0x10,
};

enum pz_error {
    PZ_E_BAD_MESSAGE = 1,
    PZ_E_BAD_VERSION = 2,
    PZ_E_REFUSED = 3,
    PZ_E_RIG = 4,
    PZ_E_BUSY = 5,
};

/* STATS counters, in wire order. */
enum pz_counter {
    C_STEPS,
    C_TICKS,
    C_LATE,
    C_MISSED,
    C_LOST,
    C_STALE,
    C_WATCHDOG,
    C_RESTARTS,
    C_FOREIGN,
    C_MALFORMED,
    C_COUNT
};

#define PZ_HELLO_ACK_SIZE (7 * 8 + 4)
#define PZ_STEP_ACK_SIZE 32
#define PZ_STATS_ACK_SIZE (C_COUNT * 8 + 8 + 4)

#endif
