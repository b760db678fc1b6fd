/*
 * pvr/stats.h - per-rank timings and counters summed up over the ranks,
 * for hosts on the low-level path (pvr_render_brick + pvr_composite +
 * pvr_gather_image_job, or pvr_compositor_run), where no pvr_ctx_frame
 * reduces them (pvr_frame_stats does that for the context).
 *
 *     pvr_local_stats mine = {0};
 *     mine.render = t_render; mine.rays = (double)counters.rays;
 *     pvr_stats_add_composite(&mine, &comp_stats);
 *     pvr_stats_summary all;
 *     pvr_stats_reduce(t, &mine, &all, &err);  // collective
 *     if (rank == 0) printf("slowest render %g s, mean %g s\n",
 *                           all.max.render, all.mean.render);
 *
 * Every field is a double (counters too: exact up to 2^53); fields a host
 * does not fill stay 0 and sum to 0. For each field the summary has the
 * maximum, minimum, mean and sum over the ranks and the rank holding the
 * maximum (the lowest such rank). The result is on every rank, bit for
 * bit the same (one gather to rank 0, which reduces in rank order, and
 * one broadcast: O(log p) messages each way).
 */
#ifndef PVR_STATS_H
#define PVR_STATS_H

#include "status.h"
#include "transport.h"
#include "composite.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct pvr_local_stats {
    double render, composite, gather; /* seconds this rank spent */
    double rays, samples;             /* render counters (pvr_render_counters) */
    double bytes_sent, bytes_recv;    /* compositing traffic (pvr_composite_stats) */
    double messages_sent, pixels_composited;
    double user[4];                   /* the host's own values */
} pvr_local_stats;

#define PVR_STATS_NFIELDS 13 /* doubles in a pvr_local_stats */

typedef struct pvr_stats_summary {
    int ranks;
    pvr_local_stats max, min, mean, sum;
    pvr_local_stats max_rank; /* per field: the (lowest) rank holding the maximum */
} pvr_stats_summary;

/*
 * Collective over t (NULL: one rank): every rank passes its own values,
 * every rank gets the summary. PVR_EINVAL (on every rank, err naming the
 * rank and field) when a rank passes a NULL pointer or a value that is
 * not finite; transport failures as by pvr_gatherv / pvr_bcast.
 */
pvr_status pvr_stats_reduce(pvr_transport *t, const pvr_local_stats *mine, pvr_stats_summary *out, pvr_err *err);

/* Adds a compositing run's traffic (bytes sent and received, messages,
 * pixels composited) to s. */
void pvr_stats_add_composite(pvr_local_stats *s, const pvr_composite_stats *c);

#ifdef __cplusplus
}
#endif
#endif
