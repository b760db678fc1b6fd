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
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <cJSON.h>
#include "pvr/tf.h"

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
    double v[4], xmin = INFINITY, xmax = -INFINITY;
    const cJSON *e;
    pvr_tf *tf = NULL;
    pvr_status st;
    int nrgb, nop = 0, i, c;

    if ((st = tfj_points(rgb, "RGBPoints", &nrgb, err))) return st;
    if (op && !cJSON_IsNull(op) && (st = tfj_points(op, "Points", &nop, err))) return st;
    if ((st = pvr_tf_create(0 /* data units */, &tf)))
        return pvr_err_set(err, st, "tf json: cannot create a transfer function");

    e = rgb->child;
    for (i = 0; i < nrgb; i++) {
        for (c = 0; c < 4; c++, e = e->next) v[c] = e->valuedouble;
        for (c = 1; c < 4; c++)
            if (!(v[c] >= 0.0 && v[c] <= 1.0)) {
                st = pvr_err_set(err, PVR_EFORMAT, "tf json: RGBPoints point %d (x = %g): %c = %g is outside [0,1]",
                                 i, v[0], "rgb"[c - 1], v[c]);
                goto fail;
            }
        if ((st = pvr_tf_add_rgb(tf, v[0], v[1], v[2], v[3]))) {
            pvr_err_set(err, st, "tf json: RGBPoints point %d rejected", i);
            goto fail;
        }
        if (v[0] < xmin) xmin = v[0];
        if (v[0] > xmax) xmax = v[0];
    }
    if (op && nop > 0) {
        e = op->child;
        for (i = 0; i < nop; i++) {
            for (c = 0; c < 4; c++, e = e->next) v[c] = e->valuedouble;
            /* v[2] midpoint, v[3] sharpness: ignored (piecewise linear). */
            if (!(v[1] >= 0.0 && v[1] <= 1.0)) {
                st = pvr_err_set(err, PVR_EFORMAT, "tf json: Points point %d (x = %g): opacity %g is outside [0,1]", i,
                                 v[0], v[1]);
                goto fail;
            }
            if ((st = pvr_tf_add_alpha(tf, v[0], v[1]))) {
                pvr_err_set(err, st, "tf json: Points point %d rejected", i);
                goto fail;
            }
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
    *out = tf;
    return PVR_OK;
fail:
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
    pvr_status st;

    if (!out) return pvr_err_set(err, PVR_EINVAL, "tf json: no output pointer");
    *out = NULL;
    if (!path) return pvr_err_set(err, PVR_EINVAL, "tf json: NULL path");
    f = fopen(path, "rb");
    if (!f) {
        int e = errno;
        return pvr_err_set(err, e == ENOENT ? PVR_ENOENT : PVR_EIO, "%s: cannot open: %s", path, strerror(e));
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
