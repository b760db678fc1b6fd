/*
 * pvr/tf.h - piecewise-linear transfer functions.
 *
 * A transfer function maps a scalar to colour (RGB) and opacity through two
 * independent piecewise-linear curves, each a sorted list of control points.
 * Control-point positions are either in data units (as ParaView exports
 * them) or relative, 0..1 across the volume's value range (the presets).
 * Outside the first/last point the end value is held.
 *
 * Opacity means the opacity of one reference step (one voxel of the
 * smallest spacing); the renderer corrects it for its actual step.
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

/* relative != 0: control points are fractions of the value range. */
pvr_status pvr_tf_create(int relative, pvr_tf **out);
void pvr_tf_destroy(pvr_tf *tf);
pvr_status pvr_tf_copy(const pvr_tf *tf, pvr_tf **out);
int pvr_tf_relative(const pvr_tf *tf);

/* Adds a colour point (x, r, g, b), components in [0,1], x finite. Points
 * may come in any order; they are kept sorted. PVR_EINVAL otherwise. */
pvr_status pvr_tf_add_rgb(pvr_tf *tf, double x, double r, double g, double b);
/* Adds an opacity point (x, a), a in [0,1]. */
pvr_status pvr_tf_add_alpha(pvr_tf *tf, double x, double a);
int pvr_tf_rgb_count(const pvr_tf *tf);
int pvr_tf_alpha_count(const pvr_tf *tf);

/* Evaluates the TF at data value x for a volume whose value range is range
 * (used only for relative TFs): rgba[0..2] colour, rgba[3] opacity. A TF
 * with no colour points is white; with no opacity points, transparent. */
void pvr_tf_eval(const pvr_tf *tf, double x, const double range[2], double rgba[4]);

/* Largest opacity over data values [x0, x1] (exact: piecewise linear). */
double pvr_tf_max_alpha(const pvr_tf *tf, double x0, double x1, const double range[2]);

/* Presets: "opaque" (a skin iso-surface: a steep opacity ramp to 1, so most
 * rays terminate early) and "transparent" (opacity <= 0.05 everywhere: no
 * ray terminates early). PVR_EINVAL for an unknown name. */
pvr_status pvr_tf_preset(const char *name, pvr_tf **out);

/* ParaView transfer-function / colour-map JSON (an object or an array of
 * objects with "RGBPoints": [x,r,g,b,...] and optional "Points":
 * [x,a,mid,sharp,...]), read with cJSON. Without "Points" the opacity is a
 * ramp 0..1 over the RGBPoints' range. */
pvr_status pvr_tf_read_paraview(const char *path, pvr_tf **out, pvr_err *err);
pvr_status pvr_tf_parse_paraview(const char *json, size_t len, pvr_tf **out, pvr_err *err);

/* Opens a preset name or a ParaView JSON file. */
pvr_status pvr_tf_open(const char *spec, pvr_tf **out, pvr_err *err);

#ifdef __cplusplus
}
#endif
#endif
