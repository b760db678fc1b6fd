/*
 * io.h - internal helpers shared by the readers and writers in lib/io
 * (not installed). Everything here is stateless and thread-safe.
 */
#ifndef PVRI_IO_H
#define PVRI_IO_H

#include <stddef.h>
#include <stdio.h>
#include <sys/stat.h>
#include "pvr/volume.h"

/*
 * Largest volume the readers accept, in voxels (2^34, e.g. 2048^3 fits).
 * The readers check the geometry a file header or raw spec claims against
 * this bound before they allocate anything, so a header claiming
 * 100000^3 voxels fails at once with PVR_EOVERFLOW instead of attempting a
 * petabyte allocation. (pvr_volume_create only checks size_t overflow.)
 */
#define PVRI_IO_MAX_VOXELS ((size_t)1 << 34)

/*
 * Checks a claimed geometry: each of dims >= 2 (else PVR_EINVAL, or `small`
 * if non-zero, naming the axis), the voxel count within PVRI_IO_MAX_VOXELS
 * and the byte size within size_t / PTRDIFF_MAX (else PVR_EOVERFLOW).
 * who prefixes the message (a path or "raw spec"). Sets *bytes on success.
 */
pvr_status pvri_io_check_geometry(const char *who, const size_t dims[3], pvr_voxel_type type,
                                  pvr_status small, size_t *bytes, pvr_err *err);

/*
 * Checks that a volume of `bytes` may be allocated: at most max_bytes
 * (when non-zero; else PVR_EOVERFLOW naming the limit) and at most the
 * memory available now (pvri_io_mem_available; else PVR_ENOMEM naming
 * both sizes). who prefixes the message.
 */
pvr_status pvri_io_check_memory(const char *who, size_t bytes, size_t max_bytes, pvr_err *err);

/*
 * Bytes of memory available to this process now: the smallest of
 * /proc/meminfo's MemAvailable, the cgroup v2 headroom (memory.max -
 * memory.current) and, without /proc, sysconf(_SC_AVPHYS_PAGES) pages.
 * 0 when none of them can be read (unknown: no check).
 */
unsigned long long pvri_io_mem_available(void);

/* What a file of mode m is, for messages: "a FIFO (named pipe)",
 * "a character device", "a directory", ... */
const char *pvri_io_file_kind(mode_t m);

/*
 * Opens path for reading without ever blocking on it: refuses a name that
 * stat says is not a regular file (so a device is not even opened), then
 * opens it with O_NONBLOCK (a FIFO cannot hang the open), checks the open
 * descriptor with fstat (the file read is the file checked, whatever
 * happened to the name meanwhile), and clears O_NONBLOCK. On success *out
 * is the stream ("rb") and *sb (if non-NULL) its fstat. Errors name the
 * file and what it is: PVR_ENOENT for a missing file, PVR_EIO otherwise.
 * who: how the message names the file (usually path itself).
 */
pvr_status pvri_io_open_regular(const char *path, const char *who, FILE **out, struct stat *sb, pvr_err *err);

/* 1 when the host is little-endian. */
int pvri_io_host_little(void);

/* Reverses the byte order of n items of size sz (2 or 4) in place. */
void pvri_io_swap(void *data, size_t n, size_t sz);

#endif
