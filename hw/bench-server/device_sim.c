/* The simulated plant: a play operator (backlash hysteresis of half-width r) followed by a
 * first-order lag, y' = (g * p - y) / tau. Enough to close a loop; not the PFT-1110 model of
 * workbench.rigs.sim. Deterministic: no noise, so the seed is ignored. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "device.h"

/* Plant parameters (assumptions, not thesis numbers: a 150 um stroke over 150 V, the order
 * of the simulated PFT-1110's calibrated gain in workbench.rigs.sim). */
#define SIM_GAIN_UM_PER_V 1.0
#define SIM_TAU_S 0.002
#define SIM_PLAY_HALF_WIDTH_V 2.0

struct sim {
    double rest_V; /* the drive at which the sensor was zeroed */
    double p_V;    /* play operator output, relative to rest_V */
    double y_um;   /* lag output */
    double a;      /* exp(-dt / tau) */
};

static int sim_open(struct device *dev, char *err, size_t errlen) {
    struct sim *s = calloc(1, sizeof *s);
    if (!s) {
        snprintf(err, errlen, "device: out of memory");
        return -1;
    }
    s->a = exp(-dev->dt_s / SIM_TAU_S);
    dev->state = s;
    return 0;
}

static int sim_reset(struct device *dev, long long seed, double rest_V, double *y0_um) {
    struct sim *s = dev->state;
    (void)seed;
    s->rest_V = rest_V;
    s->p_V = 0.0;
    s->y_um = 0.0;
    *y0_um = s->y_um;
    return 0;
}

static int sim_step(struct device *dev, double v_abs_V, double *y_um) {
    struct sim *s = dev->state;
    double x = v_abs_V - s->rest_V;
    double lo = x - SIM_PLAY_HALF_WIDTH_V, hi = x + SIM_PLAY_HALF_WIDTH_V;
    s->p_V = fmax(lo, fmin(hi, s->p_V));
    s->y_um = s->a * s->y_um + (1.0 - s->a) * (SIM_GAIN_UM_PER_V * s->p_V);
    *y_um = s->y_um;
    return 0;
}

static int sim_hold(struct device *dev, double v_abs_V) {
    (void)dev;
    (void)v_abs_V; /* the plant only moves when time advances (step) */
    return 0;
}

static int sim_describe(struct device *dev, char *buf, size_t len) {
    int n = snprintf(buf, len,
                     "{\"rig\": \"bench-server\", \"device\": \"sim\", \"dt_s\": %.17g, "
                     "\"plant\": {\"model\": \"play operator + first-order lag\", "
                     "\"gain_um_per_V\": %.17g, \"tau_s\": %.17g, \"play_half_width_V\": %.17g}}",
                     dev->dt_s, SIM_GAIN_UM_PER_V, SIM_TAU_S, SIM_PLAY_HALF_WIDTH_V);
    return (n < 0 || (size_t)n >= len) ? -1 : 0;
}

static void sim_close(struct device *dev) {
    free(dev->state);
    dev->state = NULL;
}

const struct device_ops device_sim_ops = {
    "sim", sim_open, sim_reset, sim_step, sim_hold, sim_describe, sim_close,
};
