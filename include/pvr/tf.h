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
 * smallest spacing); the renderer corrects it for its actual step. A TF
 * with a unit distance (pvr_tf_set_unit_distance, VTK's "scalar opacity
 * unit distance") gives instead the opacity of a path of that length, so
 * it looks the same at any voxel spacing.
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
#include "volume.h"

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
/* Point i in sorted order: xrgb = x, r, g, b; xa = x, a. PVR_ERANGE for i
 * out of range. */
pvr_status pvr_tf_rgb_point(const pvr_tf *tf, int i, double xrgb[4]);
pvr_status pvr_tf_alpha_point(const pvr_tf *tf, int i, double xa[2]);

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

/*
 * Opacity per unit distance. d = 0 (the default): opacity is per reference
 * step, as above. d > 0: opacity is that of a path of length d, in world
 * units, or (of_diagonal != 0) d times the diagonal of the volume's box, so
 * a preset looks alike on volumes of any size and unit. Converting needs
 * the volume's geometry: pvr_tf_bind_volume. PVR_EINVAL for d < 0 or not
 * finite.
 */
pvr_status pvr_tf_set_unit_distance(pvr_tf *tf, double d, int of_diagonal);
/* The unit distance (0: per reference step); *of_diagonal if non-NULL. */
double pvr_tf_unit_distance(const pvr_tf *tf, int *of_diagonal);
/*
 * Tells a TF the volume it is rendered with (dims and spacing of the whole
 * volume). From then on pvr_tf_eval and pvr_tf_max_alpha give the opacity
 * of one reference step s (the smallest spacing) converted from the unit
 * distance d (world: d; of_diagonal: d times the box diagonal):
 * 1 - (1 - a)^(s / d). pvr_ctx_frame binds the TF it receives on every
 * rank; a caller of pvr_render_brick or pvr_render_reference with such a
 * TF binds it itself. Harmless for a TF with no unit distance.
 * PVR_EINVAL for a dimension < 2 or a spacing not > 0.
 */
pvr_status pvr_tf_bind_volume(pvr_tf *tf, const int dims[3], const double spacing[3]);

/*
 * Colour spaces for interpolation between colour points (ParaView's):
 * RGB (linear in each channel), Lab (CIE L*a*b*, D65, from sRGB), Diverging
 * (Moreland's Msh, white inserted between distinct saturated ends), HSV
 * (hue the short way round). pvr_tf_color_space_parse takes ParaView's
 * names ("RGB", "Lab" or "CIELAB", "Diverging", "HSV", any case).
 */
typedef enum pvr_color_space {
    PVR_COLOR_RGB = 0,
    PVR_COLOR_LAB = 1,
    PVR_COLOR_DIVERGING = 2,
    PVR_COLOR_HSV = 3
} pvr_color_space;
pvr_status pvr_color_space_parse(const char *name, pvr_color_space *out);
/* The colour at s in [0,1] between c0 (s = 0) and c1 (s = 1), in [0,1]. */
void pvr_color_interp(pvr_color_space cs, double s, const double c0[3], const double c1[3], double out[3]);
/* ParaView's opacity between two points at s in [0,1]: y0 at 0, y1 at 1,
 * the curve passing (y0 + y1) / 2 at s = midpoint; sharpness 0 is linear,
 * 1 a step at the midpoint, between a Hermite curve (vtkPiecewiseFunction). */
double pvr_opacity_interp(double s, double y0, double y1, double midpoint, double sharpness);

/*
 * Presets. "opaque" (a skin iso-surface: a steep opacity ramp to 1, so most
 * rays terminate early) and "transparent" (opacity <= 0.05 everywhere: no
 * ray terminates early) are relative to the value range and need no
 * volume, as are the colour maps "rainbow", "cool-warm" and "viridis"
 * (value to colour, a ramp of opacity over the upper 90% of the range, per
 * 1/100 of the diagonal).
 * The anatomy presets read the volume's histogram (pvr_tf_preset_for):
 *   "ct-skin", "ct-bone", "ct-skin-bone" (translucent skin over opaque bone):
 *     positions on a Hounsfield-like scale found in the histogram: air is
 *     the 1st percentile, soft tissue the highest histogram peak above 15%
 *     of the range (so int16 HU data, 12-bit data with an offset and
 *     rescaled CT work alike);
 *   "mri-head" (the head's surface), "mri-brain" (the brain, the skin faint):
 *     percentiles of the foreground (the voxels above 5% of the range).
 * pvr_tf_preset_for gives data-unit TFs for those and the above for the
 * others; vol may be NULL for the range-relative presets only (the
 * anatomy ones then fail with PVR_EINVAL saying they need the volume).
 * PVR_EINVAL for an unknown name, naming the presets.
 */
pvr_status pvr_tf_preset(const char *name, pvr_tf **out);
pvr_status pvr_tf_preset_err(const char *name, pvr_tf **out, pvr_err *err);
pvr_status pvr_tf_preset_for(const char *name, const pvr_volume *vol, pvr_tf **out, pvr_err *err);
/* The preset names, NULL-terminated (static). */
const char *const *pvr_tf_preset_names(void);

/* ParaView transfer-function / colour-map JSON (an object or an array of
 * objects with "RGBPoints": [x,r,g,b,...] and optional "Points":
 * [x,a,mid,sharp,...]), read with cJSON. Without "Points" the opacity is a
 * ramp 0..1 over the RGBPoints' range. "ColorSpace" (RGB, Lab, Diverging,
 * HSV; default RGB) and each opacity point's midpoint and sharpness are
 * honoured: the curves are resampled into linear pieces (within 1/2000 of
 * the exact curve, pvr_color_interp / pvr_opacity_interp). Points may come in any order (sorted
 * in O(n log n); equal x keep file order); more than PVR_TF_MAX_POINTS in
 * either array fails at once with PVR_ERANGE naming the limit. The file
 * must be a regular file of at most 64 MiB (a FIFO or device fails with
 * PVR_EIO, unread). */
pvr_status pvr_tf_read_paraview(const char *path, pvr_tf **out, pvr_err *err);
pvr_status pvr_tf_parse_paraview(const char *json, size_t len, pvr_tf **out, pvr_err *err);

/* Opens a preset name or a ParaView JSON file. */
pvr_status pvr_tf_open(const char *spec, pvr_tf **out, pvr_err *err);
/* The same for a given volume (vol may be NULL): the anatomy presets. */
pvr_status pvr_tf_open_for(const char *spec, const pvr_volume *vol, pvr_tf **out, pvr_err *err);

#ifdef __cplusplus
}
#endif
#endif
