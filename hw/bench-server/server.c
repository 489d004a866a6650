/* bench-server: a reference server for the bench protocol, version 2 (hw/README.md).
 *
 * Written from hw/README.md alone: UDP or TCP on 127.0.0.1, the sample clock paced with
 * clock_nanosleep, the watchdog and safe voltage, range and slew limits applied here, and
 * one session owner (token, foreign/malformed traffic dropped, counted and logged).
 * The device behind it is chosen with --device (device.h): "sim" or "daq". */
#define _GNU_SOURCE
#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/random.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include "device.h"
#include "protocol.h"

#define SAFE_TOL_V 0.01
#define DRAIN_BATCH 256
#define RCVBUF_BYTES (1 << 22)
#define SUMMARY_INTERVAL_S 1.0
#define MAX_MSG (PZ_HEADER_SIZE + PZ_MAX_PAYLOAD)

static const char *COUNTER_NAMES[C_COUNT] = {
    "steps",          "ticks",    "late_packets",    "missed_ticks",    "lost_packets",
    "stale_packets", "watchdog_trips", "restarts", "foreign_packets", "malformed_packets",
};

enum drop_kind { DROP_FOREIGN, DROP_MALFORMED };
static const char *DROP_NAMES[2] = {"foreign", "malformed"};

struct record {
    double u_cmd_V, v_abs_V;
    int clipped, safe;
};

struct server {
    /* settings */
    int udp;
    double dt, vmin, vmax, offset, slew, safe_V, session_timeout, duration;
    uint32_t watchdog;
    FILE *logf;
    struct device dev;
    char describe[2048];
    /* transport */
    int sock, conn;
    char conn_peer[64];
    double conn_last_rx;
    unsigned char *tcpbuf;
    size_t tcplen;
    /* session */
    int has_session;
    uint64_t token;
    struct sockaddr_in owner;
    char owner_name[64];
    double session_last_rx;
    /* clock */
    int running, restarted, stopped_by_watchdog, safe_mode, has_pending, has_pending_safe;
    double t0, t_next;
    uint64_t j, missed_since_reply, idle_ticks;
    uint32_t pending_seq, pending_safe_seq;
    uint64_t pending_safe_after; /* the ticks counter when the pending SAFE arrived */
    double pending_u, held_u;
    /* sequence tracking and the last reply */
    int has_last_seq, has_last_step;
    uint32_t last_seq, last_step_seq;
    unsigned char last_reply[PZ_STEP_ACK_SIZE];
    struct record last;
    uint64_t st[C_COUNT];
    /* dropped-traffic log */
    uint64_t drop_total[2], drop_window[2];
    int window_open[2];
    double window_start[2];
};

static volatile sig_atomic_t g_stop = 0;
static void on_signal(int sig) {
    (void)sig;
    g_stop = 1;
}

/* ------------------------------------------------------------------ little-endian bytes */
static void put_u16(unsigned char *p, uint16_t v) {
    p[0] = v & 0xFF;
    p[1] = v >> 8;
}
static void put_u32(unsigned char *p, uint32_t v) {
    for (int i = 0; i < 4; i++) p[i] = (v >> (8 * i)) & 0xFF;
}
static void put_u64(unsigned char *p, uint64_t v) {
    for (int i = 0; i < 8; i++) p[i] = (v >> (8 * i)) & 0xFF;
}
static void put_f64(unsigned char *p, double d) {
    uint64_t v;
    memcpy(&v, &d, 8);
    put_u64(p, v);
}
static uint32_t get_u32(const unsigned char *p) {
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}
static uint64_t get_u64(const unsigned char *p) {
    uint64_t v = 0;
    for (int i = 7; i >= 0; i--) v = v << 8 | p[i];
    return v;
}
static double get_f64(const unsigned char *p) {
    uint64_t v = get_u64(p);
    double d;
    memcpy(&d, &v, 8);
    return d;
}

/* ------------------------------------------------------------------ time and log */
static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

static struct timespec to_timespec(double t) {
    struct timespec ts;
    ts.tv_sec = (time_t)t;
    ts.tv_nsec = (long)((t - (double)ts.tv_sec) * 1e9);
    if (ts.tv_nsec >= 1000000000L) {
        ts.tv_sec += 1;
        ts.tv_nsec -= 1000000000L;
    }
    if (ts.tv_nsec < 0) ts.tv_nsec = 0;
    return ts;
}

static void log_event(struct server *s, const char *fmt, ...) {
    char text[1024], stamp[64];
    struct timespec ts;
    struct tm tm;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    clock_gettime(CLOCK_REALTIME, &ts);
    gmtime_r(&ts.tv_sec, &tm);
    strftime(stamp, sizeof stamp, "%Y-%m-%dT%H:%M:%S", &tm);
    fprintf(stderr, "%s.%06ldZ rig-server: %s\n", stamp, ts.tv_nsec / 1000, text);
    fflush(stderr);
    if (s->logf) {
        fprintf(s->logf, "%s.%06ldZ rig-server: %s\n", stamp, ts.tv_nsec / 1000, text);
        fflush(s->logf);
    }
}

static void addr_name(const struct sockaddr_in *a, char *buf, size_t len) {
    char ip[INET_ADDRSTRLEN] = "?";
    inet_ntop(AF_INET, &a->sin_addr, ip, sizeof ip);
    snprintf(buf, len, "%s:%u", ip, ntohs(a->sin_port));
}

static void drop(struct server *s, enum drop_kind kind, const char *source, const char *why) {
    s->st[kind == DROP_FOREIGN ? C_FOREIGN : C_MALFORMED]++;
    s->drop_total[kind]++;
    if (!s->window_open[kind]) {
        log_event(s, "%s traffic: dropped a datagram from %s: %s", DROP_NAMES[kind], source, why);
        s->window_open[kind] = 1;
        s->drop_window[kind] = 0;
        s->window_start[kind] = now_s();
    } else {
        s->drop_window[kind]++;
    }
}

static void flush_drops(struct server *s) {
    double now = now_s();
    for (int k = 0; k < 2; k++) {
        if (!s->window_open[k] || now - s->window_start[k] < SUMMARY_INTERVAL_S) continue;
        if (!s->drop_window[k]) {
            s->window_open[k] = 0;
            continue;
        }
        log_event(s, "%s traffic: %llu more datagrams dropped in %.1f s (total %llu)",
                  DROP_NAMES[k], (unsigned long long)s->drop_window[k], now - s->window_start[k],
                  (unsigned long long)s->drop_total[k]);
        s->drop_window[k] = 0;
        s->window_start[k] = now;
    }
}

/* ------------------------------------------------------------------ sending */
static size_t pack(unsigned char *out, int type, uint32_t seq, const void *payload, size_t n,
                   uint64_t token) {
    memcpy(out, PZ_MAGIC, 4);
    out[4] = PZ_VERSION;
    out[5] = (unsigned char)type;
    put_u16(out + 6, 0);
    put_u32(out + 8, seq);
    put_u32(out + 12, (uint32_t)n);
    put_u64(out + 16, token);
    if (n) memcpy(out + PZ_HEADER_SIZE, payload, n);
    return PZ_HEADER_SIZE + n;
}

static void send_to(struct server *s, const struct sockaddr_in *to, const unsigned char *m,
                    size_t n) {
    (void)sendto(s->sock, m, n, MSG_DONTWAIT, (const struct sockaddr *)to, sizeof *to);
}

static void send_all(int fd, const unsigned char *m, size_t n) {
    while (n) {
        ssize_t k = send(fd, m, n, MSG_NOSIGNAL);
        if (k < 0 && errno == EINTR) continue;
        if (k < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
            struct pollfd p = {fd, POLLOUT, 0};
            if (poll(&p, 1, 100) <= 0) return;
            continue;
        }
        if (k <= 0) return;
        m += k;
        n -= (size_t)k;
    }
}

/* Send to the owner, with its token. */
static void reply(struct server *s, int type, uint32_t seq, const void *payload, size_t n) {
    static unsigned char out[MAX_MSG];
    size_t len = pack(out, type, seq, payload, n, s->has_session ? s->token : 0);
    if (s->udp) {
        if (s->has_session) send_to(s, &s->owner, out, len);
    } else if (s->conn >= 0) {
        send_all(s->conn, out, len);
    }
}

static size_t error_payload(unsigned char *out, int code, const char *text) {
    size_t n = strlen(text);
    if (n > 1000) n = 1000;
    put_u16(out, (uint16_t)code);
    memcpy(out + 2, text, n);
    return 2 + n;
}

static void reply_error(struct server *s, uint32_t seq, int code, const char *text) {
    unsigned char body[1002];
    reply(s, PZ_ERROR, seq, body, error_payload(body, code, text));
}

/* ------------------------------------------------------------------ the rig: limits + device */
static double safe_u(const struct server *s) { return s->safe_V - s->offset; }

/* Apply command u (relative to the offset) through the range and slew limits for one period. */
static int rig_step(struct server *s, double u, double *y) {
    double v = s->offset + u;
    int clipped = 0;
    if (v < s->vmin) v = s->vmin, clipped = 1;
    if (v > s->vmax) v = s->vmax, clipped = 1;
    if (s->slew > 0) {
        double dv = s->slew * s->dt;
        if (v > s->last.v_abs_V + dv) v = s->last.v_abs_V + dv, clipped = 1;
        if (v < s->last.v_abs_V - dv) v = s->last.v_abs_V - dv, clipped = 1;
    }
    if (s->dev.ops->step(&s->dev, v, y) != 0) return -1;
    s->last = (struct record){u, v, clipped, 0};
    return 0;
}

static void drive_safe_now(struct server *s) {
    s->dev.ops->hold(&s->dev, s->safe_V);
    s->last = (struct record){NAN, s->safe_V, 1, 1};
    s->held_u = safe_u(s);
}

/* ------------------------------------------------------------------ clock */
static void reset_clock(struct server *s) {
    s->running = 0;
    s->t0 = 0.0;
    s->j = 0;
    s->t_next = INFINITY;
    s->has_pending = 0;
    s->has_pending_safe = 0;
    s->missed_since_reply = 0;
    s->restarted = 0;
    s->stopped_by_watchdog = 0;
    s->idle_ticks = 0;
    s->safe_mode = 0;
}

static void start_clock(struct server *s) {
    /* ticks run before a watchdog stop stay in missed_since_reply; the restarting command
     * is applied at the first tick of the new grid (a restart, not late) */
    s->restarted = s->stopped_by_watchdog;
    s->stopped_by_watchdog = 0;
    s->running = 1;
    s->t0 = now_s();
    s->j = 1;
    s->t_next = s->t0 + s->dt;
    s->idle_ticks = 0;
    s->safe_mode = 0;
    log_event(s, "clock start: STEP seq %u (%s), steps %llu", s->pending_seq,
              s->restarted ? "restart after a watchdog stop" : "after a stopped clock",
              (unsigned long long)s->st[C_STEPS]);
}

static void advance(struct server *s) {
    s->j++;
    s->t_next = s->t0 + (double)s->j * s->dt;
}

static void apply_pending(struct server *s) {
    uint32_t seq = s->pending_seq;
    double u = s->pending_u, y;
    int restarted = s->restarted;
    s->has_pending = 0;
    s->restarted = 0;
    s->held_u = u;
    s->idle_ticks = 0;
    s->safe_mode = 0;
    if (rig_step(s, u, &y) != 0) {
        drive_safe_now(s);
        reply_error(s, seq, PZ_E_RIG, "rig: the device refused the command");
        advance(s);
        return;
    }
    uint64_t ticks = 1 + s->missed_since_reply;
    s->missed_since_reply = 0;
    uint16_t status = 0;
    if (ticks > 1) { /* every reply with ticks > 1 is either a restart or late */
        if (restarted) {
            s->st[C_RESTARTS]++;
            status |= PZ_ST_RESTART;
        } else {
            s->st[C_LATE]++;
            status |= PZ_ST_LATE;
        }
    }
    if (s->last.clipped) status |= PZ_ST_CLIPPED;
    if (s->last.safe) status |= PZ_ST_SAFE;
    s->st[C_STEPS]++;
    unsigned char *b = s->last_reply;
    put_f64(b, y);
    put_f64(b + 8, s->last.u_cmd_V);
    put_f64(b + 16, s->last.v_abs_V);
    put_u32(b + 24, ticks > UINT32_MAX ? UINT32_MAX : (uint32_t)ticks);
    put_u16(b + 28, status);
    put_u16(b + 30, 0);
    s->has_last_step = 1;
    s->last_step_seq = seq;
    reply(s, PZ_STEP | PZ_REPLY, seq, b, PZ_STEP_ACK_SIZE);
    advance(s);
}

/* Run this tick at the safe command and answer the pending SAFE (hw/README.md). */
static void apply_safe(struct server *s) {
    uint32_t seq = s->pending_safe_seq;
    double y;
    s->has_pending_safe = 0;
    s->held_u = safe_u(s);
    if (rig_step(s, s->held_u, &y) != 0) drive_safe_now(s);
    log_event(s, "safe: SAFE seq %u arrived after tick %llu, applied at tick %llu (drive %g V), "
              "steps %llu", seq, (unsigned long long)s->pending_safe_after,
              (unsigned long long)s->st[C_TICKS], s->last.v_abs_V,
              (unsigned long long)s->st[C_STEPS]);
    unsigned char b[8];
    put_f64(b, s->last.v_abs_V);
    reply(s, PZ_SAFE | PZ_REPLY, seq, b, 8);
    if (fabs(s->last.v_abs_V - s->safe_V) <= SAFE_TOL_V) {
        reset_clock(s); /* at the safe voltage: the clock stops */
        return;
    }
    s->safe_mode = 1; /* a slew limit: keep ticking towards the safe voltage */
    s->idle_ticks = s->watchdog;
    advance(s);
}

static void tick(struct server *s) {
    s->st[C_TICKS]++;
    if (s->has_pending_safe) {
        apply_safe(s);
        return;
    }
    if (s->has_pending) {
        apply_pending(s);
        return;
    }
    double y;
    s->st[C_MISSED]++;
    s->missed_since_reply++;
    s->idle_ticks++;
    if (s->idle_ticks == s->watchdog) {
        s->st[C_WATCHDOG]++;
        s->safe_mode = 1;
        s->held_u = safe_u(s);
        log_event(s, "watchdog trip: %u periods without a STEP, driving the safe voltage %g V",
                  s->watchdog, s->safe_V);
    }
    if (rig_step(s, s->held_u, &y) != 0) drive_safe_now(s); /* the DAC holds; time goes on */
    if (s->safe_mode && (fabs(s->last.v_abs_V - s->safe_V) <= SAFE_TOL_V ||
                         s->idle_ticks > (uint64_t)s->watchdog + 100000)) {
        s->running = 0; /* at the safe voltage: stop the clock */
        s->stopped_by_watchdog = 1;
        s->t_next = INFINITY;
        return;
    }
    advance(s);
}

/* ------------------------------------------------------------------ sessions */
static void open_session(struct server *s, const struct sockaddr_in *from, const char *who) {
    uint64_t token = 0;
    while (token == 0) {
        if (getrandom(&token, sizeof token, 0) != (ssize_t)sizeof token) token = 0;
    }
    s->has_session = 1;
    s->token = token;
    if (from) s->owner = *from;
    snprintf(s->owner_name, sizeof s->owner_name, "%s", who);
    s->session_last_rx = now_s();
    log_event(s, "session open: %s %s", s->udp ? "udp" : "tcp", who);
}

static void close_session(struct server *s, const char *why) {
    drive_safe_now(s);
    reset_clock(s);
    s->has_session = 0;
    s->token = 0;
    log_event(s, "session close: %s", why);
}

static void drop_connection(struct server *s) {
    if (s->conn >= 0) close(s->conn);
    s->conn = -1;
    s->tcplen = 0;
}

static void end_connection(struct server *s, const char *why) {
    if (s->has_session) {
        close_session(s, why);
    } else {
        drive_safe_now(s);
        reset_clock(s);
    }
    drop_connection(s);
}

static void expire(struct server *s, double now) {
    double since;
    if (s->has_session)
        since = s->session_last_rx;
    else if (s->conn >= 0)
        since = s->conn_last_rx;
    else
        return;
    if (now - since < s->session_timeout) return;
    char why[128];
    snprintf(why, sizeof why, "expired after %g s without a request", s->session_timeout);
    if (s->has_session)
        close_session(s, why);
    else
        log_event(s, "connection closed: %s", why);
    drop_connection(s);
}

/* ------------------------------------------------------------------ requests */
static int32_t seq_distance(uint32_t a, uint32_t b) { return (int32_t)(a - b); }

static int32_t track_seq(struct server *s, uint32_t seq) {
    if (!s->has_last_seq) {
        s->has_last_seq = 1;
        s->last_seq = seq;
        return 1;
    }
    int32_t d = seq_distance(seq, s->last_seq);
    if (d > 1) s->st[C_LOST] += (uint64_t)(d - 1);
    if (d > 0) s->last_seq = seq;
    return d;
}

static void malformed_request(struct server *s, uint32_t seq, const char *text) {
    s->st[C_MALFORMED]++;
    reply_error(s, seq, PZ_E_BAD_MESSAGE, text);
}

static void on_step(struct server *s, uint32_t seq, const unsigned char *p, size_t n) {
    if (n != 8) {
        malformed_request(s, seq, "STEP: payload must be 8 bytes");
        return;
    }
    if (s->has_last_step && seq == s->last_step_seq) { /* a retransmission: resend its reply */
        unsigned char dup[PZ_STEP_ACK_SIZE];
        s->st[C_STALE]++;
        memcpy(dup, s->last_reply, sizeof dup);
        put_u16(dup + 28, (uint16_t)(dup[28] | dup[29] << 8 | PZ_ST_DUPLICATE));
        reply(s, PZ_STEP | PZ_REPLY, seq, dup, sizeof dup);
        return;
    }
    if (s->has_pending && seq == s->pending_seq) { /* queued already */
        s->st[C_STALE]++;
        return;
    }
    if (s->has_pending_safe) { /* a SAFE is due at the next tick: no STEP before it */
        s->st[C_STALE]++;
        return;
    }
    if (track_seq(s, seq) <= 0) {
        s->st[C_STALE]++;
        return;
    }
    double u = get_f64(p);
    if (!isfinite(u)) {
        char text[128];
        snprintf(text, sizeof text, "u_V: must be a finite number, got %s",
                 isnan(u) ? "nan" : (u > 0 ? "inf" : "-inf"));
        drive_safe_now(s);
        reset_clock(s);
        reply_error(s, seq, PZ_E_REFUSED, text);
        return;
    }
    s->has_pending = 1;
    s->pending_seq = seq;
    s->pending_u = u;
    if (!s->running) start_clock(s);
}

static void on_reset(struct server *s, uint32_t seq, const unsigned char *p, size_t n) {
    if (n != 8) {
        malformed_request(s, seq, "RESET: payload must be 8 bytes");
        return;
    }
    long long seed = (long long)get_u64(p);
    double y0;
    reset_clock(s);
    memset(s->st, 0, sizeof s->st);
    s->has_last_step = 0;
    if (s->dev.ops->reset(&s->dev, seed, s->offset, &y0) != 0) {
        reply_error(s, seq, PZ_E_RIG, "rig: the device could not be reset");
        return;
    }
    s->last = (struct record){0.0, s->offset, 0, 0};
    s->held_u = 0.0;
    unsigned char b[8];
    put_f64(b, y0);
    reply(s, PZ_RESET | PZ_REPLY, seq, b, 8);
}

static void on_hello(struct server *s, uint32_t seq) {
    static unsigned char b[PZ_HELLO_ACK_SIZE + sizeof s->describe];
    double d[7] = {s->dt, s->vmin, s->vmax, s->offset, s->slew, s->safe_V, s->session_timeout};
    for (int i = 0; i < 7; i++) put_f64(b + 8 * i, d[i]);
    put_u32(b + 56, s->watchdog);
    size_t n = strlen(s->describe);
    memcpy(b + PZ_HELLO_ACK_SIZE, s->describe, n);
    reply(s, PZ_HELLO | PZ_REPLY, seq, b, PZ_HELLO_ACK_SIZE + n);
}

static void on_stats(struct server *s, uint32_t seq) {
    unsigned char b[PZ_STATS_ACK_SIZE];
    for (int i = 0; i < C_COUNT; i++) put_u64(b + 8 * i, s->st[i]);
    put_f64(b + 8 * C_COUNT, s->last.v_abs_V);
    put_u32(b + 8 * C_COUNT + 8, s->safe_mode ? 2u : (s->running ? 1u : 0u));
    reply(s, PZ_STATS | PZ_REPLY, seq, b, sizeof b);
}

/* One of the owner's requests (already authenticated). */
static void handle(struct server *s, int type, uint32_t seq, const unsigned char *p, size_t n) {
    if (type == PZ_STEP) {
        on_step(s, seq, p, n);
        return;
    }
    if (type == PZ_HELLO || type == PZ_RESET) { /* a new session or trial */
        s->has_last_seq = 1;
        s->last_seq = seq;
    } else {
        track_seq(s, seq);
    }
    switch (type) {
    case PZ_HELLO:
        on_hello(s, seq);
        break;
    case PZ_RESET:
        on_reset(s, seq, p, n);
        break;
    case PZ_STATS:
        on_stats(s, seq);
        break;
    case PZ_SAFE: {
        if (s->running) { /* applied at the next tick; a pending STEP is never applied */
            if (s->has_pending) s->st[C_STALE]++;
            s->has_pending = 0;
            s->has_pending_safe = 1;
            s->pending_safe_seq = seq;
            s->pending_safe_after = s->st[C_TICKS];
            break;
        }
        unsigned char b[8];
        drive_safe_now(s);
        reset_clock(s);
        log_event(s, "safe: SAFE seq %u with the clock stopped, applied at once (drive %g V)", seq,
                  s->last.v_abs_V);
        put_f64(b, s->last.v_abs_V);
        reply(s, PZ_SAFE | PZ_REPLY, seq, b, 8);
        break;
    }
    case PZ_CLOSE:
        reply(s, PZ_CLOSE | PZ_REPLY, seq, NULL, 0);
        close_session(s, "CLOSE from the owner");
        if (!s->udp) drop_connection(s);
        break;
    default: {
        char text[64];
        snprintf(text, sizeof text, "message: unknown type 0x%02x", type);
        malformed_request(s, seq, text);
    }
    }
}

/* Parse a header: 0 and the fields, or -1 with the reason. */
static int parse_header(const unsigned char *m, size_t len, int *type, uint32_t *seq,
                        uint32_t *n, uint64_t *token, char *why, size_t wlen) {
    if (len < PZ_HEADER_SIZE) {
        snprintf(why, wlen, "message: %zu bytes is shorter than the header (24)", len);
        return -1;
    }
    if (memcmp(m, PZ_MAGIC, 4) != 0) {
        snprintf(why, wlen, "message: bad magic");
        return -1;
    }
    if (m[4] != PZ_VERSION) {
        snprintf(why, wlen, "message: protocol version %u, expected %u", m[4], PZ_VERSION);
        return -1;
    }
    *type = m[5];
    *seq = get_u32(m + 8);
    *n = get_u32(m + 12);
    *token = get_u64(m + 16);
    if (*n > PZ_MAX_PAYLOAD) {
        snprintf(why, wlen, "message: payload length %u too large", *n);
        return -1;
    }
    return 0;
}

/* ------------------------------------------------------------------ UDP */
static void on_datagram(struct server *s, const unsigned char *m, size_t len,
                        const struct sockaddr_in *from) {
    char src[64], why[160];
    int type;
    uint32_t seq, n;
    uint64_t token;
    addr_name(from, src, sizeof src);
    if (parse_header(m, len, &type, &seq, &n, &token, why, sizeof why) != 0) {
        drop(s, DROP_MALFORMED, src, why);
        return;
    }
    if (len != PZ_HEADER_SIZE + n) {
        snprintf(why, sizeof why, "message: %zu bytes != 24 + payload length %u", len, n);
        drop(s, DROP_MALFORMED, src, why);
        return;
    }
    int is_owner = s->has_session && token == s->token &&
                   from->sin_addr.s_addr == s->owner.sin_addr.s_addr &&
                   from->sin_port == s->owner.sin_port;
    if (is_owner) {
        s->session_last_rx = now_s();
        handle(s, type, seq, m + PZ_HEADER_SIZE, n);
        return;
    }
    if (type != PZ_HELLO) {
        snprintf(why, sizeof why, "type 0x%02x: %s", type,
                 s->has_session ? "not the session's owner or token" : "no session is open");
        drop(s, DROP_FOREIGN, src, why);
        return;
    }
    if (s->has_session) {
        unsigned char body[128], out[256];
        drop(s, DROP_FOREIGN, src, "HELLO during another client's session");
        size_t bn = error_payload(body, PZ_E_BUSY, "busy: another client owns the rig's session");
        send_to(s, from, out, pack(out, PZ_ERROR, seq, body, bn, 0));
        return;
    }
    open_session(s, from, src);
    handle(s, type, seq, m + PZ_HEADER_SIZE, n);
}

static void read_udp(struct server *s) {
    static unsigned char buf[MAX_MSG + 1];
    for (int i = 0; i < DRAIN_BATCH; i++) {
        struct sockaddr_in from;
        socklen_t fl = sizeof from;
        ssize_t k = recvfrom(s->sock, buf, sizeof buf, MSG_DONTWAIT, (struct sockaddr *)&from,
                             &fl);
        if (k < 0) return; /* EAGAIN: drained */
        on_datagram(s, buf, (size_t)k, &from);
    }
}

/* ------------------------------------------------------------------ TCP */
static void accept_tcp(struct server *s) {
    struct sockaddr_in from;
    socklen_t fl = sizeof from;
    int c = accept(s->sock, (struct sockaddr *)&from, &fl);
    if (c < 0) return;
    char src[64];
    addr_name(&from, src, sizeof src);
    if (s->conn >= 0) { /* one client at a time: say so, then close */
        unsigned char body[128], out[256];
        drop(s, DROP_FOREIGN, src, "connection during another client's session");
        size_t bn = error_payload(body, PZ_E_BUSY, "busy: another client owns the rig's session");
        send_all(c, out, pack(out, PZ_ERROR, 0, body, bn, 0));
        close(c);
        return;
    }
    int one = 1;
    setsockopt(c, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    fcntl(c, F_SETFL, fcntl(c, F_GETFL) | O_NONBLOCK);
    s->conn = c;
    s->tcplen = 0;
    s->conn_last_rx = now_s();
    snprintf(s->conn_peer, sizeof s->conn_peer, "%s", src);
}

static void on_tcp_message(struct server *s, int type, uint32_t seq, uint64_t token,
                           const unsigned char *p, size_t n) {
    if (!s->has_session && type == PZ_HELLO) {
        open_session(s, NULL, s->conn_peer);
    } else if (!s->has_session || token != s->token) {
        char why[96];
        const char *reason = s->has_session ? "wrong session token" : "no HELLO yet";
        snprintf(why, sizeof why, "type 0x%02x: %s", type, reason);
        drop(s, DROP_MALFORMED, s->conn_peer, why);
        snprintf(why, sizeof why, "message: %s", reason);
        reply_error(s, seq, PZ_E_BAD_MESSAGE, why);
        end_connection(s, reason);
        return;
    }
    s->session_last_rx = s->conn_last_rx;
    handle(s, type, seq, p, n);
}

static void read_tcp(struct server *s) {
    ssize_t k = recv(s->conn, s->tcpbuf + s->tcplen, MAX_MSG - s->tcplen, MSG_DONTWAIT);
    if (k < 0 && (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)) return;
    if (k <= 0) {
        end_connection(s, "the client closed the connection");
        return;
    }
    s->tcplen += (size_t)k;
    while (s->conn >= 0 && s->tcplen >= PZ_HEADER_SIZE) {
        int type;
        uint32_t seq, n;
        uint64_t token;
        char why[160];
        if (parse_header(s->tcpbuf, s->tcplen, &type, &seq, &n, &token, why, sizeof why) != 0) {
            char cause[200];
            drop(s, DROP_MALFORMED, s->conn_peer, why);
            reply_error(s, 0, PZ_E_BAD_MESSAGE, why);
            snprintf(cause, sizeof cause, "malformed header (%s)", why);
            end_connection(s, cause); /* the stream cannot be re-synchronised: safe now */
            return;
        }
        if (s->tcplen < PZ_HEADER_SIZE + n) return;
        s->conn_last_rx = now_s();
        on_tcp_message(s, type, seq, token, s->tcpbuf + PZ_HEADER_SIZE, n);
        if (s->conn < 0) return;
        size_t used = PZ_HEADER_SIZE + n;
        memmove(s->tcpbuf, s->tcpbuf + used, s->tcplen - used);
        s->tcplen -= used;
    }
}

/* ------------------------------------------------------------------ the loop */
/* Wait for input until the next tick (at most 20 ms). With the command for the next tick
 * already pending there is nothing to wait for but the tick: clock_nanosleep to it. */
static void wait_and_read(struct server *s) {
    double now = now_s();
    if (s->running && (s->has_pending || s->has_pending_safe) && s->t_next > now) {
        struct timespec ts = to_timespec(s->t_next);
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR && !g_stop) {
        }
    }
    double timeout = s->running ? s->t_next - now_s() : 0.02;
    if (timeout > 0.02) timeout = 0.02;
    if (timeout < 0) timeout = 0;
    struct pollfd fds[2] = {{s->sock, POLLIN, 0}, {s->conn, POLLIN, 0}};
    nfds_t nf = s->conn >= 0 ? 2 : 1;
    struct timespec ts = to_timespec(timeout);
    if (ppoll(fds, nf, &ts, NULL) <= 0) return;
    if (fds[0].revents & POLLIN) {
        if (s->udp)
            read_udp(s);
        else
            accept_tcp(s);
    }
    if (nf == 2 && s->conn >= 0 && (fds[1].revents & (POLLIN | POLLHUP | POLLERR))) read_tcp(s);
}

static void final_counters(struct server *s, char *buf, size_t len) {
    size_t off = 0;
    off += (size_t)snprintf(buf + off, len - off, "{");
    for (int i = 0; i < C_COUNT && off < len; i++)
        off += (size_t)snprintf(buf + off, len - off, "%s\"%s\": %llu", i ? ", " : "",
                                COUNTER_NAMES[i], (unsigned long long)s->st[i]);
    if (off < len) snprintf(buf + off, len - off, "}");
}

static int serve(struct server *s, unsigned port) {
    double start = now_s();
    log_event(s, "start: %s://127.0.0.1:%u, dt %g s, watchdog %u periods, session timeout %g s",
              s->udp ? "udp" : "tcp", port, s->dt, s->watchdog, s->session_timeout);
    while (!g_stop) {
        double now = now_s();
        if (s->duration > 0 && now - start >= s->duration) break;
        expire(s, now);
        flush_drops(s);
        wait_and_read(s);
        if (s->running && now_s() >= s->t_next) tick(s);
    }
    drive_safe_now(s);
    if (s->has_session) close_session(s, "server stopping");
    drop_connection(s);
    close(s->sock);
    char counters[1024];
    final_counters(s, counters, sizeof counters);
    log_event(s, "stop: %s", counters);
    printf("stopped: %s\n", counters);
    return 0;
}

/* ------------------------------------------------------------------ settings */
static int fail(const char *fmt, ...) {
    va_list ap;
    fprintf(stderr, "bench-server: ");
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fprintf(stderr, "\n");
    return 2;
}

static int parse_double(const char *name, const char *text, double *out) {
    char *end;
    errno = 0;
    double v = strtod(text, &end);
    if (errno || end == text || *end || !isfinite(v)) return fail("%s: not a number: %s", name, text);
    *out = v;
    return 0;
}

static const char *USAGE =
    "usage: bench-server [--transport udp|tcp] [--port N] [--watchdog-periods N]\n"
    "                    [--session-timeout S] [--duration S] [--log FILE] [--device sim|daq]\n"
    "                    [--dt S] [--slew V_PER_S] [--safe offset|zero]\n";

int main(int argc, char **argv) {
    struct server s;
    memset(&s, 0, sizeof s);
    s.udp = 1;
    s.dt = 0.0005;
    s.vmin = 0.0;
    s.vmax = 150.0;
    s.offset = 30.0;
    s.slew = 0.0;
    s.session_timeout = 10.0;
    s.conn = -1;
    double port = 47110, watchdog = 20;
    const char *device = "sim", *log_path = NULL, *safe = "offset";
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            fputs(USAGE, stdout);
            return 0;
        }
        if (i + 1 >= argc) return fail("%s: needs a value\n%s", a, USAGE);
        const char *v = argv[++i];
        int rc = 0;
        if (!strcmp(a, "--transport")) {
            if (strcmp(v, "udp") && strcmp(v, "tcp")) return fail("transport: must be udp or tcp, got %s", v);
            s.udp = !strcmp(v, "udp");
        } else if (!strcmp(a, "--port")) {
            rc = parse_double("port", v, &port);
        } else if (!strcmp(a, "--watchdog-periods")) {
            rc = parse_double("watchdog_periods", v, &watchdog);
        } else if (!strcmp(a, "--session-timeout")) {
            rc = parse_double("session_timeout_s", v, &s.session_timeout);
        } else if (!strcmp(a, "--duration")) {
            rc = parse_double("duration", v, &s.duration);
            if (!rc && s.duration <= 0) return fail("duration: must be > 0, got %s", v);
        } else if (!strcmp(a, "--dt")) {
            rc = parse_double("dt_s", v, &s.dt);
            if (!rc && s.dt <= 0) return fail("dt_s: must be > 0, got %s", v);
        } else if (!strcmp(a, "--slew")) {
            rc = parse_double("slew_V_per_s", v, &s.slew);
            if (!rc && s.slew < 0) return fail("slew_V_per_s: must be >= 0, got %s", v);
        } else if (!strcmp(a, "--log")) {
            log_path = v;
        } else if (!strcmp(a, "--device")) {
            device = v;
        } else if (!strcmp(a, "--safe")) {
            safe = v;
        } else {
            return fail("unknown option %s\n%s", a, USAGE);
        }
        if (rc) return rc;
    }
    if (port < 0 || port > 65535 || port != floor(port)) return fail("port: must be an integer in [0, 65535]");
    if (watchdog < 1 || watchdog > UINT32_MAX || watchdog != floor(watchdog))
        return fail("watchdog_periods: must be an integer in [1, %u]", UINT32_MAX);
    if (s.session_timeout <= 0) return fail("session_timeout_s: must be > 0");
    if (watchdog * s.dt >= s.session_timeout)
        return fail("watchdog_periods: %.0f periods of %g s = %g s must be shorter than the "
                    "session timeout (%g s)", watchdog, s.dt, watchdog * s.dt, s.session_timeout);
    s.watchdog = (uint32_t)watchdog;
    if (!strcmp(safe, "offset"))
        s.safe_V = s.offset;
    else if (!strcmp(safe, "zero"))
        s.safe_V = 0.0;
    else
        return fail("safe: must be offset or zero, got %s", safe);
    if (!strcmp(device, "sim"))
        s.dev.ops = &device_sim_ops;
    else if (!strcmp(device, "daq"))
        s.dev.ops = &device_daq_ops;
    else
        return fail("device: must be sim or daq, got %s", device);
    s.dev.dt_s = s.dt;
    char err[256];
    if (s.dev.ops->open(&s.dev, err, sizeof err) != 0) return fail("%s", err);
    if (s.dev.ops->describe(&s.dev, s.describe, sizeof s.describe) != 0)
        return fail("device: description too long");
    if (log_path && !(s.logf = fopen(log_path, "a"))) return fail("log: cannot open %s: %s", log_path, strerror(errno));
    s.tcpbuf = malloc(MAX_MSG);
    if (!s.tcpbuf) return fail("out of memory");

    s.sock = socket(AF_INET, s.udp ? SOCK_DGRAM : SOCK_STREAM, 0);
    if (s.sock < 0) return fail("socket: %s", strerror(errno));
    int one = 1, rcv = RCVBUF_BYTES;
    setsockopt(s.sock, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    if (s.udp) setsockopt(s.sock, SOL_SOCKET, SO_RCVBUF, &rcv, sizeof rcv);
    struct sockaddr_in addr = {0};
    addr.sin_family = AF_INET;
    addr.sin_port = htons((uint16_t)port);
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK); /* loopback only */
    if (bind(s.sock, (struct sockaddr *)&addr, sizeof addr) != 0)
        return fail("bind 127.0.0.1:%.0f: %s", port, strerror(errno));
    if (!s.udp && listen(s.sock, 4) != 0) return fail("listen: %s", strerror(errno));
    fcntl(s.sock, F_SETFL, fcntl(s.sock, F_GETFL) | O_NONBLOCK);
    socklen_t al = sizeof addr;
    getsockname(s.sock, (struct sockaddr *)&addr, &al);

    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);

    reset_clock(&s);
    double y0;
    s.dev.ops->reset(&s.dev, -1, s.offset, &y0);
    drive_safe_now(&s);
    printf("serving bench-server-%s on %s://127.0.0.1:%u (dt %g s, watchdog %u periods, "
           "session timeout %g s)\n",
           s.dev.ops->name, s.udp ? "udp" : "tcp", ntohs(addr.sin_port), s.dt, s.watchdog,
           s.session_timeout);
    fflush(stdout);
    int rc = serve(&s, ntohs(addr.sin_port));
    s.dev.ops->close(&s.dev);
    if (s.logf) fclose(s.logf);
    free(s.tcpbuf);
    return rc;
}
