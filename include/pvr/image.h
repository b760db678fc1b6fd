/*
 * pvr/image.h - RGBA float32 premultiplied images with an active rectangle.
 *
 * Pixels are stored row-major, y = 0 the top row, 4 floats each (r,g,b,a),
 * colour premultiplied by alpha. The active rectangle [x0,x1) x [y0,y1)
 * bounds every pixel that may be non-zero; pixels outside it are zero.
 * An empty rectangle (x0 >= x1 or y0 >= y1) means a fully transparent image.
 *
 * Ownership: create/destroy; destroy(NULL) is harmless. pvr_image_pixels
 * returns storage owned by the image. An image made by
 * pvr_image_create_shared (composite.h) lives in a transport window that
 * its destroy leaves exposed (see there).
 * Thread safety: distinct pixels may be written from distinct threads.
 */
#ifndef PVR_IMAGE_H
#define PVR_IMAGE_H

#include <stddef.h>
#include "status.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct pvr_rect {
    int x0, y0, x1, y1; /* half-open */
} pvr_rect;

typedef struct pvr_image pvr_image;

/* PVR_EINVAL unless 1 <= width, height <= 65536. */
pvr_status pvr_image_create(int width, int height, pvr_image **out);
/* The same, with the reason in err (may be NULL): "image 0x5: sides must
 * be 1..65536", or which size ran out of memory. */
pvr_status pvr_image_create_err(int width, int height, pvr_image **out, pvr_err *err);
void pvr_image_destroy(pvr_image *img);
int pvr_image_width(const pvr_image *img);
int pvr_image_height(const pvr_image *img);
float *pvr_image_pixels(pvr_image *img);
const float *pvr_image_cpixels(const pvr_image *img);
pvr_rect pvr_image_active(const pvr_image *img);
void pvr_image_set_active(pvr_image *img, pvr_rect r);
/* Zeroes every pixel and empties the active rectangle. */
void pvr_image_clear(pvr_image *img);
/* dst = src over dst (front-to-back: src is in front), per pixel, over the
 * union of active rectangles. Sizes must match (PVR_EINVAL). */
pvr_status pvr_image_over(pvr_image *dst_back, const pvr_image *src_front);
/* The same, with the reason in err (may be NULL): both sizes when they differ. */
pvr_status pvr_image_over_err(pvr_image *dst_back, const pvr_image *src_front, pvr_err *err);
/* Largest absolute difference over all channels and pixels. */
double pvr_image_max_abs_diff(const pvr_image *a, const pvr_image *b);

/* Rect helpers. */
int pvr_rect_empty(pvr_rect r);
pvr_rect pvr_rect_intersect(pvr_rect a, pvr_rect b);
pvr_rect pvr_rect_union(pvr_rect a, pvr_rect b);

/* --- files (lib/io, through OpenImageIO) -------------------------------- */

/* Writes by the file's extension (any case): .png as 8-bit RGB, the image
 * composited over the background colour bg (NULL = black); .jpg/.jpeg the
 * same as JPEG (quality 90); .gif the same as a one-frame GIF (256
 * colours); .exr as float RGBA, premultiplied, as rendered (bg unused: see
 * pvr_image_background). Atomic: encoded in memory, written to an
 * unnamed temporary file in the same folder (a named one where the file
 * system lacks O_TMPFILE), every write checked, fsync'd, read back, then
 * renamed over the target, which keeps its permissions. A failed write
 * (ENOSPC, EFBIG, ...) leaves the old file as it was and no other file. */
pvr_status pvr_image_write(const pvr_image *img, const char *path, const float bg[3], pvr_err *err);

typedef struct pvr_write_opts {
    const float *background; /* 8-bit outputs without alpha: over this colour (NULL = black) */
    int alpha;               /* .png only: 8-bit RGBA with straight (unassociated) alpha, colour
                                divided by alpha, no background (PVR_EINVAL for other formats) */
    int quality;             /* JPEG quality 1..100, 0 = 90 */
} pvr_write_opts;
/* pvr_image_write with options (o may be NULL: the defaults). */
pvr_status pvr_image_write_opts(const pvr_image *img, const char *path, const pvr_write_opts *o, pvr_err *err);
/* Encodes into memory as format "png", "jpeg" (or "jpg") or "gif", as the
 * writer would: *bytes is malloc'd (free() it), *len its size. */
pvr_status pvr_image_encode(const pvr_image *img, const char *format, const pvr_write_opts *o,
                            unsigned char **bytes, size_t *len, pvr_err *err);
/* Composites the image over an opaque colour in memory: colour += (1 - a)
 * bg, alpha = 1, the active rectangle the whole image; so every output
 * (EXR too) shows the background. */
void pvr_image_background(pvr_image *img, const float bg[3]);

/* An animated GIF (OpenImageIO's writer: 256 colours a frame, looping
 * forever), written atomically like pvr_image_write. create checks the
 * path (.gif) and fps (1..100); add copies a frame as 8-bit RGB over bg
 * (NULL = black; every frame the first one's size, at most 10000); write
 * encodes and writes them all. */
typedef struct pvr_anim pvr_anim;
pvr_status pvr_anim_create(const char *path, int fps, pvr_anim **out, pvr_err *err);
pvr_status pvr_anim_add(pvr_anim *a, const pvr_image *img, const float bg[3], pvr_err *err);
pvr_status pvr_anim_write(pvr_anim *a, pvr_err *err);
void pvr_anim_destroy(pvr_anim *a);

/* Reads a PNG/EXR/JPEG/GIF (first frame) back (tests, tools) as premultiplied RGBA float. */
pvr_status pvr_image_read(const char *path, pvr_image **out, pvr_err *err);

#ifdef __cplusplus
}
#endif
#endif
