/* The DAQ back-end: where a driver for the bench's data-acquisition board is linked.
 *
 * This file holds no driver. Each function documents what a back-end for a Linux DAQ library
 * must do (README.md, "The device interface"); as shipped, open() refuses with one line, so
 * the server never pretends to drive hardware it cannot reach. */
#include <stdio.h>

#include "device.h"

static int daq_open(struct device *dev, char *err, size_t errlen) {
    /* A driver opens the board here: one analog output (the amplifier's input), one analog
     * input (the displacement sensor), both ranges configured, the output set to the safe
     * voltage before returning. */
    (void)dev;
    snprintf(err, errlen,
             "device: no DAQ driver is linked into this build (see hw/bench-server/README.md, "
             "\"The device interface\")");
    return -1;
}

static int daq_reset(struct device *dev, long long seed, double rest_V, double *y0_um) {
    /* Write rest_V, wait for the stage to settle, read the sensor and keep that reading as
     * its zero; *y0_um is then 0 plus noise. The seed has no meaning on hardware. */
    (void)dev, (void)seed, (void)rest_V, (void)y0_um;
    return -1;
}

static int daq_step(struct device *dev, double v_abs_V, double *y_um) {
    /* Write v_abs_V to the output now, then return the sensor reading taken one sample
     * period later (a hardware-timed conversion, or a read at the server's next tick). */
    (void)dev, (void)v_abs_V, (void)y_um;
    return -1;
}

static int daq_hold(struct device *dev, double v_abs_V) {
    /* Write v_abs_V to the output now; must not block for longer than one period. */
    (void)dev, (void)v_abs_V;
    return -1;
}

static int daq_describe(struct device *dev, char *buf, size_t len) {
    (void)dev;
    int n = snprintf(buf, len, "{\"rig\": \"bench-server\", \"device\": \"daq\"}");
    return (n < 0 || (size_t)n >= len) ? -1 : 0;
}

static void daq_close(struct device *dev) {
    /* Leave the output at the last (safe) voltage and release the board. */
    (void)dev;
}

const struct device_ops device_daq_ops = {
    "daq", daq_open, daq_reset, daq_step, daq_hold, daq_describe, daq_close,
};
