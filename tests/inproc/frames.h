/*
 * frames.h - one compositing frame on p threads of a loop job, with an
 * optional fault on one rank, and the scenes whose truth the tests know.
 *
 * A scene is a k-d decomposition of a box volume, a camera and, per rank,
 * a synthetic partial image: a pixel of rank r is non-empty (random
 * premultiplied RGBA, some left empty as holes) exactly where the ray
 * through the pixel centre crosses r's brick. The reference is blended per
 * pixel in the order the ray enters the bricks (ray-box intersection
 * computed here), not from pvr_decomp_order: a visibility-order bug in a
 * strategy shows as a wrong pixel. Pixels where two entries are too close
 * to order are left empty on every rank.
 *
 * A frame is what pvr_ctx_frame does with compositing: every rank makes
 * its image (shared in the transport's window on the in-place path: the
 * expose is a call of the frame), pvr_composite, then pvr_gather_image_job
 * when that succeeded; then it destroys its image and closes its transport,
 * as a failing process would exit (loop peers then see PVR_EPEERLOST).
 */
#ifndef PVR_TEST_FRAMES_H
#define PVR_TEST_FRAMES_H

#include <pthread.h>

#include "inproc.h"

enum { SC_STACK, SC_STACK_BACK, SC_CUBE, SC_CUBE_ORTHO, SC_INSIDE, SC_COUNT };

#define IP_ERT 0.6f /* the threshold of ip_scene.ref_et */
typedef struct ip_scene {
    int kind, p, w, h;
    int gdims[3];
    pvr_camera cam;
    pvr_decomp *d;
    float *part[IP_MAXP];
    pvr_rect act[IP_MAXP];
    float *ref;
    float *ref_et; /* the same, each ray stopped once its alpha reaches IP_ERT
                      (the layers behind dropped): early termination */
    int layered_px; /* pixels where two or more ranks overlap (the order matters) */
} ip_scene;

void ip_scene_make(ip_scene *sc, int kind, int p, int w, int h, unsigned seed);
void ip_scene_free(ip_scene *sc);
const char *ip_scene_name(int kind);

/* Paths: how pixels move. */
enum {
    PATH_INPLACE, /* loop with PVR_CAP_LOADSTORE, shared images: pieces read in place */
    PATH_COPY,    /* PVR_LOOP_NO_LOADSTORE, private images: pieces through the transport */
    PATH_MIXED    /* load/store; ranks 1, 4, .. shared + PVR_COMPOSITE_COPY, 2, 5, .. private */
};
const char *ip_path_name(int path);

#define IP_LOG 512

typedef struct ip_frame {
    /* in */
    const ip_scene *sc;
    const char *strategy;
    int path;
    unsigned flags;       /* PVR_COMPOSITE_* for every rank (MIXED adds COPY where it says) */
    double ert;           /* the job's ert (0: off) */
    int timeout_ms;
    int fault_rank;       /* -1: none */
    pvr_fault_spec spec;  /* for fault_rank */
    int bound_ms;         /* 0: 60 s */
    int retry;            /* then a second frame on the same transports, as an
                             application retrying after an error would (every
                             rank tries it, whatever its first frame gave) */
    const char *backend;  /* NULL: loop; "shm": ranks as threads on shm (job id below) */
    char shm_job[64];
    int keep_open;        /* close only once every rank is done (a failed rank
                             stays open: peers learn nothing from a close) */
    /* out */
    int finished;         /* every rank's thread ended within the bound */
    pvr_status setup[IP_MAXP], comp[IP_MAXP], gath[IP_MAXP], final[IP_MAXP];
    char err[IP_MAXP][PVR_ERR_MAX + 32];
    unsigned long calls[IP_MAXP];
    unsigned short cls[IP_MAXP][IP_LOG]; /* class of each call (PVR_FAULT_OP_*) */
    unsigned long injected;
    pvr_composite_stats st[IP_MAXP];
    float *out;           /* rank 0's final image (w * h * 4), NaN before */
    pvr_status final2[IP_MAXP]; /* the retried frame */
    float *out2;
    pthread_barrier_t done; /* keep_open */
    pvr_loop_job *job;
} ip_frame;

/* Runs the frame; f->out is allocated here (free with ip_frame_free). */
void ip_frame_run(ip_frame *f);
void ip_frame_free(ip_frame *f);

/* Largest |out - ref| over all channels; a NaN anywhere counts as 1e30. */
double ip_diff(const float *a, const float *b, size_t n);

/* Statuses and messages of every rank, for a failure message. */
const char *ip_frame_report(const ip_frame *f, char *buf, size_t cap);

#endif
