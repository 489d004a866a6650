/* The device interface: what the bench server needs from the hardware (or a simulation).
 *
 * Units: volts (absolute drive, after the driver offset) and micrometres (sensor reading,
 * zeroed at reset). See README.md, "The device interface", for the contract a DAQ back-end
 * must meet. */
#ifndef BENCH_DEVICE_H
#define BENCH_DEVICE_H

#include <stddef.h>

struct device;

struct device_ops {
    const char *name;
    /* Open the device; 0 on success, else -1 with a one-line reason in err. */
    int (*open)(struct device *dev, char *err, size_t errlen);
    /* Rest at rest_V (the offset), zero the sensor; *y0_um = the first reading. */
    int (*reset)(struct device *dev, long long seed, double rest_V, double *y0_um);
    /* Drive v_abs_V for one sample period; *y_um = the reading at the end of the period. */
    int (*step)(struct device *dev, double v_abs_V, double *y_um);
    /* Drive v_abs_V now, without waiting for a period (safe voltage). */
    int (*hold)(struct device *dev, double v_abs_V);
    /* The device's description as a JSON object (no trailing newline). */
    int (*describe)(struct device *dev, char *buf, size_t len);
    void (*close)(struct device *dev);
};

struct device {
    const struct device_ops *ops;
    double dt_s;       /* sample period, s */
    void *state;       /* back-end private */
};

extern const struct device_ops device_sim_ops;
extern const struct device_ops device_daq_ops;

#endif
