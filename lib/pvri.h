/*
 * pvri.h - internal definitions shared by lib/ files (not installed).
 */
#ifndef PVRI_H
#define PVRI_H

#include <stddef.h>
#include <stdint.h>
#include "pvr/pvr.h"

struct pvr_volume {
    pvr_voxel_type type;
    int dims[3];
    double spacing[3];
    double origin[3];
    void *data;
    size_t bytes;
    int range_valid;
    int range_user;
    double range[2];
};

typedef struct pvri_tf_point {
    double x;
    double v[3]; /* rgb, or v[0] = alpha */
} pvri_tf_point;

struct pvr_tf {
    int relative;
    int nrgb, nalpha, caprgb, capalpha;
    pvri_tf_point *rgb;
    pvri_tf_point *alpha;
    double unit_d;   /* opacity per this distance; 0: per reference step */
    int unit_diag;   /* unit_d is a fraction of the box diagonal */
    double unit_k;   /* bound (pvr_tf_bind_volume): reference step / distance; 0 unbound */
};

/* pvr_opacity_correct(pvr_tf_eval(tf, x, range)[3], r) and its colour, for
 * a ray's successive samples (the double reference): the unit-distance and
 * step corrections in one power (equal up to rounding), and each curve's
 * segment search started from hint[0] (colour) and hint[1] (opacity), which
 * the caller keeps per ray (start them at 0). */
void pvri_tf_eval_step(const pvr_tf *tf, double x, const double range[2], double r, int hint[2], double rgba[4]);

struct pvr_image {
    int width, height;
    pvr_rect active;
    float *px;
    pvr_transport *shared; /* pvr_image_create_shared: px is this transport's window */
};

/* Checked size arithmetic: returns 0 on overflow. */
int pvri_mul_size(size_t a, size_t b, size_t *out);

/* At most this many samples along one ray (raycast.c): a step set by a tiny
 * spacing on one axis (1, 1, 1e-9) or an extreme rate would otherwise take
 * ~1e11 samples per ray and run for hours. */
#define PVRI_MAX_RAY_SAMPLES (1 << 24)
/* PVR_EINVAL, naming the spacing and the rate, when a ray through a volume
 * of gdims voxels at this spacing and rate could take more samples. */
pvr_status pvri_check_ray_samples(const int gdims[3], const double spacing[3], double rate, pvr_err *err);

#endif
