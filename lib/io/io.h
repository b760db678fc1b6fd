/*
 * io.h - internal helpers shared by the readers and writers in lib/io
 * (not installed). Everything here is stateless and thread-safe.
 */
#ifndef PVRI_IO_H
#define PVRI_IO_H

#include <stddef.h>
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

/* 1 when the host is little-endian. */
int pvri_io_host_little(void);

/* Reverses the byte order of n items of size sz (2 or 4) in place. */
void pvri_io_swap(void *data, size_t n, size_t sz);

#endif
