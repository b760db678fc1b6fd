/*
 * tags.h - every tag the library itself sends on, in one place.
 *
 * Callers' tags lie below PVR_TAG_USER_MAX (transport.h); the library's
 * lie in one block just above it, [PVR_TAG_USER_MAX, PVR_TAG_USER_MAX +
 * PVRI_TAG_SPAN), so no caller's message can ever match one of them, and a
 * backend with a small tag space (MPI_TAG_UB may be 32767) can carry the
 * block renumbered as PVR_TAG_USER_MAX + small offset. Every message is
 * matched per (source, tag) in order, so two uses of the same tag between
 * the same pair of ranks must never overlap in time; each comment says why
 * they cannot.
 */
#ifndef PVRI_TAGS_H
#define PVRI_TAGS_H

#include "pvr/transport.h"

#define PVRI_TAG_SPAN 4096

/* lib/collective.c: one pvr_bcast / pvr_gatherv at a time per handle */
#define PVRI_TAG_BCAST (PVR_TAG_USER_MAX + 1)
#define PVRI_TAG_GTABLE (PVR_TAG_USER_MAX + 2)
#define PVRI_TAG_GDATA (PVR_TAG_USER_MAX + 3)

/* lib/frame.c: the bricks scattered from rank 0, one distribute at a time */
#define PVRI_TAG_FRAME_BRICK (PVR_TAG_USER_MAX + 0x10)
/* lib/insitu.c: ghost voxels, at most one message per pair and direction
 * per set/update (collective calls, in the same order on every rank) */
#define PVRI_TAG_INSITU_GHOST (PVR_TAG_USER_MAX + 0x11)
/* lib/balance.c: voxels moved when the bricks re-balance, one frame's
 * update at a time (never during a distribute or a composite) */
#define PVRI_TAG_BALANCE (PVR_TAG_USER_MAX + 0x12)

/* lib/composite.c and lib/composite/: one composite or gather at a time */
#define PVRI_TAG_COMPOSITE (PVR_TAG_USER_MAX + 0x100)       /* serial's pieces */
#define PVRI_TAG_DIRECT (PVRI_TAG_COMPOSITE + 1)            /* direct-send's round */
#define PVRI_TAG_BSWAP(stage) (PVRI_TAG_COMPOSITE + 2 + (stage)) /* binary-swap, stage < 32 */
#define PVRI_TAG_RADIXK(round) (PVRI_TAG_COMPOSITE + 0x40 + (round)) /* radix-k, round < 32 */
#define PVRI_TAG_FOLD (PVRI_TAG_COMPOSITE + 0x100)          /* binary-swap's fold */
#define PVRI_TAG_DONE (PVRI_TAG_COMPOSITE + 0x101)          /* "I have read your image" */
#define PVRI_TAG_GATHER (PVRI_TAG_COMPOSITE + 0x102)        /* the gather's chunks */
/* lib/compositor.c: the argument check's records, one run at a time */
#define PVRI_TAG_CHECK (PVRI_TAG_COMPOSITE + 0x103)

#define PVRI_TAG_LAST PVRI_TAG_CHECK
#if PVRI_TAG_LAST >= PVR_TAG_USER_MAX + PVRI_TAG_SPAN
#error "a library tag lies outside its block"
#endif

#endif
