/*
 * tf.c - piecewise-linear transfer functions: points, evaluation, presets.
 * The ParaView JSON importer is in lib/io/tf_json.c; baking into a lookup
 * table for the renderer is in render_params.c.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "pvri.h"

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

pvr_status pvr_tf_add_rgb(pvr_tf *tf, double x, double r, double g, double b)
{
    pvri_tf_point p;
    if (!tf || !isfinite(x) || !unit(r) || !unit(g) || !unit(b)) return PVR_EINVAL;
    p.x = x;
    p.v[0] = r;
    p.v[1] = g;
    p.v[2] = b;
    return tf_insert(&tf->rgb, &tf->nrgb, &tf->caprgb, p);
}

pvr_status pvr_tf_add_alpha(pvr_tf *tf, double x, double a)
{
    pvri_tf_point p;
    if (!tf || !isfinite(x) || !unit(a)) return PVR_EINVAL;
    memset(&p, 0, sizeof p);
    p.x = x;
    p.v[0] = a;
    return tf_insert(&tf->alpha, &tf->nalpha, &tf->capalpha, p);
}

/* pvr_tf_add_rgb_points / pvr_tf_add_alpha_points: ncomp values a point
 * after x. Everything is checked before anything is added. */
static pvr_status tf_add_points(pvri_tf_point **pts, int *cnt, int *cap, const double *v, int n, int ncomp, int *bad)
{
    pvri_tf_point *p;
    pvr_status s;
    int i, c, stride = ncomp + 1;
    if (bad) *bad = -1;
    if (n < 0 || (n > 0 && !v)) return PVR_EINVAL;
    if (n > PVR_TF_MAX_POINTS - *cnt) return PVR_ERANGE;
    for (i = 0; i < n; i++) {
        int ok = isfinite(v[stride * i]);
        for (c = 1; c <= ncomp; c++) ok = ok && unit(v[stride * i + c]);
        if (!ok) {
            if (bad) *bad = i;
            return PVR_EINVAL;
        }
    }
    if (n == 0) return PVR_OK;
    p = calloc((size_t)n, sizeof *p);
    if (!p) return PVR_ENOMEM;
    for (i = 0; i < n; i++) {
        p[i].x = v[stride * i];
        for (c = 0; c < ncomp; c++) p[i].v[c] = v[stride * i + 1 + c];
    }
    s = tf_insert_many(pts, cnt, cap, p, n);
    free(p);
    return s;
}

pvr_status pvr_tf_add_rgb_points(pvr_tf *tf, const double *xrgb, int n, int *bad)
{
    if (bad) *bad = -1;
    if (!tf) return PVR_EINVAL;
    return tf_add_points(&tf->rgb, &tf->nrgb, &tf->caprgb, xrgb, n, 3, bad);
}

pvr_status pvr_tf_add_alpha_points(pvr_tf *tf, const double *xa, int n, int *bad)
{
    if (bad) *bad = -1;
    if (!tf) return PVR_EINVAL;
    return tf_add_points(&tf->alpha, &tf->nalpha, &tf->capalpha, xa, n, 1, bad);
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
 * them, from x on it starts at the last (points between are unused). */
static void tf_eval_pts(const pvri_tf_point *p, int n, int ncomp, double x, double *out)
{
    int lo = 0, hi = n - 1, c;
    if (x < p[0].x) {
        for (c = 0; c < ncomp; c++) out[c] = p[0].v[c];
        return;
    }
    if (x >= p[n - 1].x) {
        for (c = 0; c < ncomp; c++) out[c] = p[n - 1].v[c];
        return;
    }
    while (hi - lo > 1) { /* p[lo].x <= x < p[hi].x */
        int mid = (lo + hi) / 2;
        if (p[mid].x <= x) lo = mid; else hi = mid;
    }
    {
        double w = p[hi].x > p[lo].x ? (x - p[lo].x) / (p[hi].x - p[lo].x) : 1.0;
        for (c = 0; c < ncomp; c++) out[c] = p[lo].v[c] + w * (p[hi].v[c] - p[lo].v[c]);
    }
}

void pvr_tf_eval(const pvr_tf *tf, double x, const double range[2], double rgba[4])
{
    double u;
    if (!rgba) return;
    if (!tf) { /* no TF: nothing is visible */
        rgba[0] = rgba[1] = rgba[2] = rgba[3] = 0.0;
        return;
    }
    u = tf_pos(tf, x, range);
    if (isnan(u)) { /* a NaN voxel is transparent (volume.h) */
        rgba[0] = rgba[1] = rgba[2] = rgba[3] = 0.0;
        return;
    }
    if (tf->nrgb) tf_eval_pts(tf->rgb, tf->nrgb, 3, u, rgba);
    else rgba[0] = rgba[1] = rgba[2] = 1.0;
    if (tf->nalpha) tf_eval_pts(tf->alpha, tf->nalpha, 1, u, rgba + 3);
    else rgba[3] = 0.0;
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
    tf_eval_pts(tf->alpha, tf->nalpha, 1, u0, &m);
    tf_eval_pts(tf->alpha, tf->nalpha, 1, u1, &a);
    if (a > m) m = a;
    for (i = 0; i < tf->nalpha; i++) /* a linear piece peaks at a point */
        if (tf->alpha[i].x > u0 && tf->alpha[i].x < u1 && tf->alpha[i].v[0] > m) m = tf->alpha[i].v[0];
    return m;
}

pvr_status pvr_tf_preset(const char *name, pvr_tf **out)
{
    pvr_tf *tf;
    pvr_status s;
    if (!name || !out) return PVR_EINVAL;
    *out = NULL;
    if (strcmp(name, "opaque") == 0) {
        /* Skin iso-surface (CT skin ~500 of 0..3926 in the embedded head):
         * a steep ramp to full opacity, so most rays end early. */
        if ((s = pvr_tf_create(1, &tf))) return s;
        s = pvr_tf_add_alpha(tf, 0.0, 0.0);
        if (!s) s = pvr_tf_add_alpha(tf, 0.10, 0.0);
        if (!s) s = pvr_tf_add_alpha(tf, 0.16, 1.0);
        if (!s) s = pvr_tf_add_alpha(tf, 1.0, 1.0);
        if (!s) s = pvr_tf_add_rgb(tf, 0.0, 0.90, 0.62, 0.50);
        if (!s) s = pvr_tf_add_rgb(tf, 0.20, 0.95, 0.75, 0.62);
        if (!s) s = pvr_tf_add_rgb(tf, 0.35, 1.00, 0.98, 0.92);
        if (!s) s = pvr_tf_add_rgb(tf, 1.0, 1.00, 1.00, 1.00);
    } else if (strcmp(name, "transparent") == 0) {
        /* Low opacity everywhere: optical depth stays well below what early
         * termination at 0.99 needs, so every ray runs to the end. */
        if ((s = pvr_tf_create(1, &tf))) return s;
        s = pvr_tf_add_alpha(tf, 0.0, 0.0);
        if (!s) s = pvr_tf_add_alpha(tf, 0.05, 0.0);
        if (!s) s = pvr_tf_add_alpha(tf, 0.12, 0.003);
        if (!s) s = pvr_tf_add_alpha(tf, 0.30, 0.010);
        if (!s) s = pvr_tf_add_alpha(tf, 1.0, 0.010);
        /* max 0.01 per voxel: even a cube's full diagonal at N = 256
         * (443 voxels) keeps -ln(1 - A) = 4.4 < ln(100), so A < 0.99 */
        if (!s) s = pvr_tf_add_rgb(tf, 0.0, 0.30, 0.45, 1.00);
        if (!s) s = pvr_tf_add_rgb(tf, 0.12, 1.00, 0.55, 0.35);
        if (!s) s = pvr_tf_add_rgb(tf, 0.30, 1.00, 1.00, 0.95);
        if (!s) s = pvr_tf_add_rgb(tf, 1.0, 1.00, 1.00, 1.00);
    } else {
        return PVR_EINVAL;
    }
    if (s) {
        pvr_tf_destroy(tf);
        return s;
    }
    *out = tf;
    return PVR_OK;
}

pvr_status pvr_tf_open(const char *spec, pvr_tf **out, pvr_err *err)
{
    if (!spec || !out) return pvr_err_set(err, PVR_EINVAL, "tf: no name");
    if (strcmp(spec, "opaque") == 0 || strcmp(spec, "transparent") == 0) return pvr_tf_preset(spec, out);
    return pvr_tf_read_paraview(spec, out, err);
}
