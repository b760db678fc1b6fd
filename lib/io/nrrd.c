/*
 * nrrd.c - pvr_volume_read_nrrd: NRRD headers parsed by Teem's nrrd
 * library, data read here from descriptors we opened and checked.
 *
 * Why not let Teem read the file: Teem opens every detached data file
 * itself, even for a header-only read (nrrdIoStateSkipData still "verifies
 * that detached datafiles can be opened"), with a blocking fopen, so a
 * FIFO named in "data file:" hangs it and /dev/zero feeds it forever; its
 * ASCII decoder reads each value with an unbounded fscanf("%s") into a
 * 1 KiB stack buffer (a long token smashes the stack); its "data file:
 * name%d" template goes to sprintf as a format; it memsets the whole
 * claimed size before reading a byte, and prints warnings to stderr. So:
 *
 *   1. We open the header (pvri_io_open_regular: non-blocking, fstat of the
 *      open descriptor, regular files only) and read it ourselves, bounded
 *      (NRRDIO_MAX_HEADER), up to the blank line that starts attached data
 *      (or to the end for a detached header).
 *   2. The "data file:" field (single name, "LIST [dim]" with the names on
 *      the following lines, or "template%0Nd min max step [dim]") is taken
 *      out and parsed here; every other line goes to Teem as a string
 *      (nrrdStringRead, skipData), which then opens nothing.
 *   3. We check the geometry (io.h limits), the memory it needs, and every
 *      data source before allocating: each data file is confined to the
 *      caller's data_root if one is given (realpath; absolute names and
 *      escapes refused), opened non-blocking and fstat'ed, and its size
 *      checked against what the encoding needs (raw: exactly; gzip: the
 *      whole stream inflated once with zlib, so the CRC and the length are
 *      proven - Teem never looked at the gzip trailer).
 *   4. The data is read straight into the pvr_volume: raw, gzip (zlib),
 *      hex and ascii decoded here with bounded reads; bzip2 and zrl are
 *      refused by name. A file that changed between the two passes (other
 *      inode or size) is refused.
 *
 * Teem reports errors through biff (global, not thread-safe: callers that
 * read NRRDs from several threads must serialise); we take the text with
 * biffGetDone(NRRD), free it, and map it to a status. nrrdStateVerboseIO is
 * set to 0 while Teem parses (and restored), so the library prints
 * nothing.
 */
#define _XOPEN_SOURCE 700 /* realpath, readlink */
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#include <teem/nrrd.h>
#include <zlib.h>
#include "io.h"

/* The header (including a LIST of data file names) is read up to this. */
#define NRRDIO_MAX_HEADER ((size_t)4 << 20)
/* Data files of one header at most (a LIST or a template range). */
#define NRRDIO_MAX_FILES 65536
/* Longest ASCII value: the longest float or integer is far shorter. */
#define NRRDIO_TOKEN_MAX 128
/* Messages naming a data file use this much of the name. */
#define NRRDIO_WHO_MAX 384

typedef struct nrrdio_src {
    char *name;  /* as the header writes it (messages) */
    char *open;  /* what we open: header-relative, or realpath in the root */
    dev_t dev;   /* pass 1's fstat, checked again in pass 2 */
    ino_t ino;
    off_t size;
} nrrdio_src;

typedef struct nrrdio {
    const char *path; /* the header, for messages */
    FILE *hf;
    struct stat hsb;
    char *buf; /* header bytes read so far */
    size_t len, cap;
    int eof;
    off_t data_off; /* attached data: offset after the blank line; -1 */
    char *teem;     /* header text for Teem */
    size_t tlen, tcap;
    /* "data file:" */
    int have_df, df_line;
    enum { DF_NONE, DF_SINGLE, DF_LIST, DF_TEMPLATE } df;
    unsigned subdim; /* 0: the header's dimension - 1 */
    char *tpl_pre, *tpl_post; /* template around the %d */
    int tpl_width, tpl_zero, tpl_min, tpl_max, tpl_step;
    nrrdio_src *src;
    int nsrc, capsrc;
    char *root; /* realpath of opts->data_root, or NULL */
} nrrdio;

static void nrrdio_free(nrrdio *r)
{
    int i;
    if (r->hf) fclose(r->hf);
    free(r->buf);
    free(r->teem);
    free(r->tpl_pre);
    free(r->tpl_post);
    for (i = 0; i < r->nsrc; i++) {
        free(r->src[i].name);
        free(r->src[i].open);
    }
    free(r->src);
    free(r->root);
}

static char *nrrdio_strndup(const char *s, size_t n)
{
    char *d = malloc(n + 1);
    if (d) {
        memcpy(d, s, n);
        d[n] = '\0';
    }
    return d;
}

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
    if (strstr(line, "too large"))
        st = PVR_EOVERFLOW;
    pvr_err_set(err, st, "%s: %s", path, line);
    free(txt);
    return st;
}

/* Up to 40 characters of s for a message, control bytes as '?'. */
static const char *nrrdio_show(const char *s, size_t n, char out[44])
{
    size_t i, m = n < 40 ? n : 40;
    for (i = 0; i < m; i++) out[i] = (s[i] >= 32 && s[i] < 127) ? s[i] : '?';
    if (n > m) {
        out[m++] = '.';
        out[m++] = '.';
        out[m++] = '.';
    }
    out[m] = '\0';
    return out;
}

/* --- step 1: the header, read by us -------------------------------------- */

/* Reads more of the header file into r->buf; 0 at the end of the file. */
static pvr_status nrrdio_more(nrrdio *r, pvr_err *err)
{
    size_t n;
    if (r->eof) return PVR_OK;
    if (r->len == r->cap) {
        char *nb;
        if (r->cap >= NRRDIO_MAX_HEADER)
            return pvr_err_set(err, PVR_EFORMAT,
                               "%s: the header is longer than %zu bytes (no blank line before the data?)", r->path,
                               NRRDIO_MAX_HEADER);
        r->cap = r->cap ? 2 * r->cap : 16384;
        if (r->cap > NRRDIO_MAX_HEADER) r->cap = NRRDIO_MAX_HEADER;
        nb = realloc(r->buf, r->cap);
        if (!nb) return pvr_err_set(err, PVR_ENOMEM, "%s: out of memory", r->path);
        r->buf = nb;
    }
    n = fread(r->buf + r->len, 1, r->cap - r->len, r->hf);
    if (n == 0) {
        if (ferror(r->hf)) return pvr_err_set(err, PVR_EIO, "%s: read error: %s", r->path, strerror(errno));
        r->eof = 1;
    }
    r->len += n;
    return PVR_OK;
}

/* The next line at *pos: [*b, *e) without its terminator (\n, \r\n or \r);
 * *pos moves past it. 0 at the end of the file. */
static pvr_status nrrdio_line(nrrdio *r, size_t *pos, size_t *b, size_t *e, int *got, pvr_err *err)
{
    pvr_status st;
    size_t i = *pos;
    *got = 0;
    for (;;) {
        while (i < r->len && r->buf[i] != '\n' && r->buf[i] != '\r') {
            if (r->buf[i] == '\0')
                return pvr_err_set(err, PVR_EFORMAT, "%s: the header holds a NUL byte (offset %zu)", r->path, i);
            i++;
        }
        /* A terminator, and for '\r' the byte after it, must be present. */
        if (i < r->len && (r->buf[i] == '\n' || i + 1 < r->len || r->eof)) break;
        if (i >= r->len && r->eof) break;
        if ((st = nrrdio_more(r, err))) return st;
    }
    if (i >= r->len && i == *pos) return PVR_OK; /* end of file */
    *b = *pos;
    *e = i;
    if (i < r->len) {
        if (r->buf[i] == '\r' && i + 1 < r->len && r->buf[i + 1] == '\n') i++;
        i++;
    }
    *pos = i;
    *got = 1;
    return PVR_OK;
}

static pvr_status nrrdio_teem_add(nrrdio *r, const char *s, size_t n, pvr_err *err)
{
    if (r->tlen + n + 2 > r->tcap) {
        size_t nc = r->tcap ? r->tcap : 4096;
        char *nb;
        while (nc < r->tlen + n + 2) nc *= 2;
        nb = realloc(r->teem, nc);
        if (!nb) return pvr_err_set(err, PVR_ENOMEM, "%s: out of memory", r->path);
        r->teem = nb;
        r->tcap = nc;
    }
    memcpy(r->teem + r->tlen, s, n);
    r->tlen += n;
    r->teem[r->tlen++] = '\n';
    r->teem[r->tlen] = '\0';
    return PVR_OK;
}

static pvr_status nrrdio_add_name(nrrdio *r, const char *s, size_t n, pvr_err *err)
{
    char *nm;
    if (r->nsrc >= NRRDIO_MAX_FILES)
        return pvr_err_set(err, PVR_EFORMAT, "%s: more than %d data files", r->path, NRRDIO_MAX_FILES);
    if (r->nsrc == r->capsrc) {
        int nc = r->capsrc ? 2 * r->capsrc : 8;
        nrrdio_src *ns = realloc(r->src, (size_t)nc * sizeof *ns);
        if (!ns) return pvr_err_set(err, PVR_ENOMEM, "%s: out of memory", r->path);
        r->src = ns;
        r->capsrc = nc;
    }
    nm = nrrdio_strndup(s, n);
    if (!nm) return pvr_err_set(err, PVR_ENOMEM, "%s: out of memory", r->path);
    memset(&r->src[r->nsrc], 0, sizeof r->src[r->nsrc]);
    r->src[r->nsrc++].name = nm;
    return PVR_OK;
}

/* A decimal int with optional sign, the whole of [s, e). */
static int nrrdio_int(const char *s, const char *e, long lo, long hi, long *out)
{
    char tmp[32], *end;
    long v;
    if (e <= s || (size_t)(e - s) >= sizeof tmp) return 0;
    memcpy(tmp, s, (size_t)(e - s));
    tmp[e - s] = '\0';
    if (!((tmp[0] >= '0' && tmp[0] <= '9') || tmp[0] == '-' || tmp[0] == '+')) return 0;
    errno = 0;
    v = strtol(tmp, &end, 10);
    if (errno || *end || v < lo || v > hi) return 0;
    *out = v;
    return 1;
}

/* Splits info into blank-separated words; returns their count (<= max). */
static int nrrdio_words(const char *info, const char *wb[], const char *we[], int max)
{
    const char *p = info;
    int n = 0;
    for (;;) {
        while (*p == ' ' || *p == '\t') p++;
        if (!*p) return n;
        if (n == max) return max + 1;
        wb[n] = p;
        while (*p && *p != ' ' && *p != '\t') p++;
        we[n++] = p;
    }
}

/* A "%d" conversion at p: '%', an optional '0', up to two width digits,
 * 'd'. Returns its length, 0 if p is no such conversion. */
static size_t nrrdio_conv(const char *p, int *zero, int *width)
{
    size_t i = 1;
    int w = 0;
    *zero = 0;
    if (p[0] != '%') return 0;
    if (p[i] == '0') {
        *zero = 1;
        i++;
    }
    while (p[i] >= '0' && p[i] <= '9' && i < 4) w = w * 10 + (p[i++] - '0');
    if (p[i] != 'd') return 0;
    *width = w;
    return i + 1;
}

/* The value of a "data file:" field (blank-trimmed). Teem's forms. */
static pvr_status nrrdio_data_file(nrrdio *r, const char *info, int lineno, int *list, pvr_err *err)
{
    const char *wb[6], *we[6], *pct;
    char shown[44];
    int nw, zero = 0, width = 0;
    size_t cl;
    long v[4];
    if (r->have_df)
        return pvr_err_set(err, PVR_EFORMAT, "%s: header line %d: a second \"data file\" field", r->path, lineno);
    r->have_df = 1;
    r->df_line = lineno;
    if (!*info) return pvr_err_set(err, PVR_EFORMAT, "%s: header line %d: \"data file\" names no file", r->path, lineno);
    if (strncmp(info, "SKIPLIST", 8) == 0)
        return pvr_err_set(err, PVR_EFORMAT, "%s: \"data file: SKIPLIST\" is not supported (use LIST, or one file)",
                           r->path);
    if (strncmp(info, "LIST", 4) == 0) {
        /* "LIST" [dim]; the names follow, one a line, to the end. */
        r->df = DF_LIST;
        nw = nrrdio_words(info + 4, wb, we, 1);
        if (info[4] && info[4] != ' ' && info[4] != '\t') nw = 2;
        if (nw > 1 || (nw == 1 && !nrrdio_int(wb[0], we[0], 1, 3, &v[0])))
            return pvr_err_set(err, PVR_EFORMAT, "%s: \"data file: %s\": want LIST or LIST DIM (DIM 1..3)", r->path,
                               nrrdio_show(info, strlen(info), shown));
        r->subdim = nw == 1 ? (unsigned)v[0] : 0;
        *list = 1;
        return PVR_OK;
    }
    /* "template%d min max step [dim]" when the first word holds a %..d and
     * more follows (Teem's rule); else one file name, blanks and all. */
    nw = nrrdio_words(info, wb, we, 5);
    pct = NULL;
    cl = 0;
    if (nw >= 2) {
        const char *q;
        for (q = wb[0]; q < we[0] && !pct; q++)
            if (*q == '%' && (cl = nrrdio_conv(q, &zero, &width)) > 0 && q + cl <= we[0]) pct = q;
    }
    if (pct) {
        const char *q;
        long n;
        for (q = wb[0]; q < we[0]; q++)
            if (*q == '%' && q != pct)
                return pvr_err_set(err, PVR_EFORMAT,
                                   "%s: data file template '%s' may hold one %%d (or %%0Nd) and no other '%%'",
                                   r->path, nrrdio_show(wb[0], (size_t)(we[0] - wb[0]), shown));
        if (nw < 4 || nw > 5 || !nrrdio_int(wb[1], we[1], INT_MIN / 2, INT_MAX / 2, &v[0]) ||
            !nrrdio_int(wb[2], we[2], INT_MIN / 2, INT_MAX / 2, &v[1]) ||
            !nrrdio_int(wb[3], we[3], INT_MIN / 2, INT_MAX / 2, &v[2]) ||
            (nw == 5 && !nrrdio_int(wb[4], we[4], 1, 3, &v[3])))
            return pvr_err_set(err, PVR_EFORMAT,
                               "%s: \"data file: %s\": want TEMPLATE MIN MAX STEP [DIM] (integers, DIM 1..3)", r->path,
                               nrrdio_show(info, strlen(info), shown));
        if (v[2] == 0 || (v[1] - v[0]) * (v[2] > 0 ? 1 : -1) < 0)
            return pvr_err_set(err, PVR_EFORMAT, "%s: data file numbers %ld to %ld by step %ld never get there",
                               r->path, v[0], v[1], v[2]);
        n = (v[1] - v[0]) / v[2] + 1;
        if (n > NRRDIO_MAX_FILES)
            return pvr_err_set(err, PVR_EFORMAT, "%s: data file numbers %ld to %ld by %ld make %ld files; at most %d",
                               r->path, v[0], v[1], v[2], n, NRRDIO_MAX_FILES);
        r->df = DF_TEMPLATE;
        r->tpl_pre = nrrdio_strndup(wb[0], (size_t)(pct - wb[0]));
        r->tpl_post = nrrdio_strndup(pct + cl, (size_t)(we[0] - (pct + cl)));
        if (!r->tpl_pre || !r->tpl_post) return pvr_err_set(err, PVR_ENOMEM, "%s: out of memory", r->path);
        r->tpl_zero = zero;
        r->tpl_width = width;
        r->tpl_min = (int)v[0];
        r->tpl_max = (int)v[1];
        r->tpl_step = (int)v[2];
        r->subdim = nw == 5 ? (unsigned)v[3] : 0;
        return PVR_OK;
    }
    r->df = DF_SINGLE;
    return nrrdio_add_name(r, info, strlen(info), err);
}

/* Reads and splits the header: the Teem text, the data file field, the
 * offset of attached data. */
static pvr_status nrrdio_header(nrrdio *r, pvr_err *err)
{
    size_t pos = 0, b, e;
    int got, lineno = 1, list = 0;
    pvr_status st;
    char shown[44];

    if ((st = nrrdio_more(r, err))) return st;
    /* The whole magic line, NRRD0001..NRRD0005 and its newline: with
     * anything else Teem falls back to its plain-text format reader. */
    if (r->len < 9 || memcmp(r->buf, "NRRD000", 7) != 0 || r->buf[7] < '1' || r->buf[7] > '5' ||
        !(r->buf[8] == '\n' || (r->len >= 10 && r->buf[8] == '\r' && r->buf[9] == '\n')))
        return pvr_err_set(err, PVR_EFORMAT, "%s: not a NRRD file (no \"NRRD000x\" magic)%s", r->path,
                           r->len == 0 ? ": file is empty" : "");
    if ((st = nrrdio_line(r, &pos, &b, &e, &got, err))) return st;
    if ((st = nrrdio_teem_add(r, r->buf + b, e - b, err))) return st;
    r->data_off = -1;
    for (;;) {
        const char *line;
        size_t n;
        if ((st = nrrdio_line(r, &pos, &b, &e, &got, err))) return st;
        if (!got) break;
        lineno++;
        line = r->buf + b;
        n = e - b;
        if (list) { /* every further line names a data file */
            while (n && (line[n - 1] == ' ' || line[n - 1] == '\t')) n--;
            if (n && (st = nrrdio_add_name(r, line, n, err))) return st;
            continue;
        }
        if (n == 0) { /* the blank line: attached data follows */
            r->data_off = (off_t)pos;
            break;
        }
        if (line[0] == '#') continue; /* a comment */
        {
            /* Teem's rule: the identifier ends at the first ": ". */
            const char *colon = NULL;
            size_t i;
            for (i = 0; i + 1 < n; i++)
                if (line[i] == ':' && line[i + 1] == ' ') {
                    colon = line + i;
                    break;
                }
            if (colon && (size_t)(colon - line) < 64) {
                char ident[64];
                memcpy(ident, line, (size_t)(colon - line));
                ident[colon - line] = '\0';
                if (airEnumVal(nrrdField, ident) == nrrdField_data_file) {
                    char *info = nrrdio_strndup(colon + 2, n - (size_t)(colon + 2 - line));
                    char *p, *q;
                    if (!info) return pvr_err_set(err, PVR_ENOMEM, "%s: out of memory", r->path);
                    for (p = info; *p == ' ' || *p == '\t'; p++) {}
                    for (q = p + strlen(p); q > p && (q[-1] == ' ' || q[-1] == '\t'); q--) {}
                    *q = '\0';
                    st = nrrdio_data_file(r, p, lineno, &list, err);
                    free(info);
                    if (st) return st;
                    continue;
                }
            }
        }
        /* Teem, reading from a string, ends the header at a line of one
         * character; in a file that line is an error. Say so ourselves. */
        if (n < 2)
            return pvr_err_set(err, PVR_EFORMAT, "%s: header line %d ('%s') is not a NRRD field", r->path, lineno,
                               nrrdio_show(line, n, shown));
        if ((st = nrrdio_teem_add(r, line, n, err))) return st;
    }
    if (!r->have_df && r->data_off < 0)
        return pvr_err_set(err, PVR_EFORMAT,
                           "%s: the header ends without a blank line and names no \"data file\": there is no data",
                           r->path);
    if (r->df == DF_LIST && r->nsrc == 0)
        return pvr_err_set(err, PVR_EFORMAT, "%s: \"data file: LIST\" is followed by no file names", r->path);
    return PVR_OK;
}

/* --- step 3: where the data files are, and may they be read -------------- */

/* The folder of the header path ("." when it has none). */
static char *nrrdio_dir(const char *path)
{
    const char *s = strrchr(path, '/');
    if (!s) return nrrdio_strndup(".", 1);
    if (s == path) return nrrdio_strndup("/", 1);
    return nrrdio_strndup(path, (size_t)(s - path));
}

/* Data file i's name from the template. */
static pvr_status nrrdio_tpl_names(nrrdio *r, pvr_err *err)
{
    long k;
    pvr_status st;
    for (k = r->tpl_min; r->tpl_step > 0 ? k <= r->tpl_max : k >= r->tpl_max; k += r->tpl_step) {
        char num[32], *nm;
        size_t a = strlen(r->tpl_pre), c = strlen(r->tpl_post), b;
        /* Our own format string: the header only gives the width. */
        if (r->tpl_zero) snprintf(num, sizeof num, "%0*ld", r->tpl_width, k);
        else snprintf(num, sizeof num, "%*ld", r->tpl_width, k);
        b = strlen(num);
        nm = malloc(a + b + c + 1);
        if (!nm) return pvr_err_set(err, PVR_ENOMEM, "%s: out of memory", r->path);
        memcpy(nm, r->tpl_pre, a);
        memcpy(nm + a, num, b);
        memcpy(nm + a + b, r->tpl_post, c + 1);
        st = nrrdio_add_name(r, nm, a + b + c, err);
        free(nm);
        if (st) return st;
    }
    return PVR_OK;
}

/* Resolves every data file name to what we will open, confined to the
 * data root when there is one. */
static pvr_status nrrdio_resolve(nrrdio *r, const char *data_root, pvr_err *err)
{
    char *dir = NULL, shown[44];
    pvr_status st = PVR_OK;
    int i;
    if (data_root) {
        struct stat sb;
        r->root = realpath(data_root, NULL);
        if (!r->root)
            return pvr_err_set(err, errno == ENOENT ? PVR_ENOENT : PVR_EINVAL, "data root '%s': %s", data_root,
                               strerror(errno));
        if (stat(r->root, &sb) != 0 || !S_ISDIR(sb.st_mode))
            return pvr_err_set(err, PVR_EINVAL, "data root '%s' is not a directory", data_root);
    }
    dir = nrrdio_dir(r->path);
    if (!dir) return pvr_err_set(err, PVR_ENOMEM, "%s: out of memory", r->path);
    for (i = 0; i < r->nsrc && !st; i++) {
        nrrdio_src *s = &r->src[i];
        size_t dl = strlen(dir), nl = strlen(s->name);
        char *full;
        if (strcmp(s->name, "-") == 0) {
            st = pvr_err_set(err, PVR_EINVAL, "%s: data file '-' (standard input) is not supported", r->path);
            break;
        }
        if (r->root && s->name[0] == '/') {
            st = pvr_err_set(err, PVR_EINVAL,
                             "%s: data file '%s' is an absolute name; the data root %s allows only names relative to "
                             "the header",
                             r->path, nrrdio_show(s->name, nl, shown), r->root);
            break;
        }
        if (s->name[0] == '/') {
            full = nrrdio_strndup(s->name, nl);
        } else {
            full = malloc(dl + nl + 2);
            if (full) {
                memcpy(full, dir, dl);
                full[dl] = '/';
                memcpy(full + dl + 1, s->name, nl + 1);
            }
        }
        if (!full) {
            st = pvr_err_set(err, PVR_ENOMEM, "%s: out of memory", r->path);
            break;
        }
        if (r->root) {
            /* Symbolic links and ".." resolved: the real file must lie in
             * the root. We open that resolved name. */
            char *real = realpath(full, NULL);
            size_t rl = strlen(r->root);
            if (!real) {
                int e = errno;
                st = pvr_err_set(err, e == ENOENT || e == ENOTDIR ? PVR_ENOENT : PVR_EIO, "%s: data file '%s': %s",
                                 r->path, nrrdio_show(s->name, nl, shown), strerror(e));
                free(full);
                break;
            }
            if (!(strcmp(r->root, "/") == 0 ||
                  (strncmp(real, r->root, rl) == 0 && (real[rl] == '/' || real[rl] == '\0')))) {
                st = pvr_err_set(err, PVR_EINVAL, "%s: data file '%s' resolves to %s, outside the data root %s",
                                 r->path, nrrdio_show(s->name, nl, shown), real, r->root);
                free(real);
                free(full);
                break;
            }
            free(full);
            full = real;
        }
        s->open = full;
    }
    free(dir);
    return st;
}

/* Opens source i (pass 1 records it, pass 2 checks it is the same file). */
static pvr_status nrrdio_open_src(nrrdio *r, int i, int pass, FILE **f, char who[NRRDIO_WHO_MAX], pvr_err *err)
{
    nrrdio_src *s = &r->src[i];
    struct stat sb;
    pvr_status st;
    char shown[44];
    snprintf(who, NRRDIO_WHO_MAX, "%s: data file '%s'", r->path, nrrdio_show(s->name, strlen(s->name), shown));
    if ((st = pvri_io_open_regular(s->open, who, f, &sb, err))) return st;
#ifdef __linux__
    if (r->root) {
        /* The name was checked, the descriptor is what counts: a folder
         * swapped for a link between realpath and open shows here. */
        char proc[64], link[PATH_MAX + 1];
        ssize_t n;
        snprintf(proc, sizeof proc, "/proc/self/fd/%d", fileno(*f));
        n = readlink(proc, link, sizeof link - 1);
        if (n > 0) {
            link[n] = '\0';
            if (strcmp(link, s->open) != 0) {
                fclose(*f);
                *f = NULL;
                return pvr_err_set(err, PVR_EIO, "%s: changed while being opened (now %s)", who, link);
            }
        }
    }
#endif
    if (pass == 1) {
        s->dev = sb.st_dev;
        s->ino = sb.st_ino;
        s->size = sb.st_size;
    } else if (s->dev != sb.st_dev || s->ino != sb.st_ino || s->size != sb.st_size) {
        fclose(*f);
        *f = NULL;
        return pvr_err_set(err, PVR_EIO, "%s: changed while being read", who);
    }
    return PVR_OK;
}

/* --- step 4: decoders -------------------------------------------------- */

/* Skips `lines` lines (\n, \r\n or \r each). */
static pvr_status nrrdio_skip_lines(const char *who, FILE *f, unsigned lines, pvr_err *err)
{
    unsigned k;
    for (k = 0; k < lines; k++) {
        int c;
        while ((c = getc(f)) != EOF && c != '\n' && c != '\r') {}
        if (c == EOF)
            return pvr_err_set(err, ferror(f) ? PVR_EIO : PVR_ETRUNCATED, "%s: ends while skipping line %u of %u",
                               who, k + 1, lines);
        if (c == '\r') {
            c = getc(f);
            if (c != '\n' && c != EOF) ungetc(c, f);
        }
    }
    return PVR_OK;
}

/*
 * Inflates the gzip stream at f's position to its end (concatenated members
 * followed, as gzread does; bytes after the last member ignored, as gzread
 * does), proving it intact (zlib checks each member's CRC and length) and
 * exactly `skip` + `need` bytes long. With out, bytes [skip, skip + need)
 * of the stream are stored there.
 */
static pvr_status nrrdio_gunzip(const char *who, FILE *f, size_t skip, unsigned char *out, size_t need,
                                pvr_err *err)
{
    unsigned char in[16384], tmp[65536];
    unsigned long long total = 0, want = (unsigned long long)skip + need;
    z_stream zs;
    pvr_status st = PVR_OK;
    int zr = Z_OK, started = 0;

    memset(&zs, 0, sizeof zs);
    if (inflateInit2(&zs, 16 + MAX_WBITS) != Z_OK)
        return pvr_err_set(err, PVR_ENOMEM, "%s: cannot initialise zlib", who);
    for (;;) {
        size_t produced, b0;
        if (zs.avail_in == 0) {
            size_t n = fread(in, 1, sizeof in, f);
            if (n == 0) {
                if (ferror(f)) st = pvr_err_set(err, PVR_EIO, "%s: read error in gzip data", who);
                break;
            }
            zs.next_in = in;
            zs.avail_in = (uInt)n;
        }
        if (zr == Z_STREAM_END) {
            if (zs.avail_in >= 2 && zs.next_in[0] == 0x1f && zs.next_in[1] == 0x8b) {
                inflateReset(&zs);
                zr = Z_OK;
            } else {
                break;
            }
        }
        started = 1;
        /* Straight into the volume while inside [skip, want); through tmp
         * for the skipped bytes and anything past the end (counted only). */
        if (out && total >= skip && total < want) {
            size_t room = (size_t)(want - total);
            zs.next_out = out + (size_t)(total - skip);
            zs.avail_out = room > (1u << 30) ? (1u << 30) : (uInt)room;
        } else {
            zs.next_out = tmp;
            zs.avail_out = sizeof tmp;
            if (total < skip && skip - total < sizeof tmp) zs.avail_out = (uInt)(skip - total);
        }
        b0 = zs.avail_out;
        zr = inflate(&zs, Z_NO_FLUSH);
        produced = b0 - zs.avail_out;
        total += produced;
        if (zr == Z_NEED_DICT || zr == Z_DATA_ERROR) {
            st = pvr_err_set(err, PVR_EFORMAT, "%s: corrupt gzip data (%s)", who, zs.msg ? zs.msg : "bad stream");
            break;
        }
        if (zr == Z_MEM_ERROR) {
            st = pvr_err_set(err, PVR_ENOMEM, "%s: zlib out of memory", who);
            break;
        }
        if (total > want) {
            /* Keep counting for the message, but not forever: a stream
             * longer than needed is refused either way. */
            if (total > want + (64u << 20)) break;
        }
        /* Z_BUF_ERROR: no progress with the current input; more input is
         * read at the top of the loop. */
    }
    inflateEnd(&zs);
    if (st) return st;
    if (total > want)
        return pvr_err_set(err, PVR_EFORMAT, "%s: gzip data holds %s%llu bytes; the header describes %llu", who,
                           zr == Z_STREAM_END ? "" : "more than ", total, want);
    if (!started || zr != Z_STREAM_END)
        return pvr_err_set(err, PVR_ETRUNCATED, "%s: gzip data is truncated (stream ends after %llu bytes)", who,
                           total);
    if (total < want)
        return pvr_err_set(err, PVR_ETRUNCATED, "%s: gzip data holds %llu bytes; the header needs %llu", who, total,
                           want);
    return PVR_OK;
}

static int nrrdio_hexval(int c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

static int nrrdio_space(int c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\v' || c == '\f'; }

/* Hex data: two digits a byte, blanks anywhere, only blanks after. */
static pvr_status nrrdio_hex(const char *who, FILE *f, unsigned char *out, size_t need, pvr_err *err)
{
    size_t i = 0;
    long long off = 0;
    int c, hi = -1;
    while (i < need) {
        int v;
        c = getc(f);
        off++;
        if (c == EOF)
            return pvr_err_set(err, ferror(f) ? PVR_EIO : PVR_ETRUNCATED, "%s: hex data ends after %zu of %zu bytes",
                               who, i, need);
        if (nrrdio_space(c)) continue;
        if ((v = nrrdio_hexval(c)) < 0)
            return pvr_err_set(err, PVR_EFORMAT, "%s: hex data: byte 0x%02x at data offset %lld is not a hex digit",
                               who, (unsigned)c, off - 1);
        if (hi < 0) {
            hi = v;
        } else {
            out[i++] = (unsigned char)(hi << 4 | v);
            hi = -1;
        }
    }
    while ((c = getc(f)) != EOF)
        if (!nrrdio_space(c))
            return pvr_err_set(err, PVR_EFORMAT, "%s: hex data holds more than the %zu bytes the header describes", who,
                               need);
    return ferror(f) ? pvr_err_set(err, PVR_EIO, "%s: read error", who) : PVR_OK;
}

static int nrrdio_asep(int c) { return nrrdio_space(c) || c == ','; }

/* ASCII data: n values of type t separated by blanks or commas, each at
 * most NRRDIO_TOKEN_MAX characters and exactly a number of the type's
 * range; only separators after the last. */
static pvr_status nrrdio_ascii(const char *who, FILE *f, pvr_voxel_type t, void *out, size_t n, pvr_err *err)
{
    char tok[NRRDIO_TOKEN_MAX + 1], shown[44];
    size_t i;
    int c;
    for (i = 0; i < n; i++) {
        size_t k = 0;
        char *end;
        while ((c = getc(f)) != EOF && nrrdio_asep(c)) {}
        if (c == EOF)
            return pvr_err_set(err, ferror(f) ? PVR_EIO : PVR_ETRUNCATED,
                               "%s: ascii data ends after %zu of %zu values", who, i, n);
        for (; c != EOF && !nrrdio_asep(c); c = getc(f)) {
            if (k == NRRDIO_TOKEN_MAX)
                return pvr_err_set(err, PVR_EFORMAT, "%s: ascii value %zu of %zu is longer than %d characters", who,
                                   i + 1, n, NRRDIO_TOKEN_MAX);
            tok[k++] = (char)c;
        }
        tok[k] = '\0';
        errno = 0;
        if (t == PVR_FLOAT32) {
            float v = strtof(tok, &end);
            if (end != tok + k || end == tok || (errno == ERANGE && isinf(v)))
                return pvr_err_set(err, PVR_EFORMAT, "%s: ascii value %zu of %zu ('%s') is not a float32 number", who,
                                   i + 1, n, nrrdio_show(tok, k, shown));
            ((float *)out)[i] = v;
        } else {
            static const long lo[3] = {0, -32768, 0}, hi[3] = {255, 32767, 65535};
            long v = strtol(tok, &end, 10);
            if (end != tok + k || end == tok || errno == ERANGE || v < lo[t] || v > hi[t])
                return pvr_err_set(err, PVR_EFORMAT, "%s: ascii value %zu of %zu ('%s') is not a %s number (%ld..%ld)",
                                   who, i + 1, n, nrrdio_show(tok, k, shown), pvr_voxel_type_name(t), lo[t], hi[t]);
            if (t == PVR_UINT8) ((unsigned char *)out)[i] = (unsigned char)v;
            else if (t == PVR_INT16) ((int16_t *)out)[i] = (int16_t)v;
            else ((uint16_t *)out)[i] = (uint16_t)v;
        }
    }
    while ((c = getc(f)) != EOF)
        if (!nrrdio_asep(c))
            return pvr_err_set(err, PVR_EFORMAT, "%s: ascii data holds more than the %zu values the header describes",
                               who, n);
    return ferror(f) ? pvr_err_set(err, PVR_EIO, "%s: read error", who) : PVR_OK;
}

/* Positions f at source i's data: the attached offset, line skip, and (for
 * the uncompressed encodings) byte skip. *avail: bytes from there to the
 * end of the file. */
static pvr_status nrrdio_seek(nrrdio *r, const NrrdIoState *nio, int attached, FILE *f, off_t size, size_t piece,
                              const char *who, unsigned long long *avail, pvr_err *err)
{
    pvr_status st;
    off_t pos;
    if (fseeko(f, attached ? r->data_off : 0, SEEK_SET) != 0)
        return pvr_err_set(err, PVR_EIO, "%s: cannot seek: %s", who, strerror(errno));
    if ((st = nrrdio_skip_lines(who, f, nio->lineSkip, err))) return st;
    pos = ftello(f);
    if (pos < 0) return pvr_err_set(err, PVR_EIO, "%s: cannot tell the position: %s", who, strerror(errno));
    if (nio->encoding == nrrdEncodingGzip) {
        if (nio->byteSkip < 0)
            return pvr_err_set(err, PVR_EFORMAT, "%s: byte skip %ld is only valid with raw encoding", who,
                               nio->byteSkip);
    } else if (nio->byteSkip >= 0) {
        if ((unsigned long long)nio->byteSkip > (unsigned long long)(size - pos))
            return pvr_err_set(err, PVR_ETRUNCATED, "%s: byte skip %ld goes past the end of the file", who,
                               nio->byteSkip);
        pos += (off_t)nio->byteSkip;
    } else if (nio->encoding == nrrdEncodingRaw) {
        /* -1: the data are the last bytes; -1 - k: k more bytes follow. */
        unsigned long long back = (unsigned long long)(-(nio->byteSkip + 1));
        if ((unsigned long long)(size - pos) < back + piece)
            return pvr_err_set(err, PVR_ETRUNCATED, "%s: holds %llu bytes after the header; byte skip %ld needs %llu",
                               who, (unsigned long long)(size - pos), nio->byteSkip, back + piece);
        pos = size - (off_t)back - (off_t)piece;
        size = pos + (off_t)piece;
    } else {
        return pvr_err_set(err, PVR_EFORMAT, "%s: byte skip %ld is only valid with raw encoding", who, nio->byteSkip);
    }
    if (fseeko(f, pos, SEEK_SET) != 0) return pvr_err_set(err, PVR_EIO, "%s: cannot seek: %s", who, strerror(errno));
    *avail = size > pos ? (unsigned long long)(size - pos) : 0;
    return PVR_OK;
}

/* Pass 1 (out NULL): checks source i can supply `piece` bytes; pass 2:
 * reads them into out. */
static pvr_status nrrdio_piece(nrrdio *r, const NrrdIoState *nio, pvr_voxel_type type, int i, unsigned char *out,
                               size_t piece, pvr_err *err)
{
    char who[NRRDIO_WHO_MAX];
    FILE *f = NULL;
    unsigned long long avail = 0;
    off_t size;
    pvr_status st;
    int attached = r->nsrc == 0;
    size_t vs = pvr_voxel_size(type);

    if (attached) {
        snprintf(who, sizeof who, "%s", r->path);
        f = r->hf;
        size = r->hsb.st_size;
        if (out) { /* the header file, checked again */
            struct stat sb;
            if (fstat(fileno(f), &sb) != 0 || sb.st_size != size || sb.st_ino != r->hsb.st_ino)
                return pvr_err_set(err, PVR_EIO, "%s: changed while being read", who);
        }
        clearerr(f);
    } else {
        if ((st = nrrdio_open_src(r, i, out ? 2 : 1, &f, who, err))) return st;
        size = r->src[i].size;
    }
    if ((st = nrrdio_seek(r, nio, attached, f, size, piece, who, &avail, err))) goto done;
    if (nio->encoding == nrrdEncodingRaw) {
        if (avail < piece) {
            st = pvr_err_set(err, PVR_ETRUNCATED, "%s: header says %zu raw bytes of data, the file has %llu", who,
                             piece, avail);
        } else if (avail > piece) {
            st = pvr_err_set(err, PVR_EFORMAT,
                             "%s: %llu bytes follow the %zu bytes of raw data the header describes (wrong sizes, "
                             "type or byte skip?)",
                             who, avail - piece, piece);
        } else if (out && fread(out, 1, piece, f) != piece) {
            st = pvr_err_set(err, ferror(f) ? PVR_EIO : PVR_ETRUNCATED, "%s: raw data ends early", who);
        }
    } else if (nio->encoding == nrrdEncodingGzip) {
        st = nrrdio_gunzip(who, f, (size_t)nio->byteSkip, out, piece, err);
    } else if (nio->encoding == nrrdEncodingHex) {
        if (avail < 2ull * piece)
            st = pvr_err_set(err, PVR_ETRUNCATED, "%s: header says %zu bytes of hex data (%llu digits), the file has %llu bytes",
                             who, piece, 2ull * piece, avail);
        else if (out)
            st = nrrdio_hex(who, f, out, piece, err);
    } else { /* ascii */
        if (avail < piece / vs)
            st = pvr_err_set(err, PVR_ETRUNCATED, "%s: header says %zu ascii values, the file has only %llu bytes", who,
                             piece / vs, avail);
        else if (out)
            st = nrrdio_ascii(who, f, type, out, piece / vs, err);
    }
done:
    if (f && f != r->hf) fclose(f);
    return st;
}

/* --- checks on Teem's view of the header ----------------------------------- */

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

/* Type, dimension, kinds, sizes (io.h limits), spacing and origin. */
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

/* How many data files the header's sizes ask for (Teem's rule), and the
 * bytes each holds. */
static pvr_status nrrdio_pieces(nrrdio *r, const int dims[3], size_t bytes, size_t *piece, pvr_err *err)
{
    unsigned d = r->subdim ? r->subdim : 2;
    size_t want = 1;
    unsigned a;
    if (r->nsrc <= 1 && r->df != DF_LIST && r->df != DF_TEMPLATE) {
        *piece = bytes;
        return PVR_OK;
    }
    if (d < 3) {
        for (a = d; a < 3; a++) want *= (size_t)dims[a];
        if (want != (size_t)r->nsrc)
            return pvr_err_set(err, PVR_EFORMAT, "%s: the sizes ask for %zu data files (of %u-D pieces); the header names %d",
                               r->path, want, d, r->nsrc);
    } else if ((size_t)r->nsrc > (size_t)dims[2] || (size_t)dims[2] % (size_t)r->nsrc) {
        return pvr_err_set(err, PVR_EFORMAT, "%s: %d data files of 3-D slabs do not divide the %d slices of axis 2",
                           r->path, r->nsrc, dims[2]);
    }
    *piece = bytes / (size_t)r->nsrc;
    return PVR_OK;
}

/* A header opened and checked: what every reader here starts from. */
typedef struct nrrdio_hdr {
    Nrrd *n;
    NrrdIoState *nio;
    pvr_voxel_type type;
    int dims[3];
    double sp[3], org[3];
    size_t bytes, piece;
} nrrdio_hdr;

static void nrrdio_hdr_free(nrrdio_hdr *h)
{
    if (h->nio) nrrdIoStateNix(h->nio);
    if (h->n) nrrdNuke(h->n);
}

/* Steps 1-2 and the header checks of step 3: the header read and split,
 * Teem's parse, type / geometry / encoding, the data file names and how
 * many bytes each holds. Nothing about the data files themselves yet. */
static pvr_status nrrdio_begin(const char *path, const pvr_read_opts *opts, nrrdio *r, nrrdio_hdr *h, pvr_err *err)
{
    int i, verbose;
    pvr_status st;
    const char *data_root = opts ? opts->data_root : NULL;
    memset(r, 0, sizeof *r);
    memset(h, 0, sizeof *h);
    if (!path || !*path) return pvr_err_set(err, PVR_EINVAL, "nrrd: empty path");
    /* Teem reads "-" as stdin; a library call must not. */
    if (strcmp(path, "-") == 0) return pvr_err_set(err, PVR_EINVAL, "nrrd: '-' (stdin) is not a file");
    if (data_root && !*data_root) return pvr_err_set(err, PVR_EINVAL, "%s: the data root is an empty name", path);
    r->path = path;
    if ((st = pvri_io_open_regular(path, path, &r->hf, &r->hsb, err))) return st;

    /* 1-2: the header, split; Teem parses all of it but "data file". */
    if ((st = nrrdio_header(r, err))) return st;
    h->n = nrrdNew();
    h->nio = nrrdIoStateNew();
    if (!h->n || !h->nio) return pvr_err_set(err, PVR_ENOMEM, "%s: out of memory", path);
    nrrdIoStateSet(h->nio, nrrdIoStateSkipData, AIR_TRUE);
    verbose = nrrdStateVerboseIO;
    nrrdStateVerboseIO = 0;
    i = nrrdStringRead(h->n, r->teem, h->nio);
    nrrdStateVerboseIO = verbose;
    if (i) return nrrdio_biff(path, PVR_EFORMAT, err);
    {
        /* From a string Teem does not insist on the required fields. */
        static const int req[4] = {nrrdField_type, nrrdField_dimension, nrrdField_sizes, nrrdField_encoding};
        for (i = 0; i < 4; i++)
            if (!h->nio->seen[req[i]])
                return pvr_err_set(err, PVR_EFORMAT, "%s: the header has no \"%s\" field", path,
                                   airEnumStr(nrrdField, req[i]));
    }
    if ((st = nrrdio_check_header(path, h->n, &h->type, h->dims, h->sp, h->org, &h->bytes, err))) return st;
    if (h->nio->encoding != nrrdEncodingRaw && h->nio->encoding != nrrdEncodingGzip &&
        h->nio->encoding != nrrdEncodingHex && h->nio->encoding != nrrdEncodingAscii)
        return pvr_err_set(err, PVR_EFORMAT,
                           "%s: encoding '%s' is not supported (raw, gzip, hex and ascii are); convert with "
                           "`unu save -f nrrd -e gzip -i %s -o out.nrrd`",
                           path, h->nio->encoding ? h->nio->encoding->name : "?", path);

    /* 3 (the header's part): the data file names and their sizes. */
    if (r->df == DF_TEMPLATE && (st = nrrdio_tpl_names(r, err))) return st;
    return nrrdio_pieces(r, h->dims, h->bytes, &h->piece, err);
}

/* 1 when the data are raw in one file (attached or detached): readable by box. */
static int nrrdio_boxable(const nrrdio *r, const nrrdio_hdr *h)
{
    return h->nio->encoding == nrrdEncodingRaw && r->nsrc <= 1 && r->df != DF_LIST && r->df != DF_TEMPLATE;
}

static void nrrdio_info_fill(const nrrdio *r, const nrrdio_hdr *h, pvr_nrrd_info *info)
{
    int a;
    if (!info) return;
    memset(info, 0, sizeof *info);
    info->type = h->type;
    for (a = 0; a < 3; a++) {
        info->dims[a] = h->dims[a];
        info->spacing[a] = h->sp[a];
        info->origin[a] = h->org[a];
    }
    info->boxable = nrrdio_boxable(r, h);
}

pvr_status pvr_volume_read_nrrd_opts(const char *path, const pvr_read_opts *opts, pvr_volume **out, pvr_err *err)
{
    nrrdio r;
    nrrdio_hdr h;
    pvr_volume *v = NULL;
    int i;
    pvr_status st;

    if (!out) return pvr_err_set(err, PVR_EINVAL, "nrrd: no output pointer");
    *out = NULL;
    if ((st = nrrdio_begin(path, opts, &r, &h, err))) goto done;

    /* 3: where the data is, whether it may be read, and whether it fits. */
    if ((st = pvri_io_check_memory(path, h.bytes, opts ? opts->max_bytes : 0, err))) goto done;
    if (r.nsrc && (st = nrrdio_resolve(&r, opts ? opts->data_root : NULL, err))) goto done;
    for (i = 0; i < (r.nsrc ? r.nsrc : 1); i++)
        if ((st = nrrdio_piece(&r, h.nio, h.type, i, NULL, h.piece, err))) goto done;

    /* 4: the data, straight into the volume. */
    if ((st = pvr_volume_create(h.type, h.dims, h.sp, h.org, &v, err))) goto done;
    for (i = 0; i < (r.nsrc ? r.nsrc : 1); i++)
        if ((st = nrrdio_piece(&r, h.nio, h.type, i, (unsigned char *)pvr_volume_data(v) + (size_t)i * h.piece,
                               h.piece, err)))
            goto done;
    if (h.nio->encoding != nrrdEncodingAscii && pvr_voxel_size(h.type) > 1 && h.nio->endian != airEndianUnknown &&
        h.nio->endian != airMyEndian())
        pvri_io_swap(pvr_volume_data(v), h.bytes / pvr_voxel_size(h.type), pvr_voxel_size(h.type));
    pvr_volume_touch(v);
    *out = v;
    v = NULL;
done:
    nrrdio_hdr_free(&h);
    nrrdio_free(&r);
    pvr_volume_destroy(v);
    return st;
}

pvr_status pvr_volume_nrrd_info(const char *path, const pvr_read_opts *opts, pvr_nrrd_info *info, pvr_err *err)
{
    nrrdio r;
    nrrdio_hdr h;
    pvr_status st;
    if (!info) return pvr_err_set(err, PVR_EINVAL, "nrrd: no output pointer");
    memset(info, 0, sizeof *info);
    if (!(st = nrrdio_begin(path, opts, &r, &h, err))) nrrdio_info_fill(&r, &h, info);
    nrrdio_hdr_free(&h);
    nrrdio_free(&r);
    return st;
}

pvr_status pvr_volume_read_nrrd_box(const char *path, const pvr_read_opts *opts, const int lo[3], const int hi[3],
                                    void *dst, const ptrdiff_t stride[3], pvr_nrrd_info *info, pvr_err *err)
{
    nrrdio r;
    nrrdio_hdr h;
    pvr_status st;
    FILE *f = NULL;
    unsigned char *row = NULL;
    char who[NRRDIO_WHO_MAX];
    unsigned long long avail = 0;
    off_t size, pos;
    size_t es, nrow;
    ptrdiff_t sd[3];
    int a, j, k, swap;

    if (info) memset(info, 0, sizeof *info);
    if (!lo || !hi || !dst) return pvr_err_set(err, PVR_EINVAL, "nrrd box: NULL box or destination");
    if ((st = nrrdio_begin(path, opts, &r, &h, err))) goto done;
    nrrdio_info_fill(&r, &h, info);
    if (!nrrdio_boxable(&r, &h)) {
        st = pvr_err_set(err, PVR_ENOTSUP,
                         "%s: %s data cannot be read by box (only raw encoding in one attached or detached file "
                         "can); read it whole with pvr_volume_read_nrrd",
                         path,
                         h.nio->encoding == nrrdEncodingGzip    ? "gzip"
                         : h.nio->encoding == nrrdEncodingHex   ? "hex"
                         : h.nio->encoding == nrrdEncodingAscii ? "ascii"
                                                                : "multi-file");
        goto done;
    }
    for (a = 0; a < 3; a++)
        if (lo[a] > hi[a] || lo[a] < 0 || hi[a] >= h.dims[a]) {
            st = pvr_err_set(err, PVR_ERANGE, "%s: box %d..%d along %c is %s the volume's 0..%d", path, lo[a], hi[a],
                             "xyz"[a], lo[a] > hi[a] ? "empty (lo > hi) in" : "outside", h.dims[a] - 1);
            goto done;
        }
    es = pvr_voxel_size(h.type);
    nrow = (size_t)(hi[0] - lo[0] + 1);
    if (stride) {
        memcpy(sd, stride, sizeof sd);
    } else {
        sd[0] = (ptrdiff_t)es;
        sd[1] = (ptrdiff_t)(es * nrow);
        sd[2] = sd[1] * (ptrdiff_t)(hi[1] - lo[1] + 1);
    }
    /* The data source: confined, a regular file, exactly the right size. */
    if (r.nsrc && (st = nrrdio_resolve(&r, opts ? opts->data_root : NULL, err))) goto done;
    if ((st = nrrdio_piece(&r, h.nio, h.type, 0, NULL, h.piece, err))) goto done;
    if (r.nsrc == 0) {
        struct stat sb;
        snprintf(who, sizeof who, "%s", r.path);
        f = r.hf;
        size = r.hsb.st_size;
        if (fstat(fileno(f), &sb) != 0 || sb.st_size != size || sb.st_ino != r.hsb.st_ino) {
            st = pvr_err_set(err, PVR_EIO, "%s: changed while being read", who);
            goto done;
        }
        clearerr(f);
    } else {
        if ((st = nrrdio_open_src(&r, 0, 2, &f, who, err))) goto done;
        size = r.src[0].size;
    }
    if ((st = nrrdio_seek(&r, h.nio, r.nsrc == 0, f, size, h.piece, who, &avail, err))) goto done;
    if (avail != h.piece) { /* nrrdio_piece proved it; the file moved under us */
        st = pvr_err_set(err, PVR_EIO, "%s: changed while being read", who);
        goto done;
    }
    if ((pos = ftello(f)) < 0) {
        st = pvr_err_set(err, PVR_EIO, "%s: cannot tell the position: %s", who, strerror(errno));
        goto done;
    }
    if (!(row = malloc(nrow * es))) {
        st = pvr_err_set(err, PVR_ENOMEM, "%s: out of memory", path);
        goto done;
    }
    swap = es > 1 && h.nio->endian != airEndianUnknown && h.nio->endian != airMyEndian();
    for (k = lo[2]; k <= hi[2]; k++)
        for (j = lo[1]; j <= hi[1]; j++) {
            off_t at = pos + (off_t)((((size_t)k * (size_t)h.dims[1] + (size_t)j) * (size_t)h.dims[0] +
                                      (size_t)lo[0]) * es);
            size_t got = 0, i;
            unsigned char *d = (unsigned char *)dst + (ptrdiff_t)(k - lo[2]) * sd[2] + (ptrdiff_t)(j - lo[1]) * sd[1];
            while (got < nrow * es) {
                ssize_t n = pread(fileno(f), row + got, nrow * es - got, at + (off_t)got);
                if (n < 0 && errno == EINTR) continue;
                if (n <= 0) {
                    st = pvr_err_set(err, n < 0 ? PVR_EIO : PVR_ETRUNCATED, "%s: reading row y %d z %d: %s", who, j,
                                     k, n < 0 ? strerror(errno) : "the file ends early");
                    goto done;
                }
                got += (size_t)n;
            }
            if (swap) pvri_io_swap(row, nrow, es);
            if (sd[0] == (ptrdiff_t)es) memcpy(d, row, nrow * es);
            else
                for (i = 0; i < nrow; i++) memcpy(d + (ptrdiff_t)i * sd[0], row + i * es, es);
        }
done:
    if (f && f != r.hf) fclose(f);
    free(row);
    nrrdio_hdr_free(&h);
    nrrdio_free(&r);
    return st;
}

pvr_status pvr_volume_read_nrrd(const char *path, pvr_volume **out, pvr_err *err)
{
    return pvr_volume_read_nrrd_opts(path, NULL, out, err);
}
