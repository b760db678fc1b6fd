/*
 * image_io.c - pvr_image_write / pvr_image_read through the OpenImageIO
 * shim (oiio_shim.h).
 *
 * Writing picks the format by extension (.png or .exr, any case):
 *   .png  8-bit RGB: premultiplied colour composited over the background,
 *         C + (1 - a) * bg, clamped to [0,1], rounded to the nearest 1/255.
 *   .exr  32-bit float RGBA, premultiplied, exactly as rendered.
 * A write is atomic: the data goes to a fresh temporary file beside the
 * target, ".<name>.tmp-XXXXXX<.ext>" (created with O_EXCL so no existing
 * file is ever reused), which is flushed to disk and rename()d over the
 * target. On any failure the temporary file is removed, so the target is
 * either the old file or the complete new one, never a partial one.
 */
#include <ctype.h>
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>
#include "pvr/image.h"
#include "oiio_shim.h"

#define IMGIO_MAX_SIDE 65536 /* as pvr_image_create */

/* Case-insensitive extension check; ext without the dot. */
static int imgio_ext_is(const char *ext, const char *want)
{
    for (; *ext && *want; ext++, want++)
        if (tolower((unsigned char)*ext) != *want) return 0;
    return *ext == '\0' && *want == '\0';
}

/* splitmix64: spreads the seed bits for the temporary name. */
static uint64_t imgio_mix(uint64_t x)
{
    x += 0x9e3779b97f4a7c15ull;
    x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
    x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
    return x ^ (x >> 31);
}

/*
 * Creates the temporary file: dir + "/." + base + ".tmp-XXXXXX" + ext.
 * Returns the open fd (>= 0) and the name in tmp, or -1 with errno set.
 */
static int imgio_mktemp(const char *path, const char *ext, char *tmp, size_t cap)
{
    static const char digits[] = "abcdefghijklmnopqrstuvwxyz0123456789";
    const char *slash = strrchr(path, '/');
    size_t dirlen = slash ? (size_t)(slash - path) + 1 : 0;
    const char *base = path + dirlen;
    size_t baselen = (size_t)(ext - base); /* base name without ".ext" */
    struct timespec ts;
    uint64_t seed;
    int attempt;

    clock_gettime(CLOCK_REALTIME, &ts);
    seed = (uint64_t)ts.tv_nsec ^ ((uint64_t)ts.tv_sec << 30) ^ ((uint64_t)getpid() << 16) ^
           (uint64_t)(uintptr_t)tmp;
    for (attempt = 0; attempt < 100; attempt++) {
        char rnd[7];
        uint64_t r = imgio_mix(seed + (uint64_t)attempt);
        int i, fd, n;
        for (i = 0; i < 6; i++, r /= 36) rnd[i] = digits[r % 36];
        rnd[6] = '\0';
        n = snprintf(tmp, cap, "%.*s.%.*s.tmp-%s%s", (int)dirlen, path, (int)baselen, base, rnd, ext);
        if (n < 0 || (size_t)n >= cap) {
            errno = ENAMETOOLONG;
            return -1;
        }
        fd = open(tmp, O_WRONLY | O_CREAT | O_EXCL, 0666); /* mode as for fopen, under the umask */
        if (fd >= 0 || errno != EEXIST) return fd;
    }
    errno = EEXIST;
    return -1;
}

pvr_status pvr_image_write(const pvr_image *img, const char *path, const float bg[3], pvr_err *err)
{
    const char *slash, *dot, *fmt;
    char tmp[4096], emsg[PVR_ERR_MAX];
    const float *px;
    void *buf = NULL;
    int w, h, is_png, fd = -1, rc;
    size_t npx, i;
    struct stat st_fd, st_path;
    pvr_status st;

    if (!img || !path || !*path) return pvr_err_set(err, PVR_EINVAL, "image write: NULL image or empty path");
    slash = strrchr(path, '/');
    dot = strrchr(slash ? slash + 1 : path, '.');
    if (!dot || dot == (slash ? slash + 1 : path))
        return pvr_err_set(err, PVR_EINVAL, "%s: no file extension; use .png or .exr", path);
    if (imgio_ext_is(dot + 1, "png")) {
        is_png = 1;
        fmt = "png";
    } else if (imgio_ext_is(dot + 1, "exr")) {
        is_png = 0;
        fmt = "openexr";
    } else {
        return pvr_err_set(err, PVR_EINVAL, "%s: unsupported image extension '%s'; use .png or .exr", path, dot);
    }
    if (bg)
        for (i = 0; i < 3; i++)
            if (!(bg[i] >= 0.0f && bg[i] <= 1.0f))
                return pvr_err_set(err, PVR_EINVAL, "image write: background component %zu is %g; must be in [0,1]",
                                   i, (double)bg[i]);

    w = pvr_image_width(img);
    h = pvr_image_height(img);
    px = pvr_image_cpixels(img);
    if (w < 1 || h < 1 || !px) return pvr_err_set(err, PVR_EINVAL, "image write: empty image");
    npx = (size_t)w * (size_t)h; /* <= 2^32: both sides are <= 65536 */

    /* The folder must exist; say so plainly rather than via a temp name. */
    if (slash) {
        size_t dl = (size_t)(slash - path);
        struct stat sd;
        if (dl == 0) dl = 1; /* "/x.png" */
        if (dl >= sizeof tmp) return pvr_err_set(err, PVR_EINVAL, "%s: path too long", path);
        memcpy(tmp, path, dl);
        tmp[dl] = '\0';
        if (stat(tmp, &sd) != 0) {
            int e = errno;
            return pvr_err_set(err, e == ENOENT || e == ENOTDIR ? PVR_ENOENT : PVR_EIO,
                               "%s: cannot write: folder '%s': %s", path, tmp, strerror(e));
        }
        if (!S_ISDIR(sd.st_mode))
            return pvr_err_set(err, PVR_ENOENT, "%s: cannot write: '%s' is not a folder", path, tmp);
    }

    /* Convert. */
    if (is_png) {
        unsigned char *o = malloc(npx * 3);
        float b[3] = {0.0f, 0.0f, 0.0f};
        if (!o) return pvr_err_set(err, PVR_ENOMEM, "%s: out of memory", path);
        if (bg) memcpy(b, bg, sizeof b);
        for (i = 0; i < npx; i++) {
            const float *p = px + 4 * i;
            float a = p[3];
            int c;
            if (!(a >= 0.0f)) a = 0.0f; /* NaN or negative */
            if (a > 1.0f) a = 1.0f;
            for (c = 0; c < 3; c++) {
                float v = p[c] + (1.0f - a) * b[c];
                if (!(v >= 0.0f)) v = 0.0f; /* NaN too */
                if (v > 1.0f) v = 1.0f;
                o[3 * i + (size_t)c] = (unsigned char)floorf(v * 255.0f + 0.5f);
            }
        }
        buf = o;
    }

    fd = imgio_mktemp(path, dot, tmp, sizeof tmp);
    if (fd < 0) {
        int e = errno;
        free(buf);
        return pvr_err_set(err, e == ENOENT ? PVR_ENOENT : PVR_EIO, "%s: cannot create a temporary file: %s", path,
                           strerror(e));
    }
    rc = pvri_oiio_write(tmp, fmt, w, h, is_png ? 3 : 4, is_png ? PVRI_OIIO_U8 : PVRI_OIIO_F32, is_png ? buf : px,
                         emsg, sizeof emsg);
    free(buf);
    buf = NULL;
    if (rc != 0) {
        st = pvr_err_set(err, PVR_EIO, "%s: cannot write image: %s", path, emsg);
        goto fail;
    }
    /* The name must still be our file (nobody swapped it meanwhile). */
    if (fstat(fd, &st_fd) != 0 || stat(tmp, &st_path) != 0 || st_fd.st_dev != st_path.st_dev ||
        st_fd.st_ino != st_path.st_ino || st_path.st_size == 0) {
        st = pvr_err_set(err, PVR_EIO, "%s: temporary file '%s' changed during the write", path, tmp);
        goto fail;
    }
    if (fsync(fd) != 0) {
        st = pvr_err_set(err, PVR_EIO, "%s: cannot flush '%s': %s", path, tmp, strerror(errno));
        goto fail;
    }
    if (close(fd) != 0) {
        fd = -1;
        st = pvr_err_set(err, PVR_EIO, "%s: cannot close '%s': %s", path, tmp, strerror(errno));
        goto fail;
    }
    fd = -1;
    if (rename(tmp, path) != 0) {
        st = pvr_err_set(err, PVR_EIO, "%s: cannot replace the file: %s", path, strerror(errno));
        goto fail;
    }
    return PVR_OK;
fail:
    if (fd >= 0) close(fd);
    unlink(tmp);
    return st;
}

pvr_status pvr_image_read(const char *path, pvr_image **out, pvr_err *err)
{
    char emsg[PVR_ERR_MAX];
    float *px = NULL, *dst;
    int w = 0, h = 0, x, y;
    pvr_image *img = NULL;
    pvr_rect r;
    struct stat sb;
    pvr_status st;

    if (!out) return pvr_err_set(err, PVR_EINVAL, "image read: no output pointer");
    *out = NULL;
    if (!path || !*path) return pvr_err_set(err, PVR_EINVAL, "image read: empty path");
    if (stat(path, &sb) != 0) {
        int e = errno;
        return pvr_err_set(err, e == ENOENT || e == ENOTDIR ? PVR_ENOENT : PVR_EIO, "%s: %s", path, strerror(e));
    }
    if (!S_ISREG(sb.st_mode)) return pvr_err_set(err, PVR_EIO, "%s: not a regular file", path);
    if (pvri_oiio_read_rgba(path, IMGIO_MAX_SIDE, &w, &h, &px, emsg, sizeof emsg) != 0)
        return pvr_err_set(err, PVR_EFORMAT, "%s: cannot read image: %s", path, emsg);
    if ((st = pvr_image_create(w, h, &img))) {
        free(px);
        return pvr_err_set(err, st, "%s: cannot create a %d x %d image", path, w, h);
    }
    dst = pvr_image_pixels(img);
    memcpy(dst, px, (size_t)w * (size_t)h * 4 * sizeof(float));
    free(px);
    /* Active rectangle: the bounding box of the non-zero pixels. */
    r.x0 = w;
    r.y0 = h;
    r.x1 = 0;
    r.y1 = 0;
    for (y = 0; y < h; y++)
        for (x = 0; x < w; x++) {
            const float *p = dst + 4 * ((size_t)y * (size_t)w + (size_t)x);
            if (p[0] != 0.0f || p[1] != 0.0f || p[2] != 0.0f || p[3] != 0.0f) {
                if (x < r.x0) r.x0 = x;
                if (y < r.y0) r.y0 = y;
                if (x + 1 > r.x1) r.x1 = x + 1;
                if (y + 1 > r.y1) r.y1 = y + 1;
            }
        }
    if (r.x1 <= r.x0 || r.y1 <= r.y0) r.x0 = r.y0 = r.x1 = r.y1 = 0;
    pvr_image_set_active(img, r);
    *out = img;
    return PVR_OK;
}
