/*
 * nrrd.c - pvr_volume_read_nrrd through Teem's nrrd library.
 *
 * Reading happens in two passes so that nothing is allocated for a header
 * we would reject:
 *   1. header only (nrrdIoStateSkipData, keeping the data file open):
 *      check type, dimension, sizes (io.h limits), kinds, spacing and
 *      origin. For gzip data, inflate the stream once here with zlib to
 *      prove it is complete and its CRC matches: Teem stops after the bytes
 *      it needs and never looks at the gzip trailer, so a file cut inside
 *      the trailer would otherwise load silently.
 *   2. the full read by Teem, then a copy into a pvr_volume.
 * Teem reports errors through biff (global, not thread-safe: callers that
 * read NRRDs from several threads must serialise); we take the text with
 * biffGetDone(NRRD), free it, and map it to a status. Teem's nrrdLoad
 * prints nothing at its default verbosity for single-file data, and
 * never aborts on bad input.
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <teem/nrrd.h>
#include <zlib.h>
#include "io.h"

/* Moves Teem's biff text into err as one line (its most specific, last,
 * message), maps it to a status and frees it. */
static pvr_status nrrdio_biff(const char *path, pvr_status dflt, pvr_err *err)
{
    char *txt = biffGetDone(NRRD);
    char *line = NULL, *p, *q;
    pvr_status st = dflt;
    if (!txt) return pvr_err_set(err, dflt, "%s: Teem nrrd failed without a message", path);
    /* Last non-empty line. */
    for (p = txt; *p;) {
        q = strchr(p, '\n');
        if (q) *q = '\0';
        if (*p) line = p;
        if (!q) break;
        p = q + 1;
    }
    if (!line) line = txt;
    if (strncmp(line, "[nrrd] ", 7) == 0) line += 7;
    if (strstr(line, "fread got only") || strstr(line, "bytes but received") || strstr(line, "data read error") ||
        strstr(line, "error reading from gzFile"))
        st = PVR_ETRUNCATED;
    else if (strstr(line, "too large"))
        st = PVR_EOVERFLOW;
    else if (strstr(line, "couldn't open") || strstr(line, "No such file"))
        st = PVR_ENOENT;
    pvr_err_set(err, st, "%s: %s", path, line);
    free(txt);
    return st;
}

/*
 * Inflates the gzip stream at f's position to its end, proving it is intact
 * and decompresses to at least `need` bytes (Teem skips `skip` bytes of the
 * decompressed stream first, then reads the data). Concatenated gzip
 * members are followed, as gzread does.
 */
static pvr_status nrrdio_check_gzip(const char *path, FILE *f, size_t need, pvr_err *err)
{
    unsigned char in[16384], out[65536];
    unsigned long long total = 0;
    z_stream zs;
    pvr_status st = PVR_OK;
    int zr = Z_OK, started = 0;

    memset(&zs, 0, sizeof zs);
    if (inflateInit2(&zs, 16 + MAX_WBITS) != Z_OK)
        return pvr_err_set(err, PVR_ENOMEM, "%s: cannot initialise zlib", path);
    for (;;) {
        if (zs.avail_in == 0) {
            size_t n = fread(in, 1, sizeof in, f);
            if (n == 0) {
                if (ferror(f)) st = pvr_err_set(err, PVR_EIO, "%s: read error in gzip data", path);
                break;
            }
            zs.next_in = in;
            zs.avail_in = (uInt)n;
        }
        if (zr == Z_STREAM_END) {
            /* Another member may follow; anything else is trailing junk,
             * which gzread also ignores. */
            if (zs.avail_in >= 2 && zs.next_in[0] == 0x1f && zs.next_in[1] == 0x8b) {
                inflateReset(&zs);
                zr = Z_OK;
            } else {
                break;
            }
        }
        started = 1;
        zs.next_out = out;
        zs.avail_out = sizeof out;
        zr = inflate(&zs, Z_NO_FLUSH);
        total += sizeof out - zs.avail_out;
        if (zr == Z_NEED_DICT || zr == Z_DATA_ERROR) {
            st = pvr_err_set(err, PVR_EFORMAT, "%s: corrupt gzip data (%s)", path, zs.msg ? zs.msg : "bad stream");
            break;
        }
        if (zr == Z_MEM_ERROR) {
            st = pvr_err_set(err, PVR_ENOMEM, "%s: zlib out of memory", path);
            break;
        }
        /* Z_BUF_ERROR: no progress possible with the current input; more
         * input is read at the top of the loop. */
    }
    inflateEnd(&zs);
    if (st) return st;
    if (!started || zr != Z_STREAM_END)
        return pvr_err_set(err, PVR_ETRUNCATED, "%s: gzip data is truncated (stream ends after %llu bytes)", path,
                           total);
    if (total < (unsigned long long)need)
        return pvr_err_set(err, PVR_ETRUNCATED, "%s: gzip data holds %llu bytes; the header needs %zu", path, total,
                           need);
    return PVR_OK;
}

/* Spacing of axis a from `spacings` or `space directions` (1 when absent). */
static pvr_status nrrdio_spacing(const char *path, const Nrrd *n, unsigned a, double *sp, pvr_err *err)
{
    double s = AIR_NAN, vec[NRRD_SPACE_DIM_MAX];
    int ss = nrrdSpacingCalculate(n, a, &s, vec);
    unsigned b;
    switch (ss) {
    case nrrdSpacingStatusNone:
        *sp = 1.0;
        return PVR_OK;
    case nrrdSpacingStatusScalarNoSpace:
    case nrrdSpacingStatusScalarWithSpace:
        if (isnan(s)) {
            *sp = 1.0;
            return PVR_OK;
        }
        if (!isfinite(s) || !(s > 0))
            return pvr_err_set(err, PVR_EFORMAT, "%s: spacing of axis %u is %g; must be finite and > 0", path, a, s);
        *sp = s;
        return PVR_OK;
    case nrrdSpacingStatusDirection: {
        double tol;
        if (n->spaceDim != 3)
            return pvr_err_set(err, PVR_EFORMAT, "%s: space dimension is %u; need 3 for a volume", path,
                               n->spaceDim);
        for (b = 0; b < 3; b++)
            if (!isfinite(vec[b]))
                return pvr_err_set(err, PVR_EFORMAT, "%s: space direction of axis %u is not finite", path, a);
        /* vec is the unit direction, s its length. Allow rounding noise in
         * the off-axis components of an otherwise axis-aligned grid. */
        tol = 1e-9;
        for (b = 0; b < 3; b++)
            if (b != a && fabs(vec[b]) > tol)
                return pvr_err_set(err, PVR_EFORMAT,
                                   "%s: space direction of axis %u is (%g,%g,%g); only axis-aligned grids "
                                   "(axis %u along world %c) are supported",
                                   path, a, vec[0] * s, vec[1] * s, vec[2] * s, a, "xyz"[a]);
        if (!isfinite(s) || !(s > 0) || !(vec[a] > 0))
            return pvr_err_set(err, PVR_EFORMAT,
                               "%s: space direction of axis %u is (%g,%g,%g); the spacing must be > 0", path, a,
                               vec[0] * s, vec[1] * s, vec[2] * s);
        *sp = s;
        return PVR_OK;
    }
    default:
        return pvr_err_set(err, PVR_EFORMAT, "%s: cannot determine the spacing of axis %u", path, a);
    }
}

/* Pass 1 checks on a header-only read. Fills the geometry. */
static pvr_status nrrdio_check_header(const char *path, const Nrrd *n, pvr_voxel_type *type, int dims[3],
                                      double sp[3], double org[3], size_t *bytes, pvr_err *err)
{
    size_t d[3];
    pvr_status st;
    unsigned a;
    switch (n->type) {
    case nrrdTypeUChar: *type = PVR_UINT8; break;
    case nrrdTypeShort: *type = PVR_INT16; break;
    case nrrdTypeUShort: *type = PVR_UINT16; break;
    case nrrdTypeFloat: *type = PVR_FLOAT32; break;
    default:
        return pvr_err_set(err, PVR_EFORMAT, "%s: voxel type '%s' is not supported (want uint8, int16, uint16 or float)",
                           path, airEnumStr(nrrdType, n->type));
    }
    if (n->dim != 3)
        return pvr_err_set(err, PVR_EFORMAT, "%s: dimension is %u; need 3-D scalar data", path, n->dim);
    for (a = 0; a < 3; a++) {
        int k = n->axis[a].kind;
        if (k != nrrdKindUnknown && !nrrdKindIsDomain(k))
            return pvr_err_set(err, PVR_EFORMAT, "%s: axis %u has kind '%s'; need 3-D scalar data (domain axes)",
                               path, a, airEnumStr(nrrdKind, k));
        d[a] = n->axis[a].size;
    }
    if ((st = pvri_io_check_geometry(path, d, *type, PVR_EFORMAT, bytes, err))) return st;
    for (a = 0; a < 3; a++) {
        dims[a] = (int)d[a];
        if ((st = nrrdio_spacing(path, n, a, &sp[a], err))) return st;
        org[a] = 0.0;
    }
    if (n->spaceDim > 0) {
        if (n->spaceDim != 3)
            return pvr_err_set(err, PVR_EFORMAT, "%s: space dimension is %u; need 3 for a volume", path, n->spaceDim);
        if (!isnan(n->spaceOrigin[0]) || !isnan(n->spaceOrigin[1]) || !isnan(n->spaceOrigin[2])) {
            for (a = 0; a < 3; a++) {
                if (!isfinite(n->spaceOrigin[a]))
                    return pvr_err_set(err, PVR_EFORMAT, "%s: space origin component %u is not finite", path, a);
                org[a] = n->spaceOrigin[a];
            }
        }
    }
    return PVR_OK;
}

pvr_status pvr_volume_read_nrrd(const char *path, pvr_volume **out, pvr_err *err)
{
    Nrrd *n = NULL;
    NrrdIoState *nio = NULL;
    pvr_volume *v = NULL;
    pvr_voxel_type type;
    int dims[3], a;
    double sp[3], org[3];
    size_t bytes;
    struct stat sb;
    pvr_status st = PVR_OK;

    if (!out) return pvr_err_set(err, PVR_EINVAL, "nrrd: no output pointer");
    *out = NULL;
    if (!path || !*path) return pvr_err_set(err, PVR_EINVAL, "nrrd: empty path");
    /* Teem reads "-" as stdin; a library call must not. */
    if (strcmp(path, "-") == 0) return pvr_err_set(err, PVR_EINVAL, "nrrd: '-' (stdin) is not a file");
    if (stat(path, &sb) != 0) {
        int e = errno;
        return pvr_err_set(err, e == ENOENT || e == ENOTDIR ? PVR_ENOENT : PVR_EIO, "%s: %s", path, strerror(e));
    }
    if (S_ISDIR(sb.st_mode)) return pvr_err_set(err, PVR_EIO, "%s: is a directory", path);
    /* Only NRRD: Teem would also read PNM, PNG, VTK and text files, and for
     * those it ignores SkipData (reading all data before we could check). */
    {
        char magic[10];
        FILE *f = fopen(path, "rb");
        size_t got;
        if (!f) {
            int e = errno;
            return pvr_err_set(err, e == ENOENT ? PVR_ENOENT : PVR_EIO, "%s: cannot open: %s", path, strerror(e));
        }
        got = fread(magic, 1, sizeof magic, f);
        fclose(f);
        /* The whole magic line, NRRD0001..NRRD0005 and its newline: with
         * anything else Teem falls back to its plain-text format reader,
         * which leaks on failure (found by tests/fuzz/fuzz_nrrd.c). */
        if (got < 9 || memcmp(magic, "NRRD000", 7) != 0 || magic[7] < '1' || magic[7] > '5' ||
            !(magic[8] == '\n' || (got == 10 && magic[8] == '\r' && magic[9] == '\n')))
            return pvr_err_set(err, PVR_EFORMAT, "%s: not a NRRD file (no \"NRRD000x\" magic)%s", path,
                               got == 0 ? ": file is empty" : "");
    }

    /* Pass 1: the header only. */
    n = nrrdNew();
    nio = nrrdIoStateNew();
    if (!n || !nio) {
        st = pvr_err_set(err, PVR_ENOMEM, "%s: out of memory", path);
        goto done;
    }
    nrrdIoStateSet(nio, nrrdIoStateSkipData, AIR_TRUE);
    nrrdIoStateSet(nio, nrrdIoStateKeepNrrdDataFileOpen, AIR_TRUE);
    if (nrrdLoad(n, path, nio)) {
        st = nrrdio_biff(path, PVR_EFORMAT, err);
        goto done;
    }
    if (nio->format != nrrdFormatNRRD) {
        st = pvr_err_set(err, PVR_EFORMAT, "%s: not a NRRD file (Teem sees %s)", path,
                         nio->format ? nio->format->name : "an unknown format");
        goto done;
    }
    if ((st = nrrdio_check_header(path, n, &type, dims, sp, org, &bytes, err))) goto done;
    if (nio->encoding == nrrdEncodingGzip) {
        size_t need = bytes;
        if (nio->byteSkip < 0 || (size_t)nio->byteSkip > (size_t)-1 - need) {
            st = pvr_err_set(err, PVR_EFORMAT, "%s: byte skip %ld is not valid with gzip", path, nio->byteSkip);
            goto done;
        }
        need += (size_t)nio->byteSkip;
        /* With several data files the stream check would have to follow
         * each file; Teem's own length checks cover that case. */
        if (nio->dataFile && nio->dataFNArr->len <= 1 &&
            (st = nrrdio_check_gzip(path, nio->dataFile, need, err)))
            goto done;
    }
    /* Raw, hex and ascii data need at least bytes, 2 * bytes and one
     * character per value: refuse a short file before Teem allocates what
     * the header claims (a 200-byte file saying 13 GB, found by
     * tests/fuzz/fuzz_nrrd.c). Teem checks the exact length itself. */
    if (nio->dataFile && nio->dataFNArr->len <= 1 &&
        (nio->encoding == nrrdEncodingRaw || nio->encoding == nrrdEncodingHex ||
         nio->encoding == nrrdEncodingAscii)) {
        struct stat ds;
        long pos = ftell(nio->dataFile);
        if (pos >= 0 && fstat(fileno(nio->dataFile), &ds) == 0 && S_ISREG(ds.st_mode)) {
            unsigned long long have = (unsigned long long)ds.st_size, need = bytes;
            if (nio->byteSkip >= 0) have = have > (unsigned long long)pos ? have - (unsigned long long)pos : 0;
            if (nio->encoding == nrrdEncodingHex) need = 2ull * bytes;
            else if (nio->encoding == nrrdEncodingAscii) need = bytes / pvr_voxel_size(type);
            if (have < need) {
                st = pvr_err_set(err, PVR_ETRUNCATED, "%s: header says %llu %s bytes of data, the file has %llu", path,
                                 (unsigned long long)bytes, nio->encoding->name, have);
                goto done;
            }
        }
    }
    if (nio->dataFile) {
        fclose(nio->dataFile);
        nio->dataFile = NULL;
    }
    nrrdIoStateNix(nio);
    nio = NULL;
    nrrdNuke(n);

    /* Pass 2: the data. */
    n = nrrdNew();
    if (!n) {
        st = pvr_err_set(err, PVR_ENOMEM, "%s: out of memory", path);
        goto done;
    }
    if (nrrdLoad(n, path, NULL)) {
        st = nrrdio_biff(path, PVR_EFORMAT, err);
        goto done;
    }
    /* The file may have changed between the passes: check again. */
    {
        pvr_voxel_type t2;
        int d2[3];
        double sp2[3], org2[3];
        size_t b2;
        if ((st = nrrdio_check_header(path, n, &t2, d2, sp2, org2, &b2, err))) goto done;
        if (t2 != type || b2 != bytes || d2[0] != dims[0] || d2[1] != dims[1] || d2[2] != dims[2] || !n->data) {
            st = pvr_err_set(err, PVR_EIO, "%s: file changed while being read", path);
            goto done;
        }
        for (a = 0; a < 3; a++) {
            sp[a] = sp2[a];
            org[a] = org2[a];
        }
    }
    if ((st = pvr_volume_create(type, dims, sp, org, &v, err))) goto done;
    if (pvr_volume_bytes(v) != bytes) {
        st = pvr_err_set(err, PVR_EIO, "%s: volume holds %zu bytes, data %zu", path, pvr_volume_bytes(v), bytes);
        goto done;
    }
    memcpy(pvr_volume_data(v), n->data, bytes); /* Teem has swapped to host order */
    pvr_volume_touch(v);
    *out = v;
    v = NULL;
done:
    if (nio) {
        if (nio->dataFile) fclose(nio->dataFile);
        nio->dataFile = NULL;
        nrrdIoStateNix(nio);
    }
    if (n) nrrdNuke(n);
    pvr_volume_destroy(v);
    return st;
}
