/* tio.c - see tio.h. */
#define _GNU_SOURCE /* mkdtemp, nftw */
#include "tio.h"
#include <criterion/criterion.h>
#include <dirent.h>
#include <fcntl.h>
#include <ftw.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

static char tio_dirbuf[TIO_PATH_MAX];
static int tio_saved_stderr = -1;

void tio_setup(void)
{
    const char *base = getenv("TMPDIR");
    snprintf(tio_dirbuf, sizeof tio_dirbuf, "%s/pvr-io-test-XXXXXX", base && *base ? base : "/tmp");
    cr_assert(mkdtemp(tio_dirbuf) != NULL, "mkdtemp failed");
}

static int tio_rm(const char *p, const struct stat *sb, int flag, struct FTW *ftw)
{
    (void)sb; (void)flag; (void)ftw;
    return remove(p);
}

void tio_teardown(void)
{
    if (tio_dirbuf[0]) nftw(tio_dirbuf, tio_rm, 16, FTW_DEPTH | FTW_PHYS);
    tio_dirbuf[0] = '\0';
}

const char *tio_dir(void) { return tio_dirbuf; }

char *tio_path(char *out, const char *name)
{
    int n = snprintf(out, TIO_PATH_MAX, "%.512s/%.400s", tio_dirbuf, name);
    cr_assert(n > 0 && n < TIO_PATH_MAX);
    return out;
}

void tio_write_file(const char *path, const void *data, size_t len, const char *mode)
{
    FILE *f = fopen(path, mode);
    cr_assert(f, "cannot open %s", path);
    cr_assert_eq(fwrite(data, 1, len, f), len);
    cr_assert_eq(fclose(f), 0);
}

void tio_append_gz(const char *path, const void *data, size_t len)
{
    gzFile g = gzopen(path, "ab");
    cr_assert(g, "gzopen %s", path);
    cr_assert_eq(gzwrite(g, data, (unsigned)len), (int)len);
    cr_assert_eq(gzclose(g), Z_OK);
}

long tio_file_size(const char *path)
{
    struct stat sb;
    if (stat(path, &sb) != 0) return -1;
    return (long)sb.st_size;
}

void tio_truncate(const char *path, long size) { cr_assert_eq(truncate(path, (off_t)size), 0); }

int tio_count_entries(const char *dir, int *tmp_like)
{
    DIR *d = opendir(dir);
    struct dirent *e;
    int n = 0;
    if (tmp_like) *tmp_like = 0;
    cr_assert(d, "opendir %s", dir);
    while ((e = readdir(d))) {
        if (!strcmp(e->d_name, ".") || !strcmp(e->d_name, "..")) continue;
        n++;
        if (tmp_like && strstr(e->d_name, "tmp")) (*tmp_like)++;
    }
    closedir(d);
    return n;
}

double tio_value(pvr_voxel_type t, int i, int j, int k)
{
    switch (t) {
    case PVR_UINT8: return (double)((i + 3 * j + 7 * k) % 256);
    case PVR_INT16: return (double)(i * 101 - j * 37 + k * 997 - 20000);
    case PVR_UINT16: return (double)(65535 - i * 13 - j * 257 - k * 1031);
    case PVR_FLOAT32: return (double)(float)(0.5 * i - 0.25 * j + 1536.125 * k - 3.0e3);
    }
    return 0;
}

void *tio_voxels(pvr_voxel_type t, const int dims[3], int big_endian, size_t *len)
{
    size_t vs = pvr_voxel_size(t), n = (size_t)dims[0] * dims[1] * dims[2], o = 0;
    unsigned char *b = malloc(n * vs);
    int i, j, k;
    cr_assert(b);
    for (k = 0; k < dims[2]; k++)
        for (j = 0; j < dims[1]; j++)
            for (i = 0; i < dims[0]; i++) {
                double v = tio_value(t, i, j, k);
                uint32_t u = 0;
                size_t c;
                switch (t) {
                case PVR_UINT8: u = (uint32_t)v; break;
                case PVR_INT16: u = (uint16_t)(int16_t)v; break;
                case PVR_UINT16: u = (uint16_t)v; break;
                case PVR_FLOAT32: {
                    float f = (float)v;
                    memcpy(&u, &f, 4);
                    break;
                }
                }
                /* Serialise by arithmetic: independent of the host order. */
                for (c = 0; c < vs; c++) {
                    size_t sh = big_endian ? vs - 1 - c : c;
                    b[o + c] = (unsigned char)(u >> (8 * sh));
                }
                o += vs;
            }
    *len = n * vs;
    return b;
}

int tio_check_volume(const pvr_volume *v, pvr_voxel_type t, const int dims[3])
{
    int d[3], i, j, k;
    if (!v || pvr_volume_type(v) != t) return 0;
    pvr_volume_dims(v, d);
    if (d[0] != dims[0] || d[1] != dims[1] || d[2] != dims[2]) return 0;
    for (k = 0; k < d[2]; k++)
        for (j = 0; j < d[1]; j++)
            for (i = 0; i < d[0]; i++)
                if (pvr_volume_get(v, i, j, k) != tio_value(t, i, j, k)) return 0;
    return 1;
}

void tio_stderr_begin(void)
{
    char p[TIO_PATH_MAX];
    int fd;
    fflush(stderr);
    tio_path(p, "stderr.txt");
    fd = open(p, O_WRONLY | O_CREAT | O_TRUNC, 0600);
    cr_assert(fd >= 0);
    tio_saved_stderr = dup(2);
    cr_assert(tio_saved_stderr >= 0);
    dup2(fd, 2);
    close(fd);
}

long tio_stderr_end(void)
{
    char p[TIO_PATH_MAX];
    fflush(stderr);
    dup2(tio_saved_stderr, 2);
    close(tio_saved_stderr);
    tio_saved_stderr = -1;
    return tio_file_size(tio_path(p, "stderr.txt"));
}
