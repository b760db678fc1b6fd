/*
 * pvr/tf.h - piecewise-linear transfer functions.
 *
 * A transfer function maps a scalar to colour (RGB) and opacity through two
 * independent piecewise-linear curves, each a sorted list of control points.
 * Control-point positions are either in data units (as ParaView exports
 * them) or relative, 0..1 across the volume's value range (the presets).
 * Outside the first/last point the end value is held. Points of equal
 * position make a step: below it the curve runs to the first of them, at
 * and above it starts from the last (points between are unused).
 * Each curve holds at most PVR_TF_MAX_POINTS points.
 *
 * Opacity means the opacity of one reference step (one voxel of the
 * smallest spacing); the renderer corrects it for its actual step.
 *
 * Errors: the calls that add points and pvr_tf_preset have forms ending in
 * _err that say what was wrong ("tf: colour point 3 at x 0.5: g 1.2 out
 * of [0, 1]", "tf: 2 more opacity points would exceed PVR_TF_MAX_POINTS
 * (65536; the curve holds 65535)", "tf: unknown preset 'x' (have: opaque,
 * transparent)"); the forms without are kept as they were.
 *
 * Ownership: create/destroy pairs; destroy(NULL) is harmless.
 * Thread safety: a TF may be read from many threads; editing is not
 * thread-safe.
 */
#ifndef PVR_TF_H
#define PVR_TF_H

#include "status.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct pvr_tf pvr_tf;

/* Most points per curve (colour and opacity each): what a frame's update
 * message carries (frame.c); adding more fails with PVR_ERANGE. */
#define PVR_TF_MAX_POINTS 65536

/* relative != 0: control points are fractions of the value range. */
pvr_status pvr_tf_create(int relative, pvr_tf **out);
void pvr_tf_destroy(pvr_tf *tf);
pvr_status pvr_tf_copy(const pvr_tf *tf, pvr_tf **out);
int pvr_tf_relative(const pvr_tf *tf);

/* Adds a colour point (x, r, g, b), components in [0,1], x finite. Points
 * may come in any order; they are kept sorted (O(1) when x is not below
 * the last point, one O(n) move otherwise: for many points in any order use
 * the bulk calls below). PVR_EINVAL for a bad value, PVR_ERANGE when the
 * curve already holds PVR_TF_MAX_POINTS. */
pvr_status pvr_tf_add_rgb(pvr_tf *tf, double x, double r, double g, double b);
pvr_status pvr_tf_add_rgb_err(pvr_tf *tf, double x, double r, double g, double b, pvr_err *err);
/* Adds an opacity point (x, a), a in [0,1]. */
pvr_status pvr_tf_add_alpha(pvr_tf *tf, double x, double a);
pvr_status pvr_tf_add_alpha_err(pvr_tf *tf, double x, double a, pvr_err *err);
/* Bulk forms, O(n log n) in any order: n points as x,r,g,b quadruples
 * (xrgb) or x,a pairs (xa), the same as adding them one by one in array
 * order (equal positions keep that order). All are checked first: on
 * PVR_EINVAL (*bad, if non-NULL, = index of the first bad point) or
 * PVR_ERANGE (too many points) nothing is added. */
pvr_status pvr_tf_add_rgb_points(pvr_tf *tf, const double *xrgb, int n, int *bad);
pvr_status pvr_tf_add_alpha_points(pvr_tf *tf, const double *xa, int n, int *bad);
pvr_status pvr_tf_add_rgb_points_err(pvr_tf *tf, const double *xrgb, int n, int *bad, pvr_err *err);
pvr_status pvr_tf_add_alpha_points_err(pvr_tf *tf, const double *xa, int n, int *bad, pvr_err *err);
int pvr_tf_rgb_count(const pvr_tf *tf);
int pvr_tf_alpha_count(const pvr_tf *tf);

/* Evaluates the TF at data value x for a volume whose value range is range
 * (used only for relative TFs): rgba[0..2] colour, rgba[3] opacity. A TF
 * with no colour points is white; with no opacity points, transparent.
 * A range with hi <= lo (a constant volume, e.g. {1,1}) is widened as
 * pvr_volume_range widens it (hi = lo + max(1, 1e-6 |lo|)), so every value
 * <= lo reads the TF at 0. A NaN x (or a NaN position from a non-finite
 * range) gives transparent black (0,0,0,0), never NaN. */
void pvr_tf_eval(const pvr_tf *tf, double x, const double range[2], double rgba[4]);

/* Largest opacity over data values [x0, x1] (exact: piecewise linear). */
double pvr_tf_max_alpha(const pvr_tf *tf, double x0, double x1, const double range[2]);

/* Presets: "opaque" (a skin iso-surface: a steep opacity ramp to 1, so most
 * rays terminate early) and "transparent" (opacity <= 0.05 everywhere: no
 * ray terminates early). PVR_EINVAL for an unknown name. */
pvr_status pvr_tf_preset(const char *name, pvr_tf **out);
pvr_status pvr_tf_preset_err(const char *name, pvr_tf **out, pvr_err *err);

/* ParaView transfer-function / colour-map JSON (an object or an array of
 * objects with "RGBPoints": [x,r,g,b,...] and optional "Points":
 * [x,a,mid,sharp,...]), read with cJSON. Without "Points" the opacity is a
 * ramp 0..1 over the RGBPoints' range. Points may come in any order (sorted
 * in O(n log n); equal x keep file order); more than PVR_TF_MAX_POINTS in
 * either array fails at once with PVR_ERANGE naming the limit. The file
 * must be a regular file of at most 64 MiB (a FIFO or device fails with
 * PVR_EIO, unread). */
pvr_status pvr_tf_read_paraview(const char *path, pvr_tf **out, pvr_err *err);
pvr_status pvr_tf_parse_paraview(const char *json, size_t len, pvr_tf **out, pvr_err *err);

/* Opens a preset name or a ParaView JSON file. */
pvr_status pvr_tf_open(const char *spec, pvr_tf **out, pvr_err *err);

#ifdef __cplusplus
}
#endif
#endif
