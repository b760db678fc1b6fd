/*
 * io_common.c - helpers shared by the lib/io readers: the geometry and size
 * check every reader runs before allocating, and byte-order utilities.
 */
#include <stdint.h>
#include <string.h>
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
