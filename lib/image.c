/*
 * image.c - premultiplied RGBA float images, the over operator, rects.
 * File formats are in lib/io/image_io.c.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "pvri.h"

int pvr_rect_empty(pvr_rect r) { return r.x0 >= r.x1 || r.y0 >= r.y1; }

pvr_rect pvr_rect_intersect(pvr_rect a, pvr_rect b)
{
    pvr_rect r;
    r.x0 = a.x0 > b.x0 ? a.x0 : b.x0;
    r.y0 = a.y0 > b.y0 ? a.y0 : b.y0;
    r.x1 = a.x1 < b.x1 ? a.x1 : b.x1;
    r.y1 = a.y1 < b.y1 ? a.y1 : b.y1;
    if (pvr_rect_empty(r)) r.x0 = r.y0 = r.x1 = r.y1 = 0;
    return r;
}

pvr_rect pvr_rect_union(pvr_rect a, pvr_rect b)
{
    pvr_rect r;
    if (pvr_rect_empty(a)) return b;
    if (pvr_rect_empty(b)) return a;
    r.x0 = a.x0 < b.x0 ? a.x0 : b.x0;
    r.y0 = a.y0 < b.y0 ? a.y0 : b.y0;
    r.x1 = a.x1 > b.x1 ? a.x1 : b.x1;
    r.y1 = a.y1 > b.y1 ? a.y1 : b.y1;
    return r;
}

pvr_status pvr_image_create_err(int width, int height, pvr_image **out, pvr_err *err)
{
    pvr_image *img;
    size_t n;
    if (!out) return pvr_err_set(err, PVR_EINVAL, "image: no output pointer");
    *out = NULL;
    if (width < 1 || height < 1 || width > 65536 || height > 65536)
        return pvr_err_set(err, PVR_EINVAL, "image %dx%d: sides must be 1..65536", width, height);
    if (!pvri_mul_size((size_t)width * (size_t)height, 4 * sizeof(float), &n))
        return pvr_err_set(err, PVR_EOVERFLOW, "image %dx%d: the size overflows", width, height);
    img = calloc(1, sizeof *img);
    if (!img) return pvr_err_set(err, PVR_ENOMEM, "image %dx%d: out of memory", width, height);
    img->px = calloc(1, n);
    if (!img->px) {
        free(img);
        return pvr_err_set(err, PVR_ENOMEM, "image %dx%d: out of memory for %zu bytes", width, height, n);
    }
    img->width = width;
    img->height = height;
    *out = img;
    return PVR_OK;
}

pvr_status pvr_image_create(int width, int height, pvr_image **out)
{
    return pvr_image_create_err(width, height, out, NULL);
}

void pvr_image_destroy(pvr_image *img)
{
    if (!img) return;
    if (!img->shared) free(img->px); /* a shared image's window stays until unexpose or close */
    free(img);
}

/* NULL images are harmless: 0 / NULL / empty, and setters do nothing. */
int pvr_image_width(const pvr_image *img) { return img ? img->width : 0; }
int pvr_image_height(const pvr_image *img) { return img ? img->height : 0; }
float *pvr_image_pixels(pvr_image *img) { return img ? img->px : NULL; }
const float *pvr_image_cpixels(const pvr_image *img) { return img ? img->px : NULL; }
pvr_rect pvr_image_active(const pvr_image *img)
{
    pvr_rect none = {0, 0, 0, 0};
    return img ? img->active : none;
}

void pvr_image_set_active(pvr_image *img, pvr_rect r)
{
    pvr_rect full;
    if (!img) return;
    full.x0 = full.y0 = 0;
    full.x1 = img->width;
    full.y1 = img->height;
    img->active = pvr_rect_intersect(r, full);
}

void pvr_image_clear(pvr_image *img)
{
    if (!img) return;
    memset(img->px, 0, (size_t)img->width * (size_t)img->height * 4 * sizeof(float));
    img->active.x0 = img->active.y0 = img->active.x1 = img->active.y1 = 0;
}

pvr_status pvr_image_over(pvr_image *dst, const pvr_image *src) { return pvr_image_over_err(dst, src, NULL); }

pvr_status pvr_image_over_err(pvr_image *dst, const pvr_image *src, pvr_err *err)
{
    pvr_rect r;
    int x, y;
    if (!dst || !src) return pvr_err_set(err, PVR_EINVAL, "image over: NULL %s image", !dst ? "back" : "front");
    if (dst->width != src->width || dst->height != src->height)
        return pvr_err_set(err, PVR_EINVAL, "image over: sizes differ (front %dx%d, back %dx%d)", src->width,
                           src->height, dst->width, dst->height);
    r = src->active;
    if (pvr_rect_empty(r)) return PVR_OK;
    for (y = r.y0; y < r.y1; y++) {
        float *d = dst->px + 4 * ((size_t)y * (size_t)dst->width + (size_t)r.x0);
        const float *s = src->px + 4 * ((size_t)y * (size_t)src->width + (size_t)r.x0);
        for (x = r.x0; x < r.x1; x++, d += 4, s += 4) {
            float t = 1.0f - s[3];
            d[0] = s[0] + t * d[0];
            d[1] = s[1] + t * d[1];
            d[2] = s[2] + t * d[2];
            d[3] = s[3] + t * d[3];
        }
    }
    dst->active = pvr_rect_union(dst->active, r);
    return PVR_OK;
}

double pvr_image_max_abs_diff(const pvr_image *a, const pvr_image *b)
{
    size_t n, i;
    double m = 0;
    if (!a || !b || a->width != b->width || a->height != b->height) return INFINITY;
    n = (size_t)a->width * (size_t)a->height * 4;
    for (i = 0; i < n; i++) {
        double d = fabs((double)a->px[i] - (double)b->px[i]);
        if (!(d <= m)) m = d; /* NaN propagates as the maximum */
    }
    return m;
}
