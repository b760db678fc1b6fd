/*
 * pvr/volume.h - scalar volumes: voxel types, geometry, readers, built-ins.
 *
 * A volume is a dense 3-D grid of scalars, x varying fastest, then y, then z.
 * Voxel (i,j,k) sits at world position origin + (i,j,k) * spacing, so the
 * volume spans origin .. origin + (dims-1) * spacing. Each dimension must be
 * at least 2 (trilinear sampling needs a cell).
 *
 * Ownership: pvr_volume_create* return a volume the caller frees with
 * pvr_volume_destroy (NULL is harmless). Readers allocate the same way.
 * Thread safety: a volume may be read from many threads at once; creating,
 * filling and destroying it are the caller's to serialise.
 */
#ifndef PVR_VOLUME_H
#define PVR_VOLUME_H

#include <stddef.h>
#include <stdint.h>
#include "status.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum pvr_voxel_type {
    PVR_UINT8 = 0,
    PVR_INT16 = 1,
    PVR_UINT16 = 2,
    PVR_FLOAT32 = 3
} pvr_voxel_type;

typedef struct pvr_volume pvr_volume;

/* Bytes per voxel of a type, 0 for an unknown type. */
size_t pvr_voxel_size(pvr_voxel_type t);
/* "uint8", "int16", "uint16", "float32"; "unknown" for anything else (never NULL). */
const char *pvr_voxel_type_name(pvr_voxel_type t);
/* Parses the names above and common aliases (uchar, short, ushort, float,
 * u8, i16, u16, f32). Returns PVR_EINVAL for anything else. */
pvr_status pvr_voxel_type_parse(const char *name, pvr_voxel_type *out);

/*
 * Creates a zero-filled volume. spacing and origin may be NULL (1,1,1 and
 * 0,0,0). Fails with PVR_EINVAL for a dimension < 2, a non-positive or
 * non-finite spacing, an unknown type; PVR_EOVERFLOW when the byte size does
 * not fit in size_t; PVR_ENOMEM.
 */
pvr_status pvr_volume_create(pvr_voxel_type type, const int dims[3],
                             const double spacing[3], const double origin[3],
                             pvr_volume **out, pvr_err *err);
void pvr_volume_destroy(pvr_volume *v);

pvr_voxel_type pvr_volume_type(const pvr_volume *v);
void pvr_volume_dims(const pvr_volume *v, int dims[3]);
void pvr_volume_spacing(const pvr_volume *v, double spacing[3]);
void pvr_volume_origin(const pvr_volume *v, double origin[3]);
/* Raw voxel storage (dims[0]*dims[1]*dims[2] voxels of the volume's type). */
void *pvr_volume_data(pvr_volume *v);
const void *pvr_volume_cdata(const pvr_volume *v);
size_t pvr_volume_bytes(const pvr_volume *v);
/* Voxel (i,j,k) as double; no bounds check beyond an assert. */
double pvr_volume_get(const pvr_volume *v, int i, int j, int k);

/*
 * Finite value range [lo, hi] of the voxels. Non-finite voxels (NaN, +-Inf
 * in float32 volumes) are ignored here and rendered as fully transparent
 * (the documented policy). A volume whose voxels are all equal gets
 * hi = lo + max(1, 1e-6 |lo|) so that the transfer-function domain is
 * never empty.
 * Computed once and cached; call pvr_volume_touch after changing voxels.
 */
void pvr_volume_range(const pvr_volume *v, double range[2]);
void pvr_volume_touch(pvr_volume *v);
/* Overrides the range used for the transfer function (lo < hi, finite). */
pvr_status pvr_volume_set_range(pvr_volume *v, const double range[2]);

/* --- readers (lib/io) --------------------------------------------------- */

/*
 * Options for the readers and pvr_volume_open_opts. Zero-initialise (or
 * pass NULL) for the defaults; set what you need.
 *
 * data_root: NULL (the default, for compatibility) lets a detached NRRD
 *   header name its data files anywhere: "data file: /etc/shadow" or
 *   "../../x" are read like any other file the process may open. Give a
 *   folder to confine them: every data file must then be named relative
 *   to the header, and must resolve (symbolic links and ".." followed, by
 *   realpath) to a file inside data_root; absolute names and escapes fail
 *   with PVR_EINVAL naming the file and where it leads. Use it whenever the
 *   headers come from someone else (a render service, a shared dataset).
 *   The header itself is not confined: the caller chose it.
 * max_bytes: 0 = no limit of the caller's; else a volume needing more
 *   bytes fails with PVR_EOVERFLOW before anything is allocated. Whatever
 *   it says, a volume needing more than the memory available now (Linux:
 *   MemAvailable, or the cgroup's remaining limit) fails with PVR_ENOMEM.
 */
typedef struct pvr_read_opts {
    const char *data_root;
    size_t max_bytes;
} pvr_read_opts;

/*
 * NRRD (attached .nrrd or detached .nhdr header, one data file or several:
 * "data file: LIST" or "name%03d.raw MIN MAX STEP"; raw, gzip, hex or ascii
 * encoding; "line skip" and "byte skip" honoured). Teem's nrrd library
 * parses the header; the data is read by pvr itself (bzip2 and zrl are
 * refused by name: convert with `unu save -e gzip`). 3-D scalar data of
 * the four types.
 *
 * Every file read, header or data, must be a regular file: a FIFO, a
 * device (/dev/zero), a directory or a socket fails with PVR_EIO naming the
 * file and what it is, and is never read from (it is opened non-blocking,
 * or not at all). The data must match the header exactly: raw data one
 * byte short is PVR_ETRUNCATED, one byte long PVR_EFORMAT; gzip data must
 * decompress, CRC intact, to exactly the bytes the header describes
 * (bytes after the gzip stream are ignored, as gzip does). Before any
 * allocation the geometry is checked against the reader limit (2^34
 * voxels) and the memory (see pvr_read_opts), and each data source
 * against the size it must have (a gzip stream is inflated once to prove
 * it), so a small file claiming a huge volume fails fast, without memory.
 * Nothing is printed; the message names the file and the problem.
 * Not thread-safe (Teem's error state is global): serialise NRRD reads.
 */
pvr_status pvr_volume_read_nrrd(const char *path, pvr_volume **out, pvr_err *err);
/* The same with options (opts may be NULL). */
pvr_status pvr_volume_read_nrrd_opts(const char *path, const pvr_read_opts *opts, pvr_volume **out,
                                     pvr_err *err);

/*
 * What a NRRD header says, without reading its data: type, dims, spacing,
 * origin (as pvr_volume_read_nrrd would give them), and boxable = 1 when
 * pvr_volume_read_nrrd_box can read it (raw encoding, data attached or in
 * one detached file; gzip, hex, ascii and multi-file data are read whole).
 */
typedef struct pvr_nrrd_info {
    pvr_voxel_type type;
    int dims[3];
    double spacing[3];
    double origin[3];
    int boxable;
} pvr_nrrd_info;

/* Parses and checks the header only (the data files are not opened).
 * opts may be NULL. Same errors as pvr_volume_read_nrrd for the header. */
pvr_status pvr_volume_nrrd_info(const char *path, const pvr_read_opts *opts, pvr_nrrd_info *info, pvr_err *err);

/*
 * Reads the voxels [lo, hi] (inclusive, each 0 <= lo <= hi < dims) of a
 * raw-encoded NRRD into dst, one pread per row of the box, so a rank of a
 * distributed job holds only its own block. The voxel (lo + (i,j,k)) goes
 * to dst + i*stride[0] + j*stride[1] + k*stride[2] bytes, in host byte
 * order (stride NULL: the dense box, x fastest). info (may be NULL) gets
 * the header's geometry. The same safety as pvr_volume_read_nrrd_opts:
 * regular files only, opened non-blocking, detached data confined to
 * opts->data_root, byte/line skip honoured, the data file exactly the size
 * the header describes (PVR_ETRUNCATED shorter, PVR_EFORMAT longer).
 * A box outside the volume (or lo > hi) is PVR_ERANGE; data that is not
 * boxable (see pvr_nrrd_info) is PVR_ENOTSUP naming the encoding.
 * opts->max_bytes does not apply (the caller owns dst). Not thread-safe.
 */
pvr_status pvr_volume_read_nrrd_box(const char *path, const pvr_read_opts *opts, const int lo[3], const int hi[3],
                                    void *dst, const ptrdiff_t stride[3], pvr_nrrd_info *info, pvr_err *err);

typedef enum pvr_endian { PVR_LITTLE_ENDIAN = 0, PVR_BIG_ENDIAN = 1 } pvr_endian;

/* Headerless raw file: dims, type, endianness, spacing (NULL = 1,1,1) from
 * the caller. The file must be a regular file (else PVR_EIO naming what it
 * is: FIFO, device, ...; never read from) holding exactly the bytes the
 * geometry asks for (PVR_ETRUNCATED when shorter, PVR_EFORMAT when longer);
 * a volume larger than the memory available fails with PVR_ENOMEM before
 * any allocation. */
pvr_status pvr_volume_read_raw(const char *path, const int dims[3], pvr_voxel_type type,
                               pvr_endian endian, const double spacing[3],
                               pvr_volume **out, pvr_err *err);

/* Parses "XxYxZ:TYPE[:SX,SY,SZ|:S]" as the CLI's --raw takes it, e.g.
 * "64x64x93:int16:3.2,3.2,1.5" or "256x256x256:uint8". An optional
 * ":be"/":le" suffix gives the byte order (default little). */
pvr_status pvr_raw_spec_parse(const char *spec, int dims[3], pvr_voxel_type *type,
                              double spacing[3], pvr_endian *endian, pvr_err *err);

/* --- built-in volumes --------------------------------------------------- */

/* The embedded default dataset: the VTK "headsq" quarter-resolution CT head
 * (64x64x93 int16, spacing 3.2 3.2 1.5); see data/PROVENANCE.md. */
pvr_status pvr_volume_builtin_head(pvr_volume **out, pvr_err *err);

/* Marschner-Lobb test signal (fM = 6, alpha = 0.25) sampled on N^3 float32
 * voxels over [-1,1]^3 (spacing 2/(N-1), origin -1). */
pvr_status pvr_volume_marschner_lobb(int n, pvr_volume **out, pvr_err *err);
/* The analytic Marschner-Lobb function at (x,y,z) in [-1,1]^3, in [0,1]. */
double pvr_marschner_lobb(double x, double y, double z);

/* Spherical shells: rho(r) = 0.5 + 0.5 cos(2 pi * 4 r) for r = |p| <= 1,
 * 0 outside, on N^3 float32 voxels over [-1,1]^3. */
pvr_status pvr_volume_shells(int n, pvr_volume **out, pvr_err *err);
double pvr_shells(double x, double y, double z);

/* Opens "builtin:head", "builtin:ml:N[:TYPE]", "builtin:shells:N[:TYPE]",
 * or a path ending in .nrrd/.nhdr. (Raw files need pvr_volume_read_raw.)
 * TYPE is uint8, int16, uint16 or float32 (the default; also the aliases of
 * pvr_voxel_type_parse). float32 stores the function's value as above; the
 * integer types quantize it over the analytic range [0,1] of both functions
 * (clamped to it) onto the type's full range: uint8 round(v * 255), uint16
 * round(v * 65535), int16 round(v * 65535) - 32768 (so [0,1] -> [-32768,
 * 32767]). Geometry is the same for every type. An unknown TYPE is
 * PVR_EINVAL with a message naming it. A built-in that would need more
 * memory than is available fails with PVR_ENOMEM. */
pvr_status pvr_volume_open(const char *spec, pvr_volume **out, pvr_err *err);
/* The same with options (opts may be NULL): data_root and max_bytes apply
 * to NRRD files, max_bytes to the built-ins too. */
pvr_status pvr_volume_open_opts(const char *spec, const pvr_read_opts *opts, pvr_volume **out, pvr_err *err);

#ifdef __cplusplus
}
#endif
#endif
