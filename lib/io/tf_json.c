/*
 * tf_json.c - ParaView transfer-function JSON (exported presets) via cJSON.
 *
 * Accepted: one object, or an array whose first object with "RGBPoints" is
 * used (other elements are ignored). "RGBPoints" is [x, r, g, b, ...] in
 * data units; the optional "Points" is ParaView's opacity function
 * [x, alpha, midpoint, sharpness, ...]; "ColorSpace" names the space the
 * colours are interpolated in (RGB, Lab, Diverging, HSV; default RGB).
 * pvr's transfer functions are piecewise linear, so a curve ParaView bends
 * (a colour segment in Lab, Diverging or HSV; an opacity segment whose
 * midpoint is not 0.5 or whose sharpness is not 0) is resampled into
 * linear pieces, adaptively, until they are within 1/2000 of the exact
 * curve (pvr_color_interp, pvr_opacity_interp: VTK's formulas); sharpness
 * 1 is an exact step at the midpoint. Without "Points" the opacity is a
 * linear ramp 0..1 over the RGBPoints x range (a single colour point, or a
 * zero-width range, gives a constant opacity of 1).
 *
 * The TF is created with data-unit positions (pvr_tf_create(0, ...)).
 * Points may come in any order: each curve is added in one bulk call
 * (sorted in O(n log n), equal x in file order). A curve longer than
 * PVR_TF_MAX_POINTS (what a frame can carry to the other ranks) is refused
 * before anything is built.
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cJSON.h>
#include "pvr/tf.h"
#include "io.h"

/* Limit on the file read by pvr_tf_read_paraview (presets are kilobytes). */
#define TFJ_MAX_FILE ((size_t)64 << 20)

/* Validates a flat numeric array of groups of 4; returns the group count. */
static pvr_status tfj_points(const cJSON *arr, const char *name, int *count, pvr_err *err)
{
    const cJSON *e;
    int n, i = 0;
    if (!cJSON_IsArray(arr)) return pvr_err_set(err, PVR_EFORMAT, "tf json: \"%s\" is not an array", name);
    n = cJSON_GetArraySize(arr);
    if (n < 4) return pvr_err_set(err, PVR_EFORMAT, "tf json: \"%s\" has %d values; need at least one point (4 values)", name, n);
    if (n % 4)
        return pvr_err_set(err, PVR_EFORMAT, "tf json: \"%s\" has %d values; not a multiple of 4", name, n);
    if (n / 4 > PVR_TF_MAX_POINTS)
        return pvr_err_set(err, PVR_ERANGE, "tf json: \"%s\" has %d points; at most %d (PVR_TF_MAX_POINTS) are allowed",
                           name, n / 4, PVR_TF_MAX_POINTS);
    cJSON_ArrayForEach(e, arr) {
        if (!cJSON_IsNumber(e))
            return pvr_err_set(err, PVR_EFORMAT, "tf json: \"%s\"[%d] is not a number", name, i);
        if (!isfinite(e->valuedouble))
            return pvr_err_set(err, PVR_EFORMAT, "tf json: \"%s\"[%d] is not finite", name, i);
        i++;
    }
    *count = n / 4;
    return PVR_OK;
}

/* A growable list of points (ncomp values after x). */
typedef struct tfj_list {
    double *v;
    int n, cap, stride;
} tfj_list;

static int tfj_push(tfj_list *l, const double *pt)
{
    if (l->n >= PVR_TF_MAX_POINTS) return -1;
    if (l->n == l->cap) {
        int nc = l->cap ? 2 * l->cap : 64;
        double *nv = realloc(l->v, (size_t)nc * (size_t)l->stride * sizeof *nv);
        if (!nv) return -1;
        l->v = nv;
        l->cap = nc;
    }
    memcpy(l->v + (size_t)l->n * (size_t)l->stride, pt, (size_t)l->stride * sizeof *pt);
    l->n++;
    return 0;
}

/* Stable sort of groups of `stride` doubles by their first value. */
typedef struct tfj_key {
    double x;
    int i;
} tfj_key;

static int tfj_key_cmp(const void *a_, const void *b_)
{
    const tfj_key *a = a_, *b = b_;
    if (a->x < b->x) return -1;
    if (a->x > b->x) return 1;
    return (a->i > b->i) - (a->i < b->i);
}

static int tfj_sort(double *v, int n, int stride)
{
    tfj_key *k = malloc((size_t)n * sizeof *k);
    double *c = malloc((size_t)n * (size_t)stride * sizeof *c);
    int i;
    if (!k || !c) {
        free(k);
        free(c);
        return -1;
    }
    for (i = 0; i < n; i++) {
        k[i].x = v[(size_t)i * (size_t)stride];
        k[i].i = i;
    }
    qsort(k, (size_t)n, sizeof *k, tfj_key_cmp);
    for (i = 0; i < n; i++)
        memcpy(c + (size_t)i * (size_t)stride, v + (size_t)k[i].i * (size_t)stride, (size_t)stride * sizeof *c);
    memcpy(v, c, (size_t)n * (size_t)stride * sizeof *c);
    free(k);
    free(c);
    return 0;
}

/* One segment of a curve, exact at s, for the adaptive resampling. */
typedef struct tfj_seg {
    int rgb;                 /* 1: colour (cs, c0, c1); 0: opacity (y0, y1, mid, sharp) */
    pvr_color_space cs;
    const double *c0, *c1;
    double y0, y1, mid, sharp;
} tfj_seg;

static void tfj_seg_eval(const tfj_seg *g, double s, double out[3])
{
    if (g->rgb) pvr_color_interp(g->cs, s, g->c0, g->c1, out);
    else out[0] = pvr_opacity_interp(s, g->y0, g->y1, g->mid, g->sharp);
}

/* Adds points inside (s0, s1] of a segment from x0 to x1 until the linear
 * pieces are within tol of the curve (checked at a quarter, half and three
 * quarters of each piece), at most 2^depth pieces. */
static int tfj_refine(const tfj_seg *g, double x0, double x1, double s0, double s1, const double v0[3],
                      const double v1[3], double tol, int depth, tfj_list *l)
{
    double q[3][3], m[3], pt[4];
    int k, c, nc = g->rgb ? 3 : 1, split = 0;
    for (k = 0; k < 3; k++) {
        double f = 0.25 * (k + 1), sk = s0 + f * (s1 - s0);
        tfj_seg_eval(g, sk, q[k]);
        for (c = 0; c < nc; c++)
            if (fabs(q[k][c] - (v0[c] + f * (v1[c] - v0[c]))) > tol) split = 1;
    }
    if (split && depth > 0) {
        for (c = 0; c < nc; c++) m[c] = q[1][c];
        if (tfj_refine(g, x0, x1, s0, 0.5 * (s0 + s1), v0, m, tol, depth - 1, l)) return -1;
        return tfj_refine(g, x0, x1, 0.5 * (s0 + s1), s1, m, v1, tol, depth - 1, l);
    }
    pt[0] = x0 + s1 * (x1 - x0);
    for (c = 0; c < nc; c++) pt[1 + c] = v1[c];
    return tfj_push(l, pt);
}

/* Resamples sorted points into linear pieces within tol. rgb: groups of
 * x,r,g,b in colour space cs; else x,a,mid,sharp. Steps (equal x) and
 * linear segments are kept as they are. */
static int tfj_resample(const double *p, int n, int rgb, pvr_color_space cs, double tol, tfj_list *l)
{
    double pt[4];
    int i, c;
    for (i = 0; i < n; i++) {
        const double *a = p + 4 * i, *b = a + 4;
        if (i == 0) {
            pt[0] = a[0];
            for (c = 0; c < 3; c++) pt[1 + c] = a[1 + c];
            if (tfj_push(l, pt)) return -1;
        }
        if (i == n - 1) break;
        if (!(b[0] > a[0]) || (rgb && cs == PVR_COLOR_RGB) || (!rgb && a[3] < 0.01 && a[2] == 0.5)) {
            pt[0] = b[0];
            for (c = 0; c < 3; c++) pt[1 + c] = b[1 + c];
            if (!rgb) pt[2] = pt[3] = 0;
            if (tfj_push(l, pt)) return -1;
            continue;
        }
        if (!rgb && a[3] > 0.99) { /* sharpness 1: a step at the midpoint */
            double m = a[2] < 0.00001 ? 0.00001 : a[2] > 0.99999 ? 0.99999 : a[2];
            pt[0] = a[0] + m * (b[0] - a[0]);
            pt[1] = a[1];
            pt[2] = pt[3] = 0;
            if (tfj_push(l, pt)) return -1;
            pt[1] = b[1];
            if (tfj_push(l, pt)) return -1;
            pt[0] = b[0];
            if (tfj_push(l, pt)) return -1;
            continue;
        }
        {
            tfj_seg g;
            double v0[3], v1[3];
            memset(&g, 0, sizeof g);
            g.rgb = rgb;
            g.cs = cs;
            g.c0 = a + 1;
            g.c1 = b + 1;
            g.y0 = a[1];
            g.y1 = b[1];
            g.mid = a[2];
            g.sharp = a[3];
            for (c = 0; c < 3; c++) { /* the ends exactly as given */
                v0[c] = rgb ? a[1 + c] : a[1];
                v1[c] = rgb ? b[1 + c] : b[1];
            }
            if (tfj_refine(&g, a[0], b[0], 0.0, 1.0, v0, v1, tol, 12, l)) return -1;
        }
    }
    return 0;
}

/* Resampling within 1/2000, coarser (x4 each time) if the points would
 * not fit in PVR_TF_MAX_POINTS. Returns the list (ncomp + 1 a point). */
static pvr_status tfj_curve(const double *p, int n, int rgb, pvr_color_space cs, tfj_list *out, pvr_err *err)
{
    double tol;
    for (tol = 0.0005; tol < 1.0; tol *= 4) {
        tfj_list l;
        memset(&l, 0, sizeof l);
        l.stride = 4;
        if (tfj_resample(p, n, rgb, cs, tol, &l) == 0) {
            *out = l;
            return PVR_OK;
        }
        free(l.v);
        if (n + 3 * n > PVR_TF_MAX_POINTS && tol > 0.1) break;
    }
    return pvr_err_set(err, PVR_ERANGE, "tf json: the %s curve does not fit in %d points", rgb ? "colour" : "opacity",
                       PVR_TF_MAX_POINTS);
}

static pvr_status tfj_build(const cJSON *obj, pvr_tf **out, pvr_err *err)
{
    const cJSON *rgb = cJSON_GetObjectItemCaseSensitive(obj, "RGBPoints");
    const cJSON *op = cJSON_GetObjectItemCaseSensitive(obj, "Points");
    const cJSON *csj = cJSON_GetObjectItemCaseSensitive(obj, "ColorSpace");
    double xmin = INFINITY, xmax = -INFINITY, *v = NULL, *a = NULL, *flat = NULL;
    pvr_color_space cs = PVR_COLOR_RGB;
    tfj_list lr, la;
    const cJSON *e;
    pvr_tf *tf = NULL;
    pvr_status st;
    int nrgb, nop = 0, i, c, bad;

    memset(&lr, 0, sizeof lr);
    memset(&la, 0, sizeof la);
    if ((st = tfj_points(rgb, "RGBPoints", &nrgb, err))) return st;
    if (op && !cJSON_IsNull(op) && (st = tfj_points(op, "Points", &nop, err))) return st;
    if (csj && !cJSON_IsNull(csj)) {
        if (!cJSON_IsString(csj) || !csj->valuestring)
            return pvr_err_set(err, PVR_EFORMAT, "tf json: \"ColorSpace\" is not a string");
        if (pvr_color_space_parse(csj->valuestring, &cs)) {
            char shown[40];
            size_t k;
            /* the file's text, shown printable and short */
            for (k = 0; k + 1 < sizeof shown && csj->valuestring[k]; k++)
                shown[k] = csj->valuestring[k] >= 32 && csj->valuestring[k] < 127 ? csj->valuestring[k] : '?';
            shown[k] = '\0';
            return pvr_err_set(err, PVR_EFORMAT,
                               "tf json: \"ColorSpace\" \"%s\" is not supported; use RGB, Lab, Diverging or HSV", shown);
        }
    }
    if ((st = pvr_tf_create(0 /* data units */, &tf)))
        return pvr_err_set(err, st, "tf json: cannot create a transfer function");
    v = malloc((size_t)nrgb * 4 * sizeof *v);
    a = malloc((size_t)(nop > 2 ? nop : 2) * 4 * sizeof *a);
    if (!v || !a) {
        st = pvr_err_set(err, PVR_ENOMEM, "tf json: out of memory");
        goto fail;
    }
    /* RGBPoints is already x,r,g,b quadruples. */
    for (i = 0, e = rgb->child; i < 4 * nrgb; i++, e = e->next) v[i] = e->valuedouble;
    for (i = 0; i < nrgb; i++) {
        for (c = 1; c < 4; c++)
            if (!(v[4 * i + c] >= 0.0 && v[4 * i + c] <= 1.0)) {
                st = pvr_err_set(err, PVR_EFORMAT, "tf json: RGBPoints point %d (x = %g): %c = %g is outside [0,1]",
                                 i, v[4 * i], "rgb"[c - 1], v[4 * i + c]);
                goto fail;
            }
        if (v[4 * i] < xmin) xmin = v[4 * i];
        if (v[4 * i] > xmax) xmax = v[4 * i];
    }
    if (op && nop > 0) {
        /* x, alpha, midpoint, sharpness */
        for (i = 0, e = op->child; i < 4 * nop; i++, e = e->next) a[i] = e->valuedouble;
        for (i = 0; i < nop; i++) {
            if (!(a[4 * i + 1] >= 0.0 && a[4 * i + 1] <= 1.0)) {
                st = pvr_err_set(err, PVR_EFORMAT, "tf json: Points point %d (x = %g): opacity %g is outside [0,1]", i,
                                 a[4 * i], a[4 * i + 1]);
                goto fail;
            }
            if (!(a[4 * i + 2] >= 0.0 && a[4 * i + 2] <= 1.0) || !(a[4 * i + 3] >= 0.0 && a[4 * i + 3] <= 1.0)) {
                st = pvr_err_set(err, PVR_EFORMAT,
                                 "tf json: Points point %d (x = %g): midpoint %g and sharpness %g must be in [0,1]", i,
                                 a[4 * i], a[4 * i + 2], a[4 * i + 3]);
                goto fail;
            }
        }
    }
    if (tfj_sort(v, nrgb, 4) || (nop > 0 && tfj_sort(a, nop, 4))) {
        st = pvr_err_set(err, PVR_ENOMEM, "tf json: out of memory");
        goto fail;
    }
    if ((st = tfj_curve(v, nrgb, 1, cs, &lr, err))) goto fail;
    if ((st = pvr_tf_add_rgb_points(tf, lr.v, lr.n, &bad))) {
        pvr_err_set(err, st, "tf json: RGBPoints point %d rejected", bad);
        goto fail;
    }
    if (op && nop > 0) {
        if ((st = tfj_curve(a, nop, 0, cs, &la, err))) goto fail;
        if (!(flat = malloc((size_t)la.n * 2 * sizeof *flat))) {
            st = pvr_err_set(err, PVR_ENOMEM, "tf json: out of memory");
            goto fail;
        }
        for (i = 0; i < la.n; i++) {
            flat[2 * i] = la.v[4 * i];
            flat[2 * i + 1] = la.v[4 * i + 1];
        }
        if ((st = pvr_tf_add_alpha_points(tf, flat, la.n, &bad))) {
            pvr_err_set(err, st, "tf json: Points point %d rejected", bad);
            goto fail;
        }
    } else if (xmax > xmin) {
        if ((st = pvr_tf_add_alpha(tf, xmin, 0.0)) || (st = pvr_tf_add_alpha(tf, xmax, 1.0))) {
            pvr_err_set(err, st, "tf json: cannot add the default opacity ramp");
            goto fail;
        }
    } else if ((st = pvr_tf_add_alpha(tf, xmin, 1.0))) {
        pvr_err_set(err, st, "tf json: cannot add the default opacity");
        goto fail;
    }
    free(v);
    free(a);
    free(flat);
    free(lr.v);
    free(la.v);
    *out = tf;
    return PVR_OK;
fail:
    free(v);
    free(a);
    free(flat);
    free(lr.v);
    free(la.v);
    pvr_tf_destroy(tf);
    return st;
}

pvr_status pvr_tf_parse_paraview(const char *json, size_t len, pvr_tf **out, pvr_err *err)
{
    const char *end = NULL;
    const cJSON *obj = NULL, *e;
    cJSON *root;
    pvr_status st;

    if (!out) return pvr_err_set(err, PVR_EINVAL, "tf json: no output pointer");
    *out = NULL;
    if (!json) return pvr_err_set(err, PVR_EINVAL, "tf json: NULL text");
    if (len == 0) return pvr_err_set(err, PVR_EFORMAT, "tf json: empty input");
    /* cJSON stores the error position in a global too; we use only the
     * per-call end pointer. */
    root = cJSON_ParseWithLengthOpts(json, len, &end, 0);
    if (!root) {
        size_t off = end && end >= json && end <= json + len ? (size_t)(end - json) : 0;
        return pvr_err_set(err, PVR_EFORMAT, "tf json: not valid JSON (error near byte offset %zu)", off);
    }
    if (end && end >= json && end <= json + len) {
        /* cJSON stops after the first value; only blanks may follow. */
        const char *q = end;
        while (q < json + len && (*q == ' ' || *q == '\t' || *q == '\n' || *q == '\r')) q++;
        if (q < json + len && *q != '\0') {
            cJSON_Delete(root);
            return pvr_err_set(err, PVR_EFORMAT, "tf json: not valid JSON (unexpected text at byte offset %zu)",
                               (size_t)(q - json));
        }
    }
    if (cJSON_IsObject(root)) {
        if (cJSON_GetObjectItemCaseSensitive(root, "RGBPoints")) obj = root;
    } else if (cJSON_IsArray(root)) {
        cJSON_ArrayForEach(e, root) {
            if (cJSON_IsObject(e) && cJSON_GetObjectItemCaseSensitive(e, "RGBPoints")) {
                obj = e;
                break;
            }
        }
    } else {
        cJSON_Delete(root);
        return pvr_err_set(err, PVR_EFORMAT, "tf json: top level is neither an object nor an array");
    }
    if (!obj) {
        cJSON_Delete(root);
        return pvr_err_set(err, PVR_EFORMAT, "tf json: no object with \"RGBPoints\"");
    }
    st = tfj_build(obj, out, err);
    cJSON_Delete(root);
    return st;
}

pvr_status pvr_tf_read_paraview(const char *path, pvr_tf **out, pvr_err *err)
{
    FILE *f;
    char *buf = NULL;
    size_t len = 0, cap = 0;
    struct stat sb;
    pvr_status st;

    if (!out) return pvr_err_set(err, PVR_EINVAL, "tf json: no output pointer");
    *out = NULL;
    if (!path) return pvr_err_set(err, PVR_EINVAL, "tf json: NULL path");
    /* A FIFO or a device would block or never end: regular files only. */
    if ((st = pvri_io_open_regular(path, path, &f, &sb, err))) return st;
    if ((unsigned long long)sb.st_size > (unsigned long long)TFJ_MAX_FILE) {
        st = pvr_err_set(err, PVR_EFORMAT, "%s: %llu bytes, larger than %zu; not a transfer function", path,
                         (unsigned long long)sb.st_size, TFJ_MAX_FILE);
        goto done;
    }
    for (;;) {
        size_t n;
        if (len == cap) {
            char *nb;
            if (cap >= TFJ_MAX_FILE) {
                st = pvr_err_set(err, PVR_EFORMAT, "%s: larger than %zu bytes; not a transfer function", path,
                                 TFJ_MAX_FILE);
                goto done;
            }
            cap = cap ? 2 * cap : 4096;
            nb = realloc(buf, cap);
            if (!nb) {
                st = pvr_err_set(err, PVR_ENOMEM, "%s: out of memory", path);
                goto done;
            }
            buf = nb;
        }
        n = fread(buf + len, 1, cap - len, f);
        len += n;
        if (n == 0) {
            if (ferror(f)) {
                st = pvr_err_set(err, PVR_EIO, "%s: read error", path);
                goto done;
            }
            break;
        }
    }
    st = pvr_tf_parse_paraview(buf ? buf : "", len, out, err);
    if (st) {
        /* Prefix the path to the parser's message. */
        pvr_err tmp;
        if (err) {
            memcpy(&tmp, err, sizeof tmp);
            pvr_err_set(err, st, "%s: %s", path, tmp.msg);
        }
    }
done:
    fclose(f);
    free(buf);
    return st;
}
