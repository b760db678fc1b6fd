/*
 * io_common.c - helpers shared by the lib/io readers: the geometry, size
 * and memory checks every reader runs before allocating, the non-blocking
 * open that refuses anything but a regular file, and byte-order utilities.
 */
#include <errno.h>
#include <fcntl.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include "io.h"

pvr_status pvri_io_check_geometry(const char *who, const size_t dims[3], pvr_voxel_type type,
                                  pvr_status small, size_t *bytes, pvr_err *err)
{
    size_t n = 1, vs = pvr_voxel_size(type);
    int a;
    if (vs == 0) return pvr_err_set(err, PVR_EINVAL, "%s: unknown voxel type %d", who, (int)type);
    for (a = 0; a < 3; a++)
        if (dims[a] < 2)
            return pvr_err_set(err, small ? small : PVR_EINVAL,
                               "%s: size of axis %d (%c) is %zu; each size must be >= 2", who, a,
                               "xyz"[a], dims[a]);
    for (a = 0; a < 3; a++) {
        if (dims[a] > (size_t)INT32_MAX)
            return pvr_err_set(err, PVR_EOVERFLOW,
                               "%s: size of axis %d (%c) is %zu; larger than %ld", who, a, "xyz"[a],
                               dims[a], (long)INT32_MAX);
        /* n <= 2^34 and dims[a] < 2^31, so n * dims[a] cannot wrap size_t
         * on 64-bit hosts; test with a division to be safe everywhere. */
        if (n > PVRI_IO_MAX_VOXELS / dims[a])
            return pvr_err_set(err, PVR_EOVERFLOW,
                               "%s: %zu x %zu x %zu voxels overflow the reader limit of %zu voxels",
                               who, dims[0], dims[1], dims[2], (size_t)PVRI_IO_MAX_VOXELS);
        n *= dims[a];
    }
    if (n > (size_t)PTRDIFF_MAX / vs)
        return pvr_err_set(err, PVR_EOVERFLOW, "%s: %zu x %zu x %zu %s voxels overflow size_t", who,
                           dims[0], dims[1], dims[2], pvr_voxel_type_name(type));
    *bytes = n * vs;
    return PVR_OK;
}

/* First unsigned number in a small text file (after `key` when non-NULL,
 * e.g. "MemAvailable:"), times mult. 0 and *ok = 0 when absent. */
static unsigned long long io_read_number(const char *path, const char *key, unsigned long long mult, int *ok)
{
    char buf[8192];
    size_t n;
    const char *p = buf;
    unsigned long long v = 0;
    FILE *f = fopen(path, "r");
    *ok = 0;
    if (!f) return 0;
    n = fread(buf, 1, sizeof buf - 1, f);
    fclose(f);
    buf[n] = '\0';
    if (key) {
        p = strstr(buf, key);
        if (!p) return 0;
        p += strlen(key);
    }
    while (*p == ' ' || *p == '\t') p++;
    if (*p < '0' || *p > '9') return 0; /* "max" (no cgroup limit), junk */
    for (; *p >= '0' && *p <= '9'; p++) {
        if (v > (~0ull - 9) / 10) return 0;
        v = v * 10 + (unsigned long long)(*p - '0');
    }
    if (mult && v > ~0ull / mult) return 0;
    *ok = 1;
    return v * mult;
}

unsigned long long pvri_io_mem_available(void)
{
    unsigned long long best = 0, v, cur;
    int ok, ok2;
    v = io_read_number("/proc/meminfo", "MemAvailable:", 1024, &ok); /* kB */
    if (ok) best = v;
#ifdef _SC_AVPHYS_PAGES
    if (!ok) {
        long pages = sysconf(_SC_AVPHYS_PAGES), psz = sysconf(_SC_PAGESIZE);
        if (pages > 0 && psz > 0) best = (unsigned long long)pages * (unsigned long long)psz;
    }
#endif
    /* A container's memory limit (cgroup v2, this process's namespace
     * root): MemAvailable is the host's and would promise too much. */
    v = io_read_number("/sys/fs/cgroup/memory.max", NULL, 1, &ok);
    cur = io_read_number("/sys/fs/cgroup/memory.current", NULL, 1, &ok2);
    if (ok && ok2) {
        unsigned long long room = v > cur ? v - cur : 0;
        if (!best || room < best) best = room ? room : 1;
    }
    return best;
}

pvr_status pvri_io_check_memory(const char *who, size_t bytes, size_t max_bytes, pvr_err *err)
{
    unsigned long long avail;
    const double gib = 1024.0 * 1024.0 * 1024.0;
    if (max_bytes && bytes > max_bytes)
        return pvr_err_set(err, PVR_EOVERFLOW, "%s: the volume needs %zu bytes (%.2f GiB), more than the limit of %zu bytes (max_bytes)",
                           who, bytes, (double)bytes / gib, max_bytes);
    avail = pvri_io_mem_available();
    if (avail && (unsigned long long)bytes > avail)
        return pvr_err_set(err, PVR_ENOMEM,
                           "%s: the volume needs %zu bytes (%.2f GiB) of memory; only %llu bytes (%.2f GiB) are available",
                           who, bytes, (double)bytes / gib, avail, (double)avail / gib);
    return PVR_OK;
}

const char *pvri_io_file_kind(mode_t m)
{
    if (S_ISREG(m)) return "a regular file";
    if (S_ISDIR(m)) return "a directory";
    if (S_ISFIFO(m)) return "a FIFO (named pipe)";
    if (S_ISCHR(m)) return "a character device";
    if (S_ISBLK(m)) return "a block device";
    if (S_ISSOCK(m)) return "a socket";
    return "not a regular file";
}

pvr_status pvri_io_open_regular(const char *path, const char *who, FILE **out, struct stat *sbout, pvr_err *err)
{
    struct stat sb;
    int fd, fl, e;
    FILE *f;
    *out = NULL;
    if (!who) who = path;
    /* A name that is plainly no regular file is refused unopened: opening
     * some devices has effects (a tape rewinds, a tty becomes ours). */
    if (stat(path, &sb) == 0 && !S_ISREG(sb.st_mode))
        return pvr_err_set(err, PVR_EIO, "%s: is %s, not a regular file", who, pvri_io_file_kind(sb.st_mode));
    fd = open(path, O_RDONLY | O_NONBLOCK | O_NOCTTY | O_CLOEXEC);
    if (fd < 0) {
        e = errno;
        return pvr_err_set(err, e == ENOENT || e == ENOTDIR ? PVR_ENOENT : PVR_EIO, "%s: cannot open: %s", who,
                           strerror(e));
    }
    /* The name may have been swapped since the stat: decide on what was
     * opened. */
    if (fstat(fd, &sb) != 0) {
        e = errno;
        close(fd);
        return pvr_err_set(err, PVR_EIO, "%s: cannot stat: %s", who, strerror(e));
    }
    if (!S_ISREG(sb.st_mode)) {
        close(fd);
        return pvr_err_set(err, PVR_EIO, "%s: is %s, not a regular file", who, pvri_io_file_kind(sb.st_mode));
    }
    fl = fcntl(fd, F_GETFL);
    if (fl < 0 || fcntl(fd, F_SETFL, fl & ~O_NONBLOCK) < 0) {
        e = errno;
        close(fd);
        return pvr_err_set(err, PVR_EIO, "%s: cannot clear O_NONBLOCK: %s", who, strerror(e));
    }
    f = fdopen(fd, "rb");
    if (!f) {
        e = errno;
        close(fd);
        return pvr_err_set(err, PVR_ENOMEM, "%s: cannot open a stream: %s", who, strerror(e));
    }
    if (sbout) *sbout = sb;
    *out = f;
    return PVR_OK;
}

int pvri_io_host_little(void)
{
    const uint16_t one = 1;
    unsigned char b;
    memcpy(&b, &one, 1);
    return b == 1;
}

void pvri_io_swap(void *data, size_t n, size_t sz)
{
    unsigned char *p = data, t;
    size_t i;
    if (sz == 2) {
        for (i = 0; i < n; i++, p += 2) {
            t = p[0]; p[0] = p[1]; p[1] = t;
        }
    } else if (sz == 4) {
        for (i = 0; i < n; i++, p += 4) {
            t = p[0]; p[0] = p[3]; p[3] = t;
            t = p[1]; p[1] = p[2]; p[2] = t;
        }
    }
}
