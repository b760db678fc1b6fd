/*
 * tf.c - piecewise-linear transfer functions: points, evaluation, presets.
 * The ParaView JSON importer is in lib/io/tf_json.c; baking into a lookup
 * table for the renderer is in render_params.c.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "pvri.h"

#define TF_PI 3.14159265358979323846

pvr_status pvr_tf_create(int relative, pvr_tf **out)
{
    pvr_tf *tf;
    if (!out) return PVR_EINVAL;
    *out = NULL;
    tf = calloc(1, sizeof *tf);
    if (!tf) return PVR_ENOMEM;
    tf->relative = relative ? 1 : 0;
    *out = tf;
    return PVR_OK;
}

void pvr_tf_destroy(pvr_tf *tf)
{
    if (!tf) return;
    free(tf->rgb);
    free(tf->alpha);
    free(tf);
}

int pvr_tf_relative(const pvr_tf *tf) { return tf ? tf->relative : 0; }
int pvr_tf_rgb_count(const pvr_tf *tf) { return tf ? tf->nrgb : 0; }
int pvr_tf_alpha_count(const pvr_tf *tf) { return tf ? tf->nalpha : 0; }

pvr_status pvr_tf_rgb_point(const pvr_tf *tf, int i, double xrgb[4])
{
    if (!tf || !xrgb) return PVR_EINVAL;
    if (i < 0 || i >= tf->nrgb) return PVR_ERANGE;
    xrgb[0] = tf->rgb[i].x;
    memcpy(xrgb + 1, tf->rgb[i].v, 3 * sizeof(double));
    return PVR_OK;
}

pvr_status pvr_tf_alpha_point(const pvr_tf *tf, int i, double xa[2])
{
    if (!tf || !xa) return PVR_EINVAL;
    if (i < 0 || i >= tf->nalpha) return PVR_ERANGE;
    xa[0] = tf->alpha[i].x;
    xa[1] = tf->alpha[i].v[0];
    return PVR_OK;
}

pvr_status pvr_tf_copy(const pvr_tf *tf, pvr_tf **out)
{
    pvr_tf *c;
    pvr_status s;
    int i;
    if (!tf || !out) return PVR_EINVAL;
    if ((s = pvr_tf_create(tf->relative, &c))) return s;
    for (i = 0; i < tf->nrgb && !s; i++)
        s = pvr_tf_add_rgb(c, tf->rgb[i].x, tf->rgb[i].v[0], tf->rgb[i].v[1], tf->rgb[i].v[2]);
    for (i = 0; i < tf->nalpha && !s; i++) s = pvr_tf_add_alpha(c, tf->alpha[i].x, tf->alpha[i].v[0]);
    c->unit_d = tf->unit_d;
    c->unit_diag = tf->unit_diag;
    c->unit_k = tf->unit_k;
    if (s) {
        pvr_tf_destroy(c);
        return s;
    }
    *out = c;
    return PVR_OK;
}

/* Room for `more` points in a curve of *n (at most PVR_TF_MAX_POINTS). */
static pvr_status tf_reserve(pvri_tf_point **pts, int *n, int *cap, int more)
{
    int nc;
    pvri_tf_point *np;
    if (more > PVR_TF_MAX_POINTS - *n) return PVR_ERANGE;
    if (*n + more <= *cap) return PVR_OK;
    nc = *cap ? *cap : 8;
    while (nc < *n + more) nc = nc > PVR_TF_MAX_POINTS / 2 ? PVR_TF_MAX_POINTS : 2 * nc;
    np = realloc(*pts, (size_t)nc * sizeof *np);
    if (!np) return PVR_ENOMEM;
    *pts = np;
    *cap = nc;
    return PVR_OK;
}

/* Inserts keeping x sorted; equal x keeps insertion order (a step). O(1)
 * when x is not below the last point, O(n) (one memmove) otherwise. */
static pvr_status tf_insert(pvri_tf_point **pts, int *n, int *cap, pvri_tf_point p)
{
    int lo = 0, hi;
    pvr_status s;
    if ((s = tf_reserve(pts, n, cap, 1))) return s;
    hi = *n;
    while (lo < hi) { /* after the last point with x <= p.x */
        int mid = lo + (hi - lo) / 2;
        if ((*pts)[mid].x <= p.x) lo = mid + 1; else hi = mid;
    }
    if (lo < *n) memmove(*pts + lo + 1, *pts + lo, (size_t)(*n - lo) * sizeof **pts);
    (*pts)[lo] = p;
    (*n)++;
    return PVR_OK;
}

/* Bulk insertion: the new points sorted by (x, their order), then merged
 * after existing points of equal x: the result of adding them one by one,
 * in O(n + m log m). */
typedef struct tf_keyed {
    pvri_tf_point p;
    int seq;
} tf_keyed;

static int tf_keyed_cmp(const void *a_, const void *b_)
{
    const tf_keyed *a = a_, *b = b_;
    if (a->p.x < b->p.x) return -1;
    if (a->p.x > b->p.x) return 1;
    return (a->seq > b->seq) - (a->seq < b->seq); /* stable */
}

static pvr_status tf_insert_many(pvri_tf_point **pts, int *n, int *cap, const pvri_tf_point *add, int m)
{
    tf_keyed *k;
    pvri_tf_point *merged;
    pvr_status s;
    int i, a, b, o;
    if (m == 0) return PVR_OK;
    if ((s = tf_reserve(pts, n, cap, m))) return s;
    k = malloc((size_t)m * sizeof *k);
    merged = malloc((size_t)(*n + m) * sizeof *merged);
    if (!k || !merged) {
        free(k);
        free(merged);
        return PVR_ENOMEM;
    }
    for (i = 0; i < m; i++) {
        k[i].p = add[i];
        k[i].seq = i;
    }
    qsort(k, (size_t)m, sizeof *k, tf_keyed_cmp);
    for (a = 0, b = 0, o = 0; a < *n || b < m;)
        merged[o++] = (b >= m || (a < *n && (*pts)[a].x <= k[b].p.x)) ? (*pts)[a++] : k[b++].p;
    memcpy(*pts, merged, (size_t)o * sizeof *merged);
    *n = o;
    free(k);
    free(merged);
    return PVR_OK;
}

static int unit(double v) { return isfinite(v) && v >= 0.0 && v <= 1.0; }

/* The first of ncomp components of v (a point after x) outside [0, 1]. */
static int bad_component(const double *v, int ncomp)
{
    int c;
    for (c = 0; c < ncomp; c++)
        if (!unit(v[c])) return c;
    return -1;
}

static const char *const comp_name[2][3] = {{"r", "g", "b"}, {"a", "", ""}};

/* The message for a refused point: which, and what was wrong. */
static pvr_status point_err(pvr_err *err, int alpha, long index, double x, const double *v, int ncomp)
{
    const char *curve = alpha ? "opacity" : "colour";
    char which[48] = "";
    int c;
    if (index >= 0) snprintf(which, sizeof which, " %ld", index);
    if (!isfinite(x)) return pvr_err_set(err, PVR_EINVAL, "tf: %s point%s: x %g is not finite", curve, which, x);
    c = bad_component(v, ncomp);
    return pvr_err_set(err, PVR_EINVAL, "tf: %s point%s at x %g: %s %g out of [0, 1]", curve, which, x,
                       comp_name[alpha][c < 0 ? 0 : c], c < 0 ? 0.0 : v[c]);
}

static pvr_status full_err(pvr_err *err, pvr_status s, int alpha, int have, long more)
{
    if (s == PVR_ERANGE)
        return pvr_err_set(err, s, "tf: %ld more %s points would exceed PVR_TF_MAX_POINTS (%d; the curve holds %d)",
                           more, alpha ? "opacity" : "colour", PVR_TF_MAX_POINTS, have);
    if (s == PVR_ENOMEM) return pvr_err_set(err, s, "tf: out of memory");
    return s;
}

pvr_status pvr_tf_add_rgb_err(pvr_tf *tf, double x, double r, double g, double b, pvr_err *err)
{
    pvri_tf_point p;
    double v[3];
    pvr_status s;
    if (!tf) return pvr_err_set(err, PVR_EINVAL, "tf: NULL transfer function");
    v[0] = r;
    v[1] = g;
    v[2] = b;
    if (!isfinite(x) || bad_component(v, 3) >= 0) return point_err(err, 0, -1, x, v, 3);
    p.x = x;
    p.v[0] = r;
    p.v[1] = g;
    p.v[2] = b;
    s = tf_insert(&tf->rgb, &tf->nrgb, &tf->caprgb, p);
    return s ? full_err(err, s, 0, tf->nrgb, 1) : PVR_OK;
}

pvr_status pvr_tf_add_rgb(pvr_tf *tf, double x, double r, double g, double b)
{
    return pvr_tf_add_rgb_err(tf, x, r, g, b, NULL);
}

pvr_status pvr_tf_add_alpha_err(pvr_tf *tf, double x, double a, pvr_err *err)
{
    pvri_tf_point p;
    pvr_status s;
    if (!tf) return pvr_err_set(err, PVR_EINVAL, "tf: NULL transfer function");
    if (!isfinite(x) || !unit(a)) return point_err(err, 1, -1, x, &a, 1);
    memset(&p, 0, sizeof p);
    p.x = x;
    p.v[0] = a;
    s = tf_insert(&tf->alpha, &tf->nalpha, &tf->capalpha, p);
    return s ? full_err(err, s, 1, tf->nalpha, 1) : PVR_OK;
}

pvr_status pvr_tf_add_alpha(pvr_tf *tf, double x, double a) { return pvr_tf_add_alpha_err(tf, x, a, NULL); }

/* pvr_tf_add_rgb_points / pvr_tf_add_alpha_points: ncomp values a point
 * after x. Everything is checked before anything is added. */
static pvr_status tf_add_points(pvri_tf_point **pts, int *cnt, int *cap, const double *v, int n, int ncomp, int *bad,
                                pvr_err *err)
{
    pvri_tf_point *p;
    pvr_status s;
    int i, c, stride = ncomp + 1, alpha = ncomp == 1;
    if (bad) *bad = -1;
    if (n < 0) return pvr_err_set(err, PVR_EINVAL, "tf: %d points: the count is negative", n);
    if (n > 0 && !v) return pvr_err_set(err, PVR_EINVAL, "tf: %d points but a NULL array", n);
    if (n > PVR_TF_MAX_POINTS - *cnt) return full_err(err, PVR_ERANGE, alpha, *cnt, n);
    for (i = 0; i < n; i++) {
        int ok = isfinite(v[stride * i]);
        for (c = 1; c <= ncomp; c++) ok = ok && unit(v[stride * i + c]);
        if (!ok) {
            if (bad) *bad = i;
            return point_err(err, alpha, i, v[stride * i], v + stride * i + 1, ncomp);
        }
    }
    if (n == 0) return PVR_OK;
    p = calloc((size_t)n, sizeof *p);
    if (!p) return full_err(err, PVR_ENOMEM, alpha, *cnt, n);
    for (i = 0; i < n; i++) {
        p[i].x = v[stride * i];
        for (c = 0; c < ncomp; c++) p[i].v[c] = v[stride * i + 1 + c];
    }
    s = tf_insert_many(pts, cnt, cap, p, n);
    free(p);
    return s ? full_err(err, s, alpha, *cnt, n) : PVR_OK;
}

pvr_status pvr_tf_add_rgb_points_err(pvr_tf *tf, const double *xrgb, int n, int *bad, pvr_err *err)
{
    if (bad) *bad = -1;
    if (!tf) return pvr_err_set(err, PVR_EINVAL, "tf: NULL transfer function");
    return tf_add_points(&tf->rgb, &tf->nrgb, &tf->caprgb, xrgb, n, 3, bad, err);
}

pvr_status pvr_tf_add_rgb_points(pvr_tf *tf, const double *xrgb, int n, int *bad)
{
    return pvr_tf_add_rgb_points_err(tf, xrgb, n, bad, NULL);
}

pvr_status pvr_tf_add_alpha_points_err(pvr_tf *tf, const double *xa, int n, int *bad, pvr_err *err)
{
    if (bad) *bad = -1;
    if (!tf) return pvr_err_set(err, PVR_EINVAL, "tf: NULL transfer function");
    return tf_add_points(&tf->alpha, &tf->nalpha, &tf->capalpha, xa, n, 1, bad, err);
}

pvr_status pvr_tf_add_alpha_points(pvr_tf *tf, const double *xa, int n, int *bad)
{
    return pvr_tf_add_alpha_points_err(tf, xa, n, bad, NULL);
}

/* The position at which a TF is evaluated for data value x. Relative TFs
 * use the fraction of the range; a range with hi <= lo (a constant volume)
 * is widened as pvr_volume_range widens it, so the TF is read at 0 there
 * instead of at 0/0. Halving keeps hi - lo finite for any finite range.
 * NaN when x (or the range) is not a number: the caller makes it
 * transparent. */
static double tf_pos(const pvr_tf *tf, double x, const double range[2])
{
    double lo, hi;
    if (!tf->relative) return x;
    lo = range ? range[0] : 0.0; /* no range given: the unit range */
    hi = range ? range[1] : 1.0;
    if (!(hi > lo)) hi = lo + (fabs(lo) * 1e-6 > 1 ? fabs(lo) * 1e-6 : 1);
    return (x * 0.5 - lo * 0.5) / (hi * 0.5 - lo * 0.5);
}

/* Points of equal x make a step: below x the curve runs to the first of
 * them, from x on it starts at the last (points between are unused).
 * hint (may be NULL): the segment to try first, updated to the one found;
 * a ray's next sample mostly lies in the segment of the last one. The
 * segment p[lo] <= x < p[lo + 1] is unique, so a hint never changes the
 * result. */
static void tf_eval_pts(const pvri_tf_point *p, int n, int ncomp, double x, double *out, int *hint)
{
    int lo = hint ? *hint : 0, hi, c;
    if (x < p[0].x) {
        for (c = 0; c < ncomp; c++) out[c] = p[0].v[c];
        return;
    }
    if (x >= p[n - 1].x) {
        for (c = 0; c < ncomp; c++) out[c] = p[n - 1].v[c];
        return;
    }
    if (lo < 0 || lo >= n - 1 || !(p[lo].x <= x && x < p[lo + 1].x)) {
        lo = 0;
        hi = n - 1;
        while (hi - lo > 1) { /* p[lo].x <= x < p[hi].x */
            int mid = (lo + hi) / 2;
            if (p[mid].x <= x) lo = mid; else hi = mid;
        }
        if (hint) *hint = lo;
    }
    hi = lo + 1;
    {
        double w = p[hi].x > p[lo].x ? (x - p[lo].x) / (p[hi].x - p[lo].x) : 1.0;
        for (c = 0; c < ncomp; c++) out[c] = p[lo].v[c] + w * (p[hi].v[c] - p[lo].v[c]);
    }
}

/* Opacity over a unit distance to opacity per reference step, once bound
 * (1 - (1 - a)^k, k = step / distance; exact at 0 and 1). */
static double tf_unit_correct(const pvr_tf *tf, double a)
{
    if (!(tf->unit_d > 0) || !(tf->unit_k > 0) || a <= 0.0) return a;
    if (a >= 1.0) return 1.0;
    return -expm1(tf->unit_k * log1p(-a));
}

pvr_status pvr_tf_set_unit_distance(pvr_tf *tf, double d, int of_diagonal)
{
    if (!tf || !isfinite(d) || d < 0) return PVR_EINVAL;
    tf->unit_d = d;
    tf->unit_diag = d > 0 && of_diagonal ? 1 : 0;
    tf->unit_k = 0; /* bind again */
    return PVR_OK;
}

double pvr_tf_unit_distance(const pvr_tf *tf, int *of_diagonal)
{
    if (of_diagonal) *of_diagonal = tf ? tf->unit_diag : 0;
    return tf ? tf->unit_d : 0.0;
}

pvr_status pvr_tf_bind_volume(pvr_tf *tf, const int dims[3], const double spacing[3])
{
    double step, diag = 0, d;
    int a;
    if (!tf || !dims || !spacing) return PVR_EINVAL;
    for (a = 0; a < 3; a++)
        if (dims[a] < 2 || !(spacing[a] > 0) || !isfinite(spacing[a])) return PVR_EINVAL;
    step = spacing[0];
    for (a = 0; a < 3; a++) {
        double e = (dims[a] - 1) * spacing[a];
        if (spacing[a] < step) step = spacing[a];
        diag += e * e;
    }
    if (!(tf->unit_d > 0)) return PVR_OK;
    d = tf->unit_diag ? tf->unit_d * sqrt(diag) : tf->unit_d;
    if (!(d > 0) || !isfinite(step / d)) return PVR_EINVAL;
    tf->unit_k = step / d;
    return PVR_OK;
}

/* The curves at data value x, opacity not yet corrected; 0 when the TF
 * is missing or x not a number. hint as tf_eval_pts (NULL, or colour's
 * and opacity's). Returns 0 when everything is transparent that way. */
static int tf_eval_raw(const pvr_tf *tf, double x, const double range[2], int *hint, double rgba[4])
{
    double u;
    if (!tf) { /* no TF: nothing is visible */
        rgba[0] = rgba[1] = rgba[2] = rgba[3] = 0.0;
        return 0;
    }
    u = tf_pos(tf, x, range);
    if (isnan(u)) { /* a NaN voxel is transparent (volume.h) */
        rgba[0] = rgba[1] = rgba[2] = rgba[3] = 0.0;
        return 0;
    }
    if (tf->nrgb) tf_eval_pts(tf->rgb, tf->nrgb, 3, u, rgba, hint);
    else rgba[0] = rgba[1] = rgba[2] = 1.0;
    if (tf->nalpha) tf_eval_pts(tf->alpha, tf->nalpha, 1, u, rgba + 3, hint ? hint + 1 : NULL);
    else rgba[3] = 0.0;
    return 1;
}

void pvr_tf_eval(const pvr_tf *tf, double x, const double range[2], double rgba[4])
{
    if (!rgba) return;
    if (tf_eval_raw(tf, x, range, NULL, rgba)) rgba[3] = tf_unit_correct(tf, rgba[3]);
}

void pvri_tf_eval_step(const pvr_tf *tf, double x, const double range[2], double r, int hint[2], double rgba[4])
{
    /* tf_unit_correct, then the step's correction, in one power */
    if (tf_eval_raw(tf, x, range, hint, rgba))
        rgba[3] = pvr_opacity_correct(rgba[3], tf->unit_d > 0 && tf->unit_k > 0 ? tf->unit_k * r : r);
}

double pvr_tf_max_alpha(const pvr_tf *tf, double x0, double x1, const double range[2])
{
    double u0, u1, m, a;
    int i;
    if (!tf || !tf->nalpha) return 0.0;
    if (x1 < x0) { double t = x0; x0 = x1; x1 = t; }
    u0 = tf_pos(tf, x0, range);
    u1 = tf_pos(tf, x1, range);
    if (isnan(u0) || isnan(u1)) return 0.0; /* as pvr_tf_eval: transparent */
    tf_eval_pts(tf->alpha, tf->nalpha, 1, u0, &m, NULL);
    tf_eval_pts(tf->alpha, tf->nalpha, 1, u1, &a, NULL);
    if (a > m) m = a;
    for (i = 0; i < tf->nalpha; i++) /* a linear piece peaks at a point */
        if (tf->alpha[i].x > u0 && tf->alpha[i].x < u1 && tf->alpha[i].v[0] > m) m = tf->alpha[i].v[0];
    return tf_unit_correct(tf, m); /* monotone: the maximum stays the maximum */
}

/* --- colour spaces and ParaView's opacity curve ---------------------------- */

pvr_status pvr_color_space_parse(const char *name, pvr_color_space *out)
{
    static const struct { const char *n; pvr_color_space cs; } names[] = {
        {"rgb", PVR_COLOR_RGB}, {"lab", PVR_COLOR_LAB}, {"cielab", PVR_COLOR_LAB},
        {"diverging", PVR_COLOR_DIVERGING}, {"hsv", PVR_COLOR_HSV}};
    size_t i, k;
    if (!name || !out) return PVR_EINVAL;
    for (i = 0; i < sizeof names / sizeof names[0]; i++) {
        const char *a = name, *b = names[i].n;
        for (k = 0; a[k] && b[k]; k++) {
            char c = a[k];
            if (c >= 'A' && c <= 'Z') c = (char)(c - 'A' + 'a');
            if (c != b[k]) break;
        }
        if (!a[k] && !b[k]) {
            *out = names[i].cs;
            return PVR_OK;
        }
    }
    return PVR_EINVAL;
}

/* sRGB <-> CIE L*a*b* (D65), the constants VTK's vtkMath uses. */
static double srgb_to_lin(double c) { return c > 0.04045 ? pow((c + 0.055) / 1.055, 2.4) : c / 12.92; }
static double lin_to_srgb(double c) { return c > 0.0031308 ? 1.055 * pow(c, 1.0 / 2.4) - 0.055 : 12.92 * c; }
static double lab_f(double t) { return t > 0.008856 ? cbrt(t) : 7.787 * t + 16.0 / 116.0; }
static double lab_finv(double f)
{
    double t = f * f * f;
    return t > 0.008856 ? t : (f - 16.0 / 116.0) / 7.787;
}
static const double REF_X = 0.9505, REF_Y = 1.000, REF_Z = 1.089;

static void rgb_to_lab(const double rgb[3], double lab[3])
{
    double r = srgb_to_lin(rgb[0]), g = srgb_to_lin(rgb[1]), b = srgb_to_lin(rgb[2]);
    double X = 0.4124 * r + 0.3576 * g + 0.1805 * b;
    double Y = 0.2126 * r + 0.7152 * g + 0.0722 * b;
    double Z = 0.0193 * r + 0.1192 * g + 0.9505 * b;
    double fx = lab_f(X / REF_X), fy = lab_f(Y / REF_Y), fz = lab_f(Z / REF_Z);
    lab[0] = 116.0 * fy - 16.0;
    lab[1] = 500.0 * (fx - fy);
    lab[2] = 200.0 * (fy - fz);
}

static void lab_to_rgb(const double lab[3], double rgb[3])
{
    double fy = (lab[0] + 16.0) / 116.0, fx = lab[1] / 500.0 + fy, fz = fy - lab[2] / 200.0;
    double X = REF_X * lab_finv(fx), Y = REF_Y * lab_finv(fy), Z = REF_Z * lab_finv(fz);
    double c[3], m;
    int i;
    c[0] = lin_to_srgb(3.2406 * X - 1.5372 * Y - 0.4986 * Z);
    c[1] = lin_to_srgb(-0.9689 * X + 1.8758 * Y + 0.0415 * Z);
    c[2] = lin_to_srgb(0.0557 * X - 0.2040 * Y + 1.0570 * Z);
    /* Out of gamut: scale down a channel above 1 (as VTK), clip below 0. */
    m = c[0] > c[1] ? c[0] : c[1];
    if (c[2] > m) m = c[2];
    for (i = 0; i < 3; i++) {
        double v = m > 1.0 ? c[i] / m : c[i];
        rgb[i] = v < 0.0 ? 0.0 : v > 1.0 ? 1.0 : v;
    }
}

/* Moreland's Msh: polar L*a*b*. */
static void lab_to_msh(const double lab[3], double msh[3])
{
    double M = sqrt(lab[0] * lab[0] + lab[1] * lab[1] + lab[2] * lab[2]);
    msh[0] = M;
    msh[1] = M > 0.001 ? acos(lab[0] / M) : 0.0;
    msh[2] = msh[1] > 0.001 ? atan2(lab[2], lab[1]) : 0.0;
}

static void msh_to_lab(const double msh[3], double lab[3])
{
    lab[0] = msh[0] * cos(msh[1]);
    lab[1] = msh[0] * sin(msh[1]) * cos(msh[2]);
    lab[2] = msh[0] * sin(msh[1]) * sin(msh[2]);
}

static double angle_diff(double a, double b)
{
    double d = fabs(a - b);
    d = fmod(d, 2.0 * TF_PI);
    return d > TF_PI ? 2.0 * TF_PI - d : d;
}

/* A hue for an unsaturated end that keeps the perceptual change even. */
static double adjust_hue(const double msh[3], double unsat_m)
{
    double spin;
    if (msh[0] >= unsat_m - 0.1) return msh[2];
    spin = msh[1] * sqrt(unsat_m * unsat_m - msh[0] * msh[0]) / (msh[0] * sin(msh[1]));
    return msh[2] > -0.3 * TF_PI ? msh[2] + spin : msh[2] - spin;
}

static void rgb_to_hsv(const double c[3], double hsv[3])
{
    double mx = fmax(c[0], fmax(c[1], c[2])), mn = fmin(c[0], fmin(c[1], c[2])), d = mx - mn, h = 0;
    if (d > 0) {
        if (mx == c[0]) h = (c[1] - c[2]) / d / 6.0;
        else if (mx == c[1]) h = (2.0 + (c[2] - c[0]) / d) / 6.0;
        else h = (4.0 + (c[0] - c[1]) / d) / 6.0;
        if (h < 0) h += 1.0;
    }
    hsv[0] = h;
    hsv[1] = mx > 0 ? d / mx : 0.0;
    hsv[2] = mx;
}

static void hsv_to_rgb(const double hsv[3], double c[3])
{
    double h = hsv[0] * 6.0, s = hsv[1], v = hsv[2], f, p, q, t;
    int i;
    h = fmod(h, 6.0);
    if (h < 0) h += 6.0;
    i = (int)floor(h);
    if (i > 5) i = 5;
    f = h - i;
    p = v * (1 - s);
    q = v * (1 - s * f);
    t = v * (1 - s * (1 - f));
    switch (i) {
    case 0: c[0] = v; c[1] = t; c[2] = p; break;
    case 1: c[0] = q; c[1] = v; c[2] = p; break;
    case 2: c[0] = p; c[1] = v; c[2] = t; break;
    case 3: c[0] = p; c[1] = q; c[2] = v; break;
    case 4: c[0] = t; c[1] = p; c[2] = v; break;
    default: c[0] = v; c[1] = p; c[2] = q; break;
    }
}

void pvr_color_interp(pvr_color_space cs, double s, const double c0[3], const double c1[3], double out[3])
{
    double a[3], b[3], m[3];
    int i;
    if (!c0 || !c1 || !out) return;
    if (!(s > 0)) s = 0; /* NaN too */
    if (s > 1) s = 1;
    switch (cs) {
    case PVR_COLOR_LAB:
        rgb_to_lab(c0, a);
        rgb_to_lab(c1, b);
        for (i = 0; i < 3; i++) m[i] = (1 - s) * a[i] + s * b[i];
        lab_to_rgb(m, out);
        return;
    case PVR_COLOR_DIVERGING:
        rgb_to_lab(c0, m);
        lab_to_msh(m, a);
        rgb_to_lab(c1, m);
        lab_to_msh(m, b);
        /* Two distinct saturated ends: white (at least M = 88) between. */
        if (a[1] > 0.05 && b[1] > 0.05 && angle_diff(a[2], b[2]) > 0.33 * TF_PI) {
            double mid = fmax(fmax(a[0], b[0]), 88.0);
            if (s < 0.5) {
                b[0] = mid; b[1] = 0; b[2] = 0;
                s = 2 * s;
            } else {
                a[0] = mid; a[1] = 0; a[2] = 0;
                s = 2 * s - 1;
            }
        }
        if (a[1] < 0.05 && b[1] > 0.05) a[2] = adjust_hue(b, a[0]);
        else if (b[1] < 0.05 && a[1] > 0.05) b[2] = adjust_hue(a, b[0]);
        for (i = 0; i < 3; i++) m[i] = (1 - s) * a[i] + s * b[i];
        msh_to_lab(m, a);
        lab_to_rgb(a, out);
        return;
    case PVR_COLOR_HSV:
        rgb_to_hsv(c0, a);
        rgb_to_hsv(c1, b);
        if (b[0] - a[0] > 0.5) a[0] += 1.0; /* the short way round */
        else if (a[0] - b[0] > 0.5) b[0] += 1.0;
        for (i = 0; i < 3; i++) m[i] = (1 - s) * a[i] + s * b[i];
        hsv_to_rgb(m, out);
        for (i = 0; i < 3; i++) out[i] = out[i] < 0 ? 0 : out[i] > 1 ? 1 : out[i];
        return;
    default:
        for (i = 0; i < 3; i++) out[i] = (1 - s) * c0[i] + s * c1[i];
        return;
    }
}

double pvr_opacity_interp(double s, double y0, double y1, double midpoint, double sharpness)
{
    double v, lo, hi, t;
    if (!(s > 0)) s = 0;
    if (s > 1) s = 1;
    if (!(midpoint >= 0.00001)) midpoint = 0.00001; /* away from degenerate ends, as VTK */
    if (midpoint > 0.99999) midpoint = 0.99999;
    if (!(sharpness >= 0)) sharpness = 0;
    if (sharpness > 1) sharpness = 1;
    /* the midpoint moves where the curve passes halfway */
    s = s < midpoint ? 0.5 * s / midpoint : 0.5 + 0.5 * (s - midpoint) / (1.0 - midpoint);
    if (sharpness > 0.99) return s < 0.5 ? y0 : y1;
    if (sharpness < 0.01) return (1 - s) * y0 + s * y1;
    /* sharper: compress s toward the ends, then a Hermite curve with the
     * end slopes (1 - sharpness) * (y1 - y0) */
    if (s < 0.5) s = 0.5 * pow(2 * s, 1.0 + 10 * sharpness);
    else if (s > 0.5) s = 1.0 - 0.5 * pow(2 * (1 - s), 1.0 + 10 * sharpness);
    t = (1.0 - sharpness) * (y1 - y0);
    v = (2 * s * s * s - 3 * s * s + 1) * y0 + (-2 * s * s * s + 3 * s * s) * y1 + (s * s * s - 2 * s * s + s) * t +
        (s * s * s - s * s) * t;
    lo = y0 < y1 ? y0 : y1;
    hi = y0 < y1 ? y1 : y0;
    return v < lo ? lo : v > hi ? hi : v;
}

/* --- presets ---------------------------------------------------------------- */

/* What the anatomy presets need from a volume: its range, and its
 * histogram (512 bins over the range, finite voxels). */
typedef struct tf_hist {
    double r[2]; /* lo, hi */
    double n[512];
    double total;
} tf_hist;

static pvr_status tf_hist_make(const pvr_volume *v, tf_hist *h)
{
    size_t i, nv;
    const int nb = 512;
    double scale;
    memset(h, 0, sizeof *h);
    pvr_volume_range(v, h->r);
    scale = nb / (h->r[1] - h->r[0]);
    nv = (size_t)v->dims[0] * (size_t)v->dims[1] * (size_t)v->dims[2];
    for (i = 0; i < nv; i++) {
        double x;
        int b;
        switch (v->type) {
        case PVR_UINT8: x = ((const uint8_t *)v->data)[i]; break;
        case PVR_INT16: x = ((const int16_t *)v->data)[i]; break;
        case PVR_UINT16: x = ((const uint16_t *)v->data)[i]; break;
        default: x = ((const float *)v->data)[i]; break;
        }
        if (!isfinite(x)) continue;
        b = (int)((x - h->r[0]) * scale);
        if (b < 0) b = 0;
        if (b >= nb) b = nb - 1;
        h->n[b] += 1;
        h->total += 1;
    }
    return h->total > 0 ? PVR_OK : PVR_EINVAL;
}

static double tf_hist_x(const tf_hist *h, double bin) { return h->r[0] + (h->r[1] - h->r[0]) * bin / 512.0; }

/* The value below which fraction q of the voxels at or above `from` lie
 * (linear within a bin). */
static double tf_hist_pct(const tf_hist *h, double from, double q)
{
    double tot = 0, want, acc = 0;
    int b, b0 = (int)((from - h->r[0]) / (h->r[1] - h->r[0]) * 512.0);
    if (b0 < 0) b0 = 0;
    if (b0 > 511) b0 = 511;
    for (b = b0; b < 512; b++) tot += h->n[b];
    want = q * tot;
    for (b = b0; b < 512; b++) {
        if (acc + h->n[b] >= want && h->n[b] > 0) return tf_hist_x(h, b + (want - acc) / h->n[b]);
        acc += h->n[b];
    }
    return h->r[1];
}

/* The centre of the fullest bin at or above `from`, smoothed with weights
 * 1 2 3 2 1 (so a peak one bin wide is found at its bin). */
static double tf_hist_peak(const tf_hist *h, double from)
{
    double best = -1;
    int b, k, bb = 511, b0 = (int)((from - h->r[0]) / (h->r[1] - h->r[0]) * 512.0);
    if (b0 < 0) b0 = 0;
    for (b = b0; b < 512; b++) {
        double sum = 0;
        for (k = b - 2; k <= b + 2; k++)
            if (k >= 0 && k < 512) sum += (3 - abs(k - b)) * h->n[k];
        if (sum > best) {
            best = sum;
            bb = b;
        }
    }
    return tf_hist_x(h, bb + 0.5);
}

/* A preset as lists of points on its own scale w, mapped to data values by
 * x = x0 + w * (x1 - x0). */
typedef struct tf_def {
    const char *name;
    int kind;            /* 0: relative to the range; 1: CT scale (air 0, tissue 1); 2: MRI foreground percentiles */
    int nrgb, nalpha;
    const double *rgb;   /* w, r, g, b */
    const double *alpha; /* w, a (for kind 2: w a percentile of the foreground, 0..1) */
    double unit;         /* opacity per this fraction of the diagonal; 0: per reference step */
    pvr_color_space cs;  /* interpolation between the colour points (resampled) */
} tf_def;

static const double OPAQUE_RGB[] = {0.0, 0.90, 0.62, 0.50, 0.20, 0.95, 0.75, 0.62, 0.35, 1.00, 0.98, 0.92,
                                    1.0, 1.00, 1.00, 1.00};
/* Skin iso-surface (CT skin ~500 of 0..3926 in the embedded head): a steep
 * ramp to full opacity, so most rays end early. */
static const double OPAQUE_A[] = {0.0, 0.0, 0.10, 0.0, 0.16, 1.0, 1.0, 1.0};
static const double TRANSP_RGB[] = {0.0, 0.30, 0.45, 1.00, 0.12, 1.00, 0.55, 0.35, 0.30, 1.00, 1.00, 0.95,
                                    1.0, 1.00, 1.00, 1.00};
/* Low opacity everywhere: max 0.01 per voxel, so even a cube's full
 * diagonal at N = 256 (443 voxels) keeps -ln(1 - A) = 4.4 < ln(100), so
 * A < 0.99 and no ray terminates early. */
static const double TRANSP_A[] = {0.0, 0.0, 0.05, 0.0, 0.12, 0.003, 0.30, 0.010, 1.0, 0.010};

/* The colour maps: a ramp of opacity from 10% of the range up. */
static const double RAINBOW_RGB[] = {0.0, 0.0, 0.0, 1.0, 0.25, 0.0, 1.0, 1.0, 0.5, 0.0, 1.0, 0.0,
                                     0.75, 1.0, 1.0, 0.0, 1.0, 1.0, 0.0, 0.0}; /* blue, cyan, green, yellow, red */
static const double COOLWARM_RGB[] = {0.0, 0.230, 0.299, 0.754, 1.0, 0.706, 0.016, 0.150};
static const double VIRIDIS_RGB[] = {
    0.000, 0.267004, 0.004874, 0.329415, 0.125, 0.282623, 0.140926, 0.457517, 0.250, 0.229739, 0.322361, 0.545706,
    0.375, 0.172719, 0.448791, 0.557885, 0.500, 0.127568, 0.566949, 0.550556, 0.625, 0.157851, 0.683765, 0.501686,
    0.750, 0.369214, 0.788888, 0.382914, 0.875, 0.678489, 0.863742, 0.189503, 1.000, 0.993248, 0.906157, 0.143936};
static const double MAP_A[] = {0.0, 0.0, 0.10, 0.0, 1.0, 0.12};

/* CT on a Hounsfield-like scale: w = 0 air, 1 soft tissue (water), so
 * w = 1 + HU / 1000 on calibrated data: skin at w ~ 0.5 (-500 HU), bone
 * from w ~ 1.3 (+300 HU). */
static const double CT_SKIN_RGB[] = {0.0, 0.55, 0.25, 0.15, 0.45, 0.85, 0.55, 0.42, 0.80, 0.96, 0.78, 0.66,
                                     1.2, 1.00, 0.90, 0.82, 3.0, 1.00, 1.00, 1.00};
static const double CT_SKIN_A[] = {0.0, 0.0, 0.45, 0.0, 0.62, 0.9, 1.0, 1.0};
static const double CT_BONE_RGB[] = {0.0, 0.60, 0.45, 0.30, 1.25, 0.85, 0.70, 0.52, 1.6, 0.98, 0.92, 0.80,
                                     2.5, 1.00, 1.00, 0.96};
static const double CT_BONE_A[] = {0.0, 0.0, 1.20, 0.0, 1.45, 0.85, 2.0, 1.0};
static const double CT_SB_RGB[] = {0.0, 0.80, 0.30, 0.20, 0.45, 0.92, 0.50, 0.38, 1.0, 0.95, 0.62, 0.50,
                                   1.22, 0.95, 0.85, 0.70, 1.5, 1.00, 0.97, 0.90, 2.5, 1.00, 1.00, 1.00};
static const double CT_SB_A[] = {0.0, 0.0, 0.45, 0.0, 0.6, 0.25, 0.9, 0.03, 1.15, 0.03, 1.30, 0.0, 1.32, 0.0, 1.55, 0.9,
                                 2.0, 1.0};
/* MRI: w = percentile of the foreground voxels (above 5% of the range). */
static const double MRI_HEAD_RGB[] = {0.0, 0.80, 0.55, 0.45, 0.5, 0.95, 0.80, 0.70, 1.0, 1.00, 0.97, 0.92};
static const double MRI_HEAD_A[] = {0.0, 0.0, 0.06, 0.0, 0.20, 1.0, 1.0, 1.0};
static const double MRI_BRAIN_RGB[] = {0.0, 0.50, 0.25, 0.35, 0.55, 0.92, 0.45, 0.45, 0.80, 1.00, 0.80, 0.55,
                                       1.0, 1.00, 1.00, 0.90};
static const double MRI_BRAIN_A[] = {0.0, 0.0, 0.10, 0.03, 0.45, 0.0, 0.62, 0.0, 0.80, 0.6, 1.0, 0.9};

#define N4(a) ((int)(sizeof(a) / sizeof(a[0]) / 4))
#define N2(a) ((int)(sizeof(a) / sizeof(a[0]) / 2))
static const tf_def tf_defs[] = {
    {"opaque", 0, N4(OPAQUE_RGB), N2(OPAQUE_A), OPAQUE_RGB, OPAQUE_A, 0, PVR_COLOR_RGB},
    {"transparent", 0, N4(TRANSP_RGB), N2(TRANSP_A), TRANSP_RGB, TRANSP_A, 0, PVR_COLOR_RGB},
    {"ct-skin", 1, N4(CT_SKIN_RGB), N2(CT_SKIN_A), CT_SKIN_RGB, CT_SKIN_A, 0.005, PVR_COLOR_RGB},
    {"ct-bone", 1, N4(CT_BONE_RGB), N2(CT_BONE_A), CT_BONE_RGB, CT_BONE_A, 0.005, PVR_COLOR_RGB},
    {"ct-skin-bone", 1, N4(CT_SB_RGB), N2(CT_SB_A), CT_SB_RGB, CT_SB_A, 0.005, PVR_COLOR_RGB},
    {"mri-head", 2, N4(MRI_HEAD_RGB), N2(MRI_HEAD_A), MRI_HEAD_RGB, MRI_HEAD_A, 0.005, PVR_COLOR_RGB},
    {"mri-brain", 2, N4(MRI_BRAIN_RGB), N2(MRI_BRAIN_A), MRI_BRAIN_RGB, MRI_BRAIN_A, 0.005, PVR_COLOR_RGB},
    {"rainbow", 0, N4(RAINBOW_RGB), N2(MAP_A), RAINBOW_RGB, MAP_A, 0.01, PVR_COLOR_RGB},
    {"cool-warm", 0, N4(COOLWARM_RGB), N2(MAP_A), COOLWARM_RGB, MAP_A, 0.01, PVR_COLOR_DIVERGING},
    {"viridis", 0, N4(VIRIDIS_RGB), N2(MAP_A), VIRIDIS_RGB, MAP_A, 0.01, PVR_COLOR_LAB},
};
#define TF_NDEFS ((int)(sizeof tf_defs / sizeof tf_defs[0]))

const char *const *pvr_tf_preset_names(void)
{
    static const char *names[TF_NDEFS + 1];
    int i;
    if (!names[0])
        for (i = 0; i < TF_NDEFS; i++) names[i] = tf_defs[i].name;
    return names;
}

/* Colour segments in a non-RGB space become 32 linear pieces each (a
 * colour map: the pieces are far below what the eye sees). */
static pvr_status tf_def_add_rgb(pvr_tf *tf, const tf_def *d, double x0, double x1)
{
    pvr_status s = PVR_OK;
    int i, k, sub = d->cs == PVR_COLOR_RGB ? 1 : 32;
    for (i = 0; i < d->nrgb && !s; i++) {
        const double *p = d->rgb + 4 * i;
        if (i == 0 || sub == 1) {
            s = pvr_tf_add_rgb(tf, x0 + p[0] * (x1 - x0), p[1], p[2], p[3]);
            continue;
        }
        for (k = 1; k <= sub && !s; k++) {
            const double *q = p - 4;
            double c[3], w = q[0] + (p[0] - q[0]) * k / sub;
            if (k < sub) pvr_color_interp(d->cs, (double)k / sub, q + 1, p + 1, c);
            else memcpy(c, p + 1, sizeof c); /* the point itself exactly */
            s = pvr_tf_add_rgb(tf, x0 + w * (x1 - x0), c[0], c[1], c[2]);
        }
    }
    return s;
}

pvr_status pvr_tf_preset_for(const char *name, const pvr_volume *vol, pvr_tf **out, pvr_err *err)
{
    const tf_def *d = NULL;
    tf_hist *h = NULL;
    pvr_tf *tf = NULL;
    pvr_status s;
    double x0 = 0, x1 = 1, fg = 0;
    int i;
    if (!out) return pvr_err_set(err, PVR_EINVAL, "tf preset: no output pointer");
    *out = NULL;
    if (!name) return pvr_err_set(err, PVR_EINVAL, "tf preset: no name");
    for (i = 0; i < TF_NDEFS; i++)
        if (strcmp(name, tf_defs[i].name) == 0) d = &tf_defs[i];
    if (!d)
        return pvr_err_set(err, PVR_EINVAL,
                           "no preset '%s' (have opaque, transparent, ct-skin, ct-bone, ct-skin-bone, mri-head, "
                           "mri-brain, rainbow, cool-warm, viridis)",
                           name);
    if (d->kind != 0) {
        if (!vol)
            return pvr_err_set(err, PVR_EINVAL, "preset '%s' reads the volume's histogram: it needs the volume", name);
        if (!(h = malloc(sizeof *h))) return pvr_err_set(err, PVR_ENOMEM, "tf preset: out of memory");
        if (tf_hist_make(vol, h)) {
            free(h);
            return pvr_err_set(err, PVR_EINVAL, "preset '%s': the volume has no finite voxel", name);
        }
        if (d->kind == 1) { /* air = the 1st percentile, tissue = the main peak above 15% */
            x0 = tf_hist_pct(h, h->r[0], 0.01);
            x1 = tf_hist_peak(h, x0 + 0.15 * (h->r[1] - x0));
            if (!(x1 > x0)) x1 = x0 + 0.25 * (h->r[1] - h->r[0]);
        } else {
            fg = h->r[0] + 0.05 * (h->r[1] - h->r[0]);
        }
    }
    if ((s = pvr_tf_create(d->kind == 0, &tf))) {
        free(h);
        return pvr_err_set(err, s, "tf preset: out of memory");
    }
    if (d->kind == 2) {
        /* colour and opacity at foreground percentiles: data values */
        for (i = 0; i < d->nrgb && !s; i++) {
            const double *p = d->rgb + 4 * i;
            s = pvr_tf_add_rgb(tf, tf_hist_pct(h, fg, p[0]), p[1], p[2], p[3]);
        }
        for (i = 0; i < d->nalpha && !s; i++)
            s = pvr_tf_add_alpha(tf, tf_hist_pct(h, fg, d->alpha[2 * i]), d->alpha[2 * i + 1]);
        if (!s) s = pvr_tf_add_alpha(tf, h->r[0], 0.0); /* the background stays clear */
    } else {
        s = tf_def_add_rgb(tf, d, x0, x1);
        for (i = 0; i < d->nalpha && !s; i++)
            s = pvr_tf_add_alpha(tf, x0 + d->alpha[2 * i] * (x1 - x0), d->alpha[2 * i + 1]);
    }
    if (!s && d->unit > 0) s = pvr_tf_set_unit_distance(tf, d->unit, 1);
    free(h);
    if (s) {
        pvr_tf_destroy(tf);
        return pvr_err_set(err, s, "tf preset '%s': cannot build it", name);
    }
    *out = tf;
    return PVR_OK;
}

pvr_status pvr_tf_preset(const char *name, pvr_tf **out)
{
    return pvr_tf_preset_for(name, NULL, out, NULL);
}

pvr_status pvr_tf_preset_err(const char *name, pvr_tf **out, pvr_err *err)
{
    return pvr_tf_preset_for(name, NULL, out, err);
}

static int tf_is_preset(const char *spec)
{
    int i;
    for (i = 0; i < TF_NDEFS; i++)
        if (strcmp(spec, tf_defs[i].name) == 0) return 1;
    return 0;
}

pvr_status pvr_tf_open_for(const char *spec, const pvr_volume *vol, pvr_tf **out, pvr_err *err)
{
    if (!spec || !out) return pvr_err_set(err, PVR_EINVAL, "tf: no name");
    if (tf_is_preset(spec)) return pvr_tf_preset_for(spec, vol, out, err);
    return pvr_tf_read_paraview(spec, out, err);
}

pvr_status pvr_tf_open(const char *spec, pvr_tf **out, pvr_err *err)
{
    return pvr_tf_open_for(spec, NULL, out, err);
}
