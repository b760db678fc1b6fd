/*
 * tio.h - helpers for the io suite: a private temporary folder per test
 * (removed afterwards), file writers (plain and gzip through zlib's gz*
 * API) and analytic voxel values serialised in either byte order.
 */
#ifndef TIO_H
#define TIO_H

#include <stddef.h>
#include "pvr/pvr.h"

#define TIO_PATH_MAX 1024

/* Criterion .init / .fini: create and remove the test's temp folder. */
void tio_setup(void);
void tio_teardown(void);
const char *tio_dir(void);
/* dir/name into out (TIO_PATH_MAX bytes); returns out. */
char *tio_path(char *out, const char *name);

void tio_write_file(const char *path, const void *data, size_t len, const char *mode);
/* Appends len bytes as one gzip member (gzopen "ab"). */
void tio_append_gz(const char *path, const void *data, size_t len);
long tio_file_size(const char *path);
void tio_truncate(const char *path, long size);
/* Number of directory entries (excluding . and ..) in dir; names that
 * contain "tmp" are counted in *tmp_like when non-NULL. */
int tio_count_entries(const char *dir, int *tmp_like);

/* The analytic test signal for voxel (i,j,k) of a type (exact in it). */
double tio_value(pvr_voxel_type t, int i, int j, int k);
/* nx*ny*nz voxels of tio_value, serialised in the given byte order;
 * malloc'd, *len set. */
void *tio_voxels(pvr_voxel_type t, const int dims[3], int big_endian, size_t *len);
/* 1 when every voxel of v equals tio_value (and dims/type match). */
int tio_check_volume(const pvr_volume *v, pvr_voxel_type t, const int dims[3]);

/* Redirects stderr to a file in the temp dir; tio_stderr_end restores it
 * and returns the number of bytes written meanwhile. */
void tio_stderr_begin(void);
long tio_stderr_end(void);

#endif
