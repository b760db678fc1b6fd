/*
 * tf_json.c - ParaView transfer-function JSON (exported presets) via cJSON.
 *
 * Accepted: one object, or an array whose first object with "RGBPoints" is
 * used (other elements are ignored). "RGBPoints" is [x, r, g, b, ...] in
 * data units; the optional "Points" is ParaView's opacity function
 * [x, alpha, midpoint, sharpness, ...]. pvr's transfer functions are
 * piecewise linear, so midpoint and sharpness are read (they must be
 * numbers) but ignored: ParaView's default midpoint 0.5 / sharpness 0 is
 * exactly linear, other values bend the curve between points and are
 * approximated by the straight segment. Without "Points" the opacity is a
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

static pvr_status tfj_build(const cJSON *obj, pvr_tf **out, pvr_err *err)
{
    const cJSON *rgb = cJSON_GetObjectItemCaseSensitive(obj, "RGBPoints");
    const cJSON *op = cJSON_GetObjectItemCaseSensitive(obj, "Points");
    double xmin = INFINITY, xmax = -INFINITY, *v = NULL, *a = NULL;
    const cJSON *e;
    pvr_tf *tf = NULL;
    pvr_status st;
    int nrgb, nop = 0, i, c, bad;

    if ((st = tfj_points(rgb, "RGBPoints", &nrgb, err))) return st;
    if (op && !cJSON_IsNull(op) && (st = tfj_points(op, "Points", &nop, err))) return st;
    if ((st = pvr_tf_create(0 /* data units */, &tf)))
        return pvr_err_set(err, st, "tf json: cannot create a transfer function");
    v = malloc((size_t)nrgb * 4 * sizeof *v);
    a = malloc((size_t)(nop > 2 ? nop : 2) * 2 * sizeof *a);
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
    if ((st = pvr_tf_add_rgb_points(tf, v, nrgb, &bad))) {
        pvr_err_set(err, st, "tf json: RGBPoints point %d rejected", bad);
        goto fail;
    }
    if (op && nop > 0) {
        /* x, alpha, midpoint, sharpness: the last two ignored (linear). */
        for (i = 0, e = op->child; i < nop; i++) {
            a[2 * i] = e->valuedouble;
            a[2 * i + 1] = e->next->valuedouble;
            for (c = 0; c < 4; c++) e = e->next;
            if (!(a[2 * i + 1] >= 0.0 && a[2 * i + 1] <= 1.0)) {
                st = pvr_err_set(err, PVR_EFORMAT, "tf json: Points point %d (x = %g): opacity %g is outside [0,1]", i,
                                 a[2 * i], a[2 * i + 1]);
                goto fail;
            }
        }
        if ((st = pvr_tf_add_alpha_points(tf, a, nop, &bad))) {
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
    *out = tf;
    return PVR_OK;
fail:
    free(v);
    free(a);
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
