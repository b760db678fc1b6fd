/*
 * image_io.c - pvr_image_write / pvr_image_read through the OpenImageIO
 * shim (oiio_shim.h).
 *
 * Writing picks the format by extension (.png or .exr, any case):
 *   .png  8-bit RGB: premultiplied colour composited over the background,
 *         C + (1 - a) * bg, clamped to [0,1], rounded to the nearest 1/255.
 *   .exr  32-bit float RGBA, premultiplied, exactly as rendered.
 * A write is atomic and checked end to end:
 *   1. the file is encoded in memory (OIIO's IOVecOutput), so no library
 *      writer can swallow a failed flush (OIIO's PNG writer does);
 *   2. the bytes go into an unnamed O_TMPFILE in the target's folder (a
 *      process killed now leaves nothing; where the file system cannot do
 *      O_TMPFILE, a short named ".pvr-XXXXXXXX.tmp" created with O_EXCL),
 *      which first takes the permissions (and, as root, the owner) of the
 *      file it replaces;
 *   3. every write(2) is checked (ENOSPC, EDQUOT, EFBIG are named), the
 *      file is fsync'd and read back against the buffer;
 *   4. only then is it linked under a temporary name and rename()d over
 *      the target, and the folder fsync'd.
 * On any failure the temporary file is removed, so the target is either
 * the old file or the complete new one, never a partial one. Paths of
 * PATH_MAX or more and names over NAME_MAX are refused, never truncated.
 * SIGXFSZ: with `ulimit -f` a write past the limit raises it, which kills
 * the process unless it is ignored; pvr-render ignores it (EFBIG then).
 */
#define _GNU_SOURCE /* O_TMPFILE, linkat, AT_SYMLINK_FOLLOW */
#include <ctype.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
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

/* A fresh temporary name in folder dir (dirlen bytes of it, "" = cwd):
 * dir + ".pvr-XXXXXXXX.tmp". Short whatever the target's name is, so any
 * legal target name (up to NAME_MAX) can be written. */
static int imgio_tmpname(const char *dir, size_t dirlen, uint64_t r, char *tmp, size_t cap)
{
    static const char digits[] = "abcdefghijklmnopqrstuvwxyz0123456789";
    char rnd[9];
    int i, n;
    for (i = 0; i < 8; i++, r /= 36) rnd[i] = digits[r % 36];
    rnd[8] = '\0';
    n = snprintf(tmp, cap, "%.*s.pvr-%s.tmp", (int)dirlen, dir, rnd);
    if (n < 0 || (size_t)n >= cap) {
        errno = ENAMETOOLONG;
        return -1;
    }
    return 0;
}

static uint64_t imgio_seed(const void *p)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return (uint64_t)ts.tv_nsec ^ ((uint64_t)ts.tv_sec << 30) ^ ((uint64_t)getpid() << 16) ^ (uint64_t)(uintptr_t)p;
}

/*
 * Opens the file the new image goes into, in folder dir (dirlen bytes):
 * preferably an unnamed O_TMPFILE, which nothing can leave behind (a
 * killed process takes it with it); where the file system cannot do that,
 * a named temporary created with O_EXCL (*named = 1, its name in tmp).
 */
static int imgio_open_tmp(const char *dir, size_t dirlen, char *tmp, size_t cap, int *named)
{
    uint64_t seed = imgio_seed(tmp);
    int attempt, fd;
    *named = 0;
#ifdef O_TMPFILE
    if (dirlen + 1 >= cap) {
        errno = ENAMETOOLONG;
        return -1;
    }
    if (dirlen) {
        memcpy(tmp, dir, dirlen);
        tmp[dirlen] = '\0';
    } else {
        strcpy(tmp, ".");
    }
    fd = open(tmp, O_WRONLY | O_TMPFILE | O_CLOEXEC, 0666); /* mode as for fopen, under the umask */
    if (fd >= 0) return fd;
    if (errno != EOPNOTSUPP && errno != EISDIR && errno != EINVAL && errno != ENOENT) return -1;
#endif
    for (attempt = 0; attempt < 100; attempt++) {
        if (imgio_tmpname(dir, dirlen, imgio_mix(seed + (uint64_t)attempt), tmp, cap)) return -1;
        fd = open(tmp, O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
        if (fd >= 0) {
            *named = 1;
            return fd;
        }
        if (errno != EEXIST) return -1;
    }
    errno = EEXIST;
    return -1;
}

/* Gives an unnamed file a temporary name in dir (for the rename). */
static int imgio_name_tmpfile(int fd, const char *dir, size_t dirlen, char *tmp, size_t cap)
{
    char proc[64];
    uint64_t seed = imgio_seed(&fd);
    int attempt;
    snprintf(proc, sizeof proc, "/proc/self/fd/%d", fd);
    for (attempt = 0; attempt < 100; attempt++) {
        if (imgio_tmpname(dir, dirlen, imgio_mix(seed + (uint64_t)attempt), tmp, cap)) return -1;
        if (linkat(AT_FDCWD, proc, AT_FDCWD, tmp, AT_SYMLINK_FOLLOW) == 0) return 0;
        if (errno != EEXIST) return -1;
    }
    errno = EEXIST;
    return -1;
}

/* What a failed write(2)/fsync(2) means for the user. */
static const char *imgio_why(int e)
{
    switch (e) {
    case ENOSPC: return "no space left on the device (ENOSPC)";
    case EDQUOT: return "disk quota exceeded (EDQUOT)";
    case EFBIG: return "file size limit exceeded (EFBIG; see ulimit -f)";
    default: return strerror(e);
    }
}

/* Writes all n bytes at offset 0, retrying short writes and EINTR. */
static int imgio_write_all(int fd, const unsigned char *b, size_t n)
{
    size_t done = 0;
    while (done < n) {
        size_t chunk = n - done > ((size_t)1 << 30) ? ((size_t)1 << 30) : n - done;
        ssize_t w = write(fd, b + done, chunk);
        if (w < 0) {
            if (errno == EINTR) continue;
            return -1;
        }
        if (w == 0) {
            errno = ENOSPC;
            return -1;
        }
        done += (size_t)w;
    }
    return 0;
}

/* Reads the file back and compares it with what was meant to be there. */
static int imgio_verify(int fd, const unsigned char *b, size_t n)
{
    unsigned char chk[65536];
    size_t off = 0;
    int rfd;
    struct stat sb;
    char proc[64];
    if (fstat(fd, &sb) != 0) return -1;
    if ((unsigned long long)sb.st_size != (unsigned long long)n) {
        errno = EIO;
        return -1;
    }
    /* fd is write-only: read through a second descriptor of the same file. */
    snprintf(proc, sizeof proc, "/proc/self/fd/%d", fd);
    rfd = open(proc, O_RDONLY | O_CLOEXEC);
    if (rfd < 0) return 0; /* no /proc: the size check is what we have */
    while (off < n) {
        size_t want = n - off < sizeof chk ? n - off : sizeof chk;
        ssize_t r = pread(rfd, chk, want, (off_t)off);
        if (r < 0 && errno == EINTR) continue;
        if (r <= 0 || memcmp(chk, b + off, (size_t)r) != 0) {
            close(rfd);
            errno = EIO;
            return -1;
        }
        off += (size_t)r;
    }
    close(rfd);
    return 0;
}

/* The output format of a path, by extension (any case): 0 png, 1 exr,
 * 2 jpeg, 3 gif; -1 none. */
static int imgio_kind(const char *dot)
{
    if (!dot) return -1;
    if (imgio_ext_is(dot + 1, "png")) return 0;
    if (imgio_ext_is(dot + 1, "exr")) return 1;
    if (imgio_ext_is(dot + 1, "jpg") || imgio_ext_is(dot + 1, "jpeg")) return 2;
    if (imgio_ext_is(dot + 1, "gif")) return 3;
    return -1;
}

/* Checks a target path before anything is encoded: length, the folder, an
 * existing target (a regular file, whose mode the new one keeps), and the
 * extension (*kind). */
static pvr_status imgio_check_target(const char *path, size_t *dirlen, int *have_target, struct stat *st_target,
                                     int *kind, pvr_err *err)
{
    const char *slash, *dot, *base;
    char tmp[PATH_MAX];
    size_t plen;
    if (!path || !*path) return pvr_err_set(err, PVR_EINVAL, "image write: empty path");
    plen = strlen(path);
    if (plen >= PATH_MAX)
        return pvr_err_set(err, PVR_EINVAL, "image write: the path is %zu characters long; at most %d are allowed",
                           plen, PATH_MAX - 1);
    slash = strrchr(path, '/');
    base = slash ? slash + 1 : path;
    if (strlen(base) > NAME_MAX)
        return pvr_err_set(err, PVR_EINVAL, "image write: the file name is %zu characters long; at most %d are allowed",
                           strlen(base), NAME_MAX);
    *dirlen = (size_t)(base - path);
    dot = strrchr(base, '.');
    if (!dot || dot == base)
        return pvr_err_set(err, PVR_EINVAL, "%s: no file extension; use .png, .exr, .jpg or .gif", path);
    if ((*kind = imgio_kind(dot)) < 0)
        return pvr_err_set(err, PVR_EINVAL, "%s: unsupported image extension '%s'; use .png, .exr, .jpg or .gif", path,
                           dot);
    /* The folder must exist; say so plainly rather than via a temp name. */
    if (slash) {
        size_t dl = (size_t)(slash - path);
        struct stat sd;
        if (dl == 0) dl = 1; /* "/x.png" */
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
    /* An existing target: it must be a file we replace, and the new one
     * keeps its permissions (a 0600 image stays 0600). */
    *have_target = 0;
    if (stat(path, st_target) == 0) {
        if (S_ISDIR(st_target->st_mode)) return pvr_err_set(err, PVR_EIO, "%s: cannot write: is a folder", path);
        if (!S_ISREG(st_target->st_mode))
            return pvr_err_set(err, PVR_EIO, "%s: cannot write: exists and is not a regular file", path);
        *have_target = 1;
    }
    return PVR_OK;
}

static pvr_status imgio_check_bg(const float bg[3], pvr_err *err)
{
    int i;
    if (bg)
        for (i = 0; i < 3; i++)
            if (!(bg[i] >= 0.0f && bg[i] <= 1.0f))
                return pvr_err_set(err, PVR_EINVAL, "image write: background component %d is %g; must be in [0,1]", i,
                                   (double)bg[i]);
    return PVR_OK;
}

static unsigned char imgio_q8(float v)
{
    if (!(v >= 0.0f)) v = 0.0f; /* NaN too */
    if (v > 1.0f) v = 1.0f;
    return (unsigned char)floorf(v * 255.0f + 0.5f);
}

/* 8-bit pixels of a premultiplied float image: RGB over bg (NULL =
 * black), or (alpha) RGBA with straight alpha, colour divided by alpha. */
static void imgio_to8(const float *px, size_t npx, const float bg[3], int alpha, unsigned char *o)
{
    float b[3] = {0.0f, 0.0f, 0.0f};
    size_t i;
    int c;
    if (bg) memcpy(b, bg, sizeof b);
    for (i = 0; i < npx; i++) {
        const float *p = px + 4 * i;
        float a = p[3];
        if (!(a >= 0.0f)) a = 0.0f; /* NaN or negative */
        if (a > 1.0f) a = 1.0f;
        if (alpha) {
            unsigned char a8 = imgio_q8(a);
            for (c = 0; c < 3; c++) o[4 * i + (size_t)c] = a8 ? imgio_q8(p[c] / a) : 0;
            o[4 * i + 3] = a8;
        } else {
            for (c = 0; c < 3; c++) o[3 * i + (size_t)c] = imgio_q8(p[c] + (1.0f - a) * b[c]);
        }
    }
}

static const char *const imgio_formats[] = {"png", "openexr", "jpeg", "gif"};

/* Encodes one image as format kind into a malloc'd buffer. */
static pvr_status imgio_encode_kind(const pvr_image *img, int kind, const pvr_write_opts *o, unsigned char **bytes,
                                    size_t *nbytes, pvr_err *err)
{
    char emsg[PVR_ERR_MAX];
    const float *px;
    unsigned char *buf;
    const unsigned char *frames[1];
    int w, h, rc, alpha = o && o->alpha, quality = o ? o->quality : 0;
    size_t npx;
    pvr_status st;
    if (!img) return pvr_err_set(err, PVR_EINVAL, "image write: NULL image");
    if ((st = imgio_check_bg(o ? o->background : NULL, err))) return st;
    if (alpha && kind != 0)
        return pvr_err_set(err, PVR_EINVAL, "image write: straight alpha is for PNG only (%s has %s)",
                           imgio_formats[kind], kind == 1 ? "premultiplied alpha always" : "no alpha");
    if (quality < 0 || quality > 100)
        return pvr_err_set(err, PVR_EINVAL, "image write: JPEG quality %d; must be 1..100 (0: 90)", quality);
    w = pvr_image_width(img);
    h = pvr_image_height(img);
    px = pvr_image_cpixels(img);
    if (w < 1 || h < 1 || !px) return pvr_err_set(err, PVR_EINVAL, "image write: empty image");
    npx = (size_t)w * (size_t)h; /* <= 2^32: both sides are <= 65536 */
    if (kind == 1) {
        rc = pvri_oiio_encode("openexr", w, h, 4, PVRI_OIIO_F32, px, bytes, nbytes, emsg, sizeof emsg);
    } else {
        if (!(buf = malloc(npx * (alpha ? 4 : 3)))) return pvr_err_set(err, PVR_ENOMEM, "image write: out of memory");
        imgio_to8(px, npx, o ? o->background : NULL, alpha, buf);
        frames[0] = buf;
        if (kind == 0)
            rc = pvri_oiio_encode("png", w, h, alpha ? 4 : 3, PVRI_OIIO_U8, buf, bytes, nbytes, emsg, sizeof emsg);
        else
            rc = pvri_oiio_encode_frames(imgio_formats[kind], w, h, 3, 1, frames, 0, kind == 2 ? (quality ? quality : 90) : 0,
                                         bytes, nbytes, emsg, sizeof emsg);
        free(buf);
    }
    if (rc != 0) return pvr_err_set(err, PVR_EIO, "cannot encode the image as %s: %s", imgio_formats[kind], emsg);
    return PVR_OK;
}

pvr_status pvr_image_encode(const pvr_image *img, const char *format, const pvr_write_opts *o, unsigned char **bytes,
                            size_t *len, pvr_err *err)
{
    int kind;
    char dotted[16];
    if (!bytes || !len) return pvr_err_set(err, PVR_EINVAL, "image encode: no output pointer");
    *bytes = NULL;
    *len = 0;
    if (!format || strlen(format) > 8) return pvr_err_set(err, PVR_EINVAL, "image encode: no format");
    snprintf(dotted, sizeof dotted, ".%s", format);
    if ((kind = imgio_kind(dotted)) < 0 || kind == 1)
        return pvr_err_set(err, PVR_EINVAL, "image encode: format '%s'; use png, jpeg or gif", format);
    return imgio_encode_kind(img, kind, o, bytes, len, err);
}

void pvr_image_background(pvr_image *img, const float bg[3])
{
    float *px;
    size_t i, npx;
    pvr_rect all;
    if (!img || !bg) return;
    px = pvr_image_pixels(img);
    npx = (size_t)pvr_image_width(img) * (size_t)pvr_image_height(img);
    for (i = 0; i < npx; i++) {
        float *p = px + 4 * i, a = p[3];
        int c;
        if (!(a >= 0.0f)) a = 0.0f;
        if (a > 1.0f) a = 1.0f;
        for (c = 0; c < 3; c++) p[c] += (1.0f - a) * bg[c];
        p[3] = 1.0f;
    }
    all.x0 = all.y0 = 0;
    all.x1 = pvr_image_width(img);
    all.y1 = pvr_image_height(img);
    pvr_image_set_active(img, all);
}

/* Writes the encoded bytes to path atomically (see the top of the file);
 * takes the bytes (frees them). */
static pvr_status imgio_commit(const char *path, size_t dirlen, int have_target, const struct stat *st_target_p,
                               unsigned char *bytes, size_t nbytes, pvr_err *err)
{
    char tmp[PATH_MAX];
    struct stat st_target = *st_target_p;
    int fd = -1, named = 0;
    pvr_status st;

    fd = imgio_open_tmp(path, dirlen, tmp, sizeof tmp, &named);
    if (fd < 0) {
        int e = errno;
        free(bytes);
        return pvr_err_set(err, e == ENOENT ? PVR_ENOENT : PVR_EIO, "%s: cannot create a temporary file: %s", path,
                           imgio_why(e));
    }
    if (have_target) {
        /* Before any byte is written: the content is never more readable
         * than the old file was. Ownership follows where we may change it. */
        if (fchmod(fd, st_target.st_mode & 07777) != 0) {
            st = pvr_err_set(err, PVR_EIO, "%s: cannot keep the file's permissions: %s", path, strerror(errno));
            goto fail;
        }
        if (geteuid() == 0) (void)!fchown(fd, st_target.st_uid, st_target.st_gid);
    }
    if (imgio_write_all(fd, bytes, nbytes) != 0) {
        st = pvr_err_set(err, PVR_EIO, "%s: cannot write: %s", path, imgio_why(errno));
        goto fail;
    }
    if (fsync(fd) != 0) {
        st = pvr_err_set(err, PVR_EIO, "%s: cannot flush to disk: %s", path, imgio_why(errno));
        goto fail;
    }
    if (imgio_verify(fd, bytes, nbytes) != 0) {
        st = pvr_err_set(err, PVR_EIO, "%s: the written file does not read back as written (%zu bytes)", path, nbytes);
        goto fail;
    }
    if (!named) {
        if (imgio_name_tmpfile(fd, path, dirlen, tmp, sizeof tmp) != 0) {
            /* No /proc (or no linkat on this file system): start over
             * with a named temporary. */
            int e = errno;
            close(fd);
            fd = -1;
            for (;;) {
                uint64_t r = imgio_mix(imgio_seed(&e));
                if (imgio_tmpname(path, dirlen, r, tmp, sizeof tmp)) break;
                fd = open(tmp, O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
                if (fd >= 0 || errno != EEXIST) break;
            }
            if (fd < 0) {
                st = pvr_err_set(err, PVR_EIO, "%s: cannot name the new file (%s), nor create one: %s", path,
                                 strerror(e), imgio_why(errno));
                free(bytes);
                return st;
            }
            named = 1;
            if ((have_target && fchmod(fd, st_target.st_mode & 07777) != 0) ||
                imgio_write_all(fd, bytes, nbytes) != 0 || fsync(fd) != 0 || imgio_verify(fd, bytes, nbytes) != 0) {
                st = pvr_err_set(err, PVR_EIO, "%s: cannot write: %s", path, imgio_why(errno));
                goto fail;
            }
        }
        named = 1; /* it has a name now: remove it on failure */
    }
    if (close(fd) != 0) {
        fd = -1;
        st = pvr_err_set(err, PVR_EIO, "%s: cannot close the new file: %s", path, imgio_why(errno));
        goto fail;
    }
    fd = -1;
    if (rename(tmp, path) != 0) {
        st = pvr_err_set(err, PVR_EIO, "%s: cannot replace the file: %s", path, strerror(errno));
        goto fail;
    }
    free(bytes);
    /* Make the rename itself durable (best effort: some file systems
     * refuse fsync on a folder). */
    {
        int dfd;
        if (dirlen) {
            memcpy(tmp, path, dirlen);
            tmp[dirlen] = '\0';
        } else {
            strcpy(tmp, ".");
        }
        dfd = open(tmp, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
        if (dfd >= 0) {
            (void)fsync(dfd);
            close(dfd);
        }
    }
    return PVR_OK;
fail:
    if (fd >= 0) close(fd);
    if (named) unlink(tmp);
    free(bytes);
    return st;
}


pvr_status pvr_image_write_opts(const pvr_image *img, const char *path, const pvr_write_opts *o, pvr_err *err)
{
    unsigned char *bytes = NULL;
    size_t nbytes = 0, dirlen = 0;
    int have_target = 0, kind = -1;
    struct stat st_target;
    pvr_status st;
    if (!img || !path || !*path) return pvr_err_set(err, PVR_EINVAL, "image write: NULL image or empty path");
    memset(&st_target, 0, sizeof st_target);
    if ((st = imgio_check_target(path, &dirlen, &have_target, &st_target, &kind, err))) return st;
    if ((st = imgio_encode_kind(img, kind, o, &bytes, &nbytes, err))) {
        pvr_err tmp;
        if (err) {
            memcpy(&tmp, err, sizeof tmp);
            pvr_err_set(err, st, "%s: %s", path, tmp.msg);
        }
        return st;
    }
    return imgio_commit(path, dirlen, have_target, &st_target, bytes, nbytes, err);
}

pvr_status pvr_image_write(const pvr_image *img, const char *path, const float bg[3], pvr_err *err)
{
    pvr_write_opts o;
    memset(&o, 0, sizeof o);
    o.background = bg;
    return pvr_image_write_opts(img, path, &o, err);
}

/* --- animations --------------------------------------------------------- */

struct pvr_anim {
    char *path;
    int fps, w, h, n, cap;
    unsigned char **frames;
};

pvr_status pvr_anim_create(const char *path, int fps, pvr_anim **out, pvr_err *err)
{
    size_t dirlen;
    int have_target, kind;
    struct stat st_target;
    pvr_status st;
    pvr_anim *a;
    if (!out) return pvr_err_set(err, PVR_EINVAL, "animation: no output pointer");
    *out = NULL;
    if (fps < 1 || fps > 100) return pvr_err_set(err, PVR_EINVAL, "animation: %d frames per second; must be 1..100", fps);
    if ((st = imgio_check_target(path, &dirlen, &have_target, &st_target, &kind, err))) return st;
    if (kind != 3) return pvr_err_set(err, PVR_EINVAL, "%s: an animation is written as .gif", path);
    if (!(a = calloc(1, sizeof *a)) || !(a->path = malloc(strlen(path) + 1))) {
        free(a);
        return pvr_err_set(err, PVR_ENOMEM, "animation: out of memory");
    }
    strcpy(a->path, path);
    a->fps = fps;
    *out = a;
    return PVR_OK;
}

pvr_status pvr_anim_add(pvr_anim *a, const pvr_image *img, const float bg[3], pvr_err *err)
{
    int w, h;
    pvr_status st;
    if (!a || !img) return pvr_err_set(err, PVR_EINVAL, "animation: NULL argument");
    if ((st = imgio_check_bg(bg, err))) return st;
    w = pvr_image_width(img);
    h = pvr_image_height(img);
    if (a->n > 0 && (w != a->w || h != a->h))
        return pvr_err_set(err, PVR_EINVAL, "animation: frame %d is %dx%d, the first was %dx%d", a->n, w, h, a->w, a->h);
    if (a->n >= 10000) return pvr_err_set(err, PVR_ERANGE, "animation: at most 10000 frames");
    if (a->n == a->cap) {
        int nc = a->cap ? 2 * a->cap : 16;
        unsigned char **nf = realloc(a->frames, (size_t)nc * sizeof *nf);
        if (!nf) return pvr_err_set(err, PVR_ENOMEM, "animation: out of memory");
        a->frames = nf;
        a->cap = nc;
    }
    if (!(a->frames[a->n] = malloc((size_t)w * (size_t)h * 3)))
        return pvr_err_set(err, PVR_ENOMEM, "animation: out of memory for frame %d", a->n);
    imgio_to8(pvr_image_cpixels(img), (size_t)w * (size_t)h, bg, 0, a->frames[a->n]);
    a->w = w;
    a->h = h;
    a->n++;
    return PVR_OK;
}

pvr_status pvr_anim_write(pvr_anim *a, pvr_err *err)
{
    char emsg[PVR_ERR_MAX];
    unsigned char *bytes = NULL;
    size_t nbytes = 0, dirlen;
    int have_target, kind;
    struct stat st_target;
    pvr_status st;
    if (!a) return pvr_err_set(err, PVR_EINVAL, "animation: NULL handle");
    if (a->n < 1) return pvr_err_set(err, PVR_EINVAL, "%s: an animation needs at least one frame", a->path);
    memset(&st_target, 0, sizeof st_target);
    if ((st = imgio_check_target(a->path, &dirlen, &have_target, &st_target, &kind, err))) return st;
    if (pvri_oiio_encode_frames("gif", a->w, a->h, 3, a->n, (const unsigned char *const *)a->frames, a->fps, 0, &bytes,
                                &nbytes, emsg, sizeof emsg) != 0)
        return pvr_err_set(err, PVR_EIO, "%s: cannot encode the animation: %s", a->path, emsg);
    return imgio_commit(a->path, dirlen, have_target, &st_target, bytes, nbytes, err);
}

void pvr_anim_destroy(pvr_anim *a)
{
    int i;
    if (!a) return;
    for (i = 0; i < a->n; i++) free(a->frames[i]);
    free(a->frames);
    free(a->path);
    free(a);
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
