/*
 * composite.h - internal interface between lib/composite.c (registry,
 * wrappers, the piece wire format) and the strategies in
 * lib/composite/<name>.c.
 */
#ifndef PVRI_COMPOSITE_H
#define PVRI_COMPOSITE_H

#include "pvri.h"
#include "pvr/composite.h"

#include "tags.h" /* PVRI_TAG_COMPOSITE, _DIRECT, _BSWAP, _RADIXK, _FOLD, _DONE, _GATHER */

typedef struct pvri_comp {
    const pvr_composite_job *job;
    pvr_transport *t;
    int rank, p;
    unsigned flags;      /* PVR_COMPOSITE_* of the job */
    int *order;          /* p ranks, front to back */
    int *pos;            /* pos[rank] = place in order */
    pvr_image *img;
    pvr_composite_stats st;
    pvr_err *err;
    pvr_scratch *scratch;  /* the job's, or own_scratch */
    pvr_scratch own_scratch;
    /* In-place pieces (PVRI_PIECE_WINDOW): done_to[r] = we read rank r's
     * image and owe it a DONE; done_from[r] = r may be reading ours. NULL
     * in the gather, which releases everyone with one broadcast. */
    unsigned char *done_to, *done_from;
    const char *param; /* what follows "name:" in the strategy's name, or NULL */
    float ert;         /* the job's ert as a threshold, 2 when off */
} pvri_comp;

/* Where received pixels go: pixel (x, y) at px + 4 ((y - y0) width + x);
 * active (may be NULL) grows by what is blended. */
typedef struct pvri_dst {
    float *px;
    int width, y0;
    pvr_rect *active;
    float ert; /* early termination across bricks: where the front part's
                  alpha reaches it the back part is dropped; > 1 = off */
} pvri_dst;

/* One row of the strategy table (composite.c): a strategy is its ops and
 * one entry in that table; names, codes and messages come from it. */
typedef struct pvri_compositor_ops {
    const char *name;
    unsigned needs_caps;   /* PVR_CAP_* the transport must have (pvr_composite
                              refuses others with PVR_ENOTSUP) */
    pvr_status (*composite)(pvri_comp *c, pvr_rect *piece);
    const char *params;    /* the "name:PARAM" forms it takes, for messages
                              ("K, AxB..."); NULL: none */
} pvri_compositor_ops;

/* "serial, direct-send, ..." from the table, with the parameter forms. */
const char *pvri_compositor_list(void);

extern const pvri_compositor_ops pvri_serial_ops, pvri_direct_ops, pvri_bswap_ops, pvri_radixk_ops;

/* The cost model (model.c): alpha seconds a message, beta seconds a
 * byte, gamma seconds a blended pixel. pvri_model_time is the busiest
 * rank's time for a strategy (any registered name) over p ranks on an image
 * of n pixels of b bytes each on the wire, the gather included; best is
 * the one of "auto"'s candidates with the least time. */
typedef struct pvri_model {
    double alpha, beta, gamma;
} pvri_model;
void pvri_model_default(pvri_model *m);
double pvri_model_time(const pvri_model *m, const char *name, int p, double n, double b);
const char *pvri_model_best(const pvri_model *m, int p, double n, double b);

/* A strategy as one integer (the frame's update header carries it): its
 * index in pvr_compositor_names(), plus PVRI_COMP_CODE_PARAM * K for
 * "radix-k:K". -1 for an unknown name or one no code holds (radix-k:AxB..).
 * decode gives the name back (in buf when it has a parameter), or NULL. */
#define PVRI_COMP_CODE_PARAM 64
int pvri_compositor_code(const char *name);
const char *pvri_compositor_decode(int code, char *buf, size_t n);

/* radix-k (radixk.c): parses "K" or "AxBx..." (NULL or "": the default
 * aim); -1 when malformed. With AxB.. *m gets the groups into k, else 0
 * and *target the aim. */
int pvri_radixk_parse(const char *param, int *target, int *k, int *m);
/* p's groups for an aim of at most target per group; returns how many. */
int pvri_radixk_factor(int p, int target, int *k);
void pvri_radixk_split(pvr_rect region, int n, pvr_rect *parts);

/* --- pieces: a rectangle of pixels on the wire ---------------------------
 * All fields are little-endian uint32/int32, every offset a multiple of 4.
 *
 * Header (PVRI_PIECE_HDR bytes): format word (PVRI_PIECE_MAGIC | kind), then
 * the rectangle x0, y0, x1, y1 (int32, half-open; all 0 when empty).
 *
 * kind PVRI_PIECE_DENSE: the rectangle's RGBA float pixels row by row.
 *
 * kind PVRI_PIECE_SPARSE: for each row y0 .. y1-1 of the rectangle:
 *     u32 nruns, then nruns runs, each
 *         u32 start (column relative to x0), u32 length (>= 1),
 *         length RGBA float pixels;
 *   runs lie inside the row, sorted and not overlapping. Pixels outside the
 *   runs are empty (all four channels 0), which both over directions leave
 *   the destination unchanged for, so a sparse piece blends to the same
 *   bits as its dense form. The runs are written in one pass and blended
 *   where they lie, never expanded.
 *
 * kind PVRI_PIECE_WINDOW: the header alone. The pixels of the rectangle
 *   are in the sender's shared image (pvr_image_create_shared) at their
 *   place, to be read there by the receiver through the transport's
 *   load/store window; the receiver owes the sender a PVRI_TAG_DONE message
 *   once it has read them. Only pvri_piece_check with a load/store transport
 *   accepts it; pvri_piece_validate (a piece on its own) does not.
 *
 * A packer chooses per piece: sparse only when a row sample predicts it at
 * most 90% of the dense size (a dense piece costs only the sample), and it
 * falls back to dense as soon as the sparse form would reach the dense
 * size, so a piece is never larger than pvri_piece_bytes(rect).
 */
#define PVRI_PIECE_HDR 20
#define PVRI_PIECE_MAGIC 0x50560000u /* "PV" in the high half */
#define PVRI_PIECE_DENSE 0u
#define PVRI_PIECE_SPARSE 1u
#define PVRI_PIECE_WINDOW 2u
/* In the format word of a dense or sparse piece: a chunk of a streamed
 * piece, another chunk of the same piece follows (see "Streams" below). */
#define PVRI_PIECE_MORE 0x100u
/* In the format word of a dense or sparse piece: its pixels' wire format
 * (PVR_COMPOSITE_WIRE_*): 0 float32 (16 bytes a pixel), PVRI_PIECE_F16
 * (binary16, little-endian, 8 bytes), PVRI_PIECE_U8 (4 bytes, k/255); a
 * sparse run of l pixels carries l times that. */
#define PVRI_PIECE_WIRE 0x600u
#define PVRI_PIECE_F16 0x200u
#define PVRI_PIECE_U8 0x400u
size_t pvri_wire_px_bytes(unsigned wire);
/* n pixels through the wire format and back (tests: the exact loss). */
void pvri_wire_round_trip(float *px, size_t n, unsigned wire);

/* Bytes of the dense form of r: the most any piece of r takes. */
size_t pvri_piece_bytes(pvr_rect r);

/*
 * Packs img's pixels inside r into buf, which must hold pvri_piece_bytes(r)
 * bytes; sparse when allowed and smaller. Returns the bytes written;
 * *pixels (may be NULL) gets the pixels carried (every pixel of a dense
 * piece, the non-empty ones of a sparse piece) and *sparse (may be NULL)
 * whether the sparse form was chosen.
 */
size_t pvri_piece_pack(const pvr_image *img, pvr_rect r, int allow_sparse, unsigned char *buf, uint64_t *pixels,
                       int *sparse);

/*
 * Validates a piece from rank `peer` (len bytes) against the region it may
 * cover: format word, rectangle inside region, for sparse pieces the whole
 * run table (runs inside their row, sorted, not overlapping, lengths >= 1,
 * pixel bytes as counted) and the exact total length. PVR_EPROTO with a
 * message naming the peer when anything is wrong; reads nothing beyond
 * buf[len - 1] and does not need buf aligned. *r gets the rectangle.
 */
pvr_status pvri_piece_validate(const unsigned char *buf, size_t len, pvr_rect region, int peer, pvr_rect *r,
                               pvr_err *err);
/* The same, reporting into c->err (c may be NULL); with c on a load/store
 * transport it also accepts PVRI_PIECE_WINDOW pieces (the peer's window
 * must be mapped and hold an image of our size) and notes the DONE owed. */
pvr_status pvri_piece_check(pvri_comp *c, int peer, const unsigned char *buf, size_t len, pvr_rect region,
                            pvr_rect *r);
/* pvri_piece_blend for a checked piece from `peer` into d, in-place ones
 * too; counts bytes read in place. */
uint64_t pvri_comp_blend(pvri_comp *c, int peer, pvr_rect r, const unsigned char *buf, const pvri_dst *d, int front);
/* Pixels of rank peer's shared image as mapped here, or NULL. */
const float *pvri_comp_peer_pixels(pvri_comp *c, int peer);

/*
 * Blends a checked piece (rectangle r, buf 4-byte aligned) into img: front
 * != 0 means the piece is in front of what img holds (img = piece over
 * img), else behind (img = img over piece). Sparse pieces are blended run
 * by run. img's active rectangle grows by r. Returns pixels blended.
 */
uint64_t pvri_piece_blend(pvr_image *img, pvr_rect r, const unsigned char *buf, int front);

/* Replaces img's pixels inside r with a checked piece's (pixels between
 * the runs of a sparse piece become 0). */
void pvri_piece_copy(pvr_image *img, pvr_rect r, const unsigned char *buf);

/* --- streams: pieces in chunks ---------------------------------------------
 * A piece of rectangle r on the copy path travels as a stream of chunks:
 * row bands of r of pvri_band_rows(r.x1 - r.x0) rows each (the last one
 * shorter), each an ordinary piece (dense or sparse, chosen per band) whose
 * format word carries PVRI_PIECE_MORE when another band follows. Bands are
 * cut by the rectangle's width alone, never by content, so anyone who
 * knows r knows how many chunks come (the gather relies on it). No chunk
 * exceeds pvri_chunk_cap(image width, pvri_chunk_bytes(image)) bytes. The
 * receiver blends each chunk as it arrives, straight from its receive
 * buffer, while the chunk is still in cache, and the sender packs the next band only then: no image-sized
 * send or receive buffer exists on either side. A chunk's rows must start
 * at or below the previous chunk's end (pvri_stream_accept), so a stream
 * ends after at most height chunks whatever a peer sends. An empty piece
 * is one header-only dense chunk; an in-place piece one PVRI_PIECE_WINDOW
 * header, never chunked.
 */
/* Chunk size: a quarter of the image's float RGBA, at least
 * PVRI_CHUNK_MIN and at most PVRI_CHUNK_MAX bytes; every rank composites
 * images of the same size, so every rank derives the same size. Chunks
 * of a fixed 256 KiB were the slowest choice on 11 of 12 copy-path cells
 * measured (mpi, 512^2 and 1024^2, p = 2, 4, 8 on 2 cores): a message
 * costs more than the overlap it buys once pieces are a few MiB. */
#define PVRI_CHUNK_MIN ((size_t)256 << 10)
#define PVRI_CHUNK_MAX ((size_t)4 << 20)
size_t pvri_chunk_bytes(int width, int height);
/* The same for an image of npx pixels (the cost model knows only that). */
size_t pvri_chunk_bytes_px(double npx);
/* The most bytes a sparse row of w pixels can take (the bound a band of it
 * is sized with; its dense form is 16 w). */
size_t pvri_row_worst(int w);
/* Rows per band of a piece w pixels wide (>= 1), chunks of `chunk` bytes. */
int pvri_band_rows(int w, size_t chunk);
/* Receive buffer size for chunks of an image `width` pixels wide. */
size_t pvri_chunk_cap(int width, size_t chunk);
/* Chunks that a piece of rectangle r travels in (1 for an empty one). */
int pvri_stream_chunks(pvr_rect r, size_t chunk);

void pvri_dst_of_image(pvr_image *img, pvri_dst *d);

/* Packs band k (0-based) of r from img into buf (pvri_chunk_cap bytes) in
 * wire format `wire` (PVRI_PIECE_F16, _U8 or 0), sparse when allow_sparse
 * and smaller, MORE set unless it is the last
 * band; returns its length. *pixels gets the pixels carried, *sparse the
 * form. r empty: the header-only empty piece. */
size_t pvri_chunk_pack(const pvr_image *img, pvr_rect r, int k, int allow_sparse, unsigned wire, unsigned char *buf,
                       uint64_t *pixels, int *sparse);

/* The receiving side of one stream. */
typedef struct pvri_stream_in {
    pvr_rect region; /* where the piece must lie */
    int next_y;      /* the next chunk starts at or below this row */
    int first, done;
} pvri_stream_in;
void pvri_stream_begin(pvri_stream_in *in, pvr_rect region);
/* Checks one received chunk of the stream from `peer` (pvri_piece_check
 * plus: in-place or empty only as the first and only chunk, rows in
 * order) and sets in->done when it was the last. *r gets its rectangle. */
pvr_status pvri_stream_accept(pvri_comp *c, pvri_stream_in *in, int peer, const unsigned char *buf, size_t len,
                              pvr_rect *r);

/*
 * One exchange: streams img's part inside send_r (may be empty) to dst (-1:
 * none) and receives a stream from src (-1: none) whose piece must lie in
 * region, blending every chunk into `into` as it arrives (front != 0: the
 * received piece is in front of what `into` holds) and counting bytes,
 * pixels and messages. Each step is one pvr_sendrecv of the next chunk
 * each way, so two ranks exchanging never deadlock, whatever the two
 * pieces' chunk counts. A piece of a shared image that may be read in place
 * goes as a PVRI_PIECE_WINDOW header (dst then owes us a DONE).
 */
pvr_status pvri_comp_exchange(pvri_comp *c, int dst, pvr_rect send_r, int src, pvr_rect region, int tag,
                              const pvri_dst *into, int front);
/* Blends rectangle r of accumulator acc over img (img = acc over img);
 * returns pixels blended. */
uint64_t pvri_acc_over(pvr_image *img, const pvri_dst *acc, pvr_rect r, float ert);

/* One direct-send round among k members (ranks, front to back) of which
 * this rank is member g, over a region cut into parts[0 .. k-1] (group.c):
 * afterwards this rank holds the composite of part g and img->active lies
 * in it. */
pvr_status pvri_group_round(pvri_comp *c, const int *members, int k, int g, const pvr_rect *parts, int tag);

/* pvr_composite with an explicit visibility order (p ranks front to back)
 * instead of a decomposition and camera (job->decomp and job->cam unused:
 * decomp must be NULL). Strategies that follow the k-d tree (binary-swap)
 * then pair order positions instead (bswap.c). The caller checks that order
 * is a permutation, the same on every rank (lib/compositor.c). */
pvr_status pvri_composite_ordered(const char *name, const pvr_composite_job *job, const int *order, pvr_image *img,
                                  pvr_rect *piece, pvr_composite_stats *stats, pvr_err *err);
/* pvr_gather_image_job delivering to rank root instead of rank 0. */
pvr_status pvri_gather_image_root(const pvr_composite_job *job, pvr_image *img, pvr_rect piece, int root,
                                  pvr_image *out, pvr_composite_stats *stats, pvr_err *err);

pvr_status pvri_comp_fail(pvri_comp *c, pvr_status s, const char *what);

/* Named scratch slots (pvr_scratch holds PVR_SCRATCH_SLOTS). */
enum {
    PVRI_SLOT_SEND = 0, /* the chunk being sent */
    PVRI_SLOT_RECV = 1, /* the chunk being received */
    PVRI_SLOT_ACC = 2,  /* an accumulator of the pieces in front (direct-send, radix-k) */
    PVRI_SLOT_SPARE = 3
};

/* A buffer of at least n bytes in scratch slot `slot` (PVRI_SLOT_*), kept across calls in the job's scratch, or in the call's own scratch
 * freed when pvr_composite returns. NULL when out of memory. Contents are
 * undefined. */
void *pvri_scratch_get(pvr_scratch *s, int slot, size_t n);

#endif
