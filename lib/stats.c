/*
 * stats.c - pvr_stats_reduce (pvr/stats.h): the ranks' pvr_local_stats
 * gathered to rank 0, reduced there in rank order (so the sum is the same
 * bits whatever the tree did) and the summary broadcast with a verdict.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "pvri.h"
#include "pvr/stats.h"

static const char *const field_name[PVR_STATS_NFIELDS] = {
    "render", "composite", "gather", "rays", "samples", "bytes_sent", "bytes_recv", "messages_sent",
    "pixels_composited", "user[0]", "user[1]", "user[2]", "user[3]"};

#define NF PVR_STATS_NFIELDS
/* what rank 0 broadcasts: verdict (0 ok, 1 a NULL, 2 not finite), bad rank,
 * bad field, then max, min, mean, sum, max_rank */
#define SUM_N (3 + 5 * NF)

static void pack(const pvr_local_stats *s, double *v)
{
    memcpy(v, s, NF * sizeof(double)); /* a struct of NF doubles, no padding */
}

static void unpack(const double *v, pvr_local_stats *s) { memcpy(s, v, NF * sizeof(double)); }

typedef char stats_is_doubles[sizeof(pvr_local_stats) == NF * sizeof(double) ? 1 : -1];

void pvr_stats_add_composite(pvr_local_stats *s, const pvr_composite_stats *c)
{
    if (!s || !c) return;
    s->bytes_sent += (double)c->bytes_sent;
    s->bytes_recv += (double)c->bytes_recv;
    s->messages_sent += (double)c->messages_sent;
    s->pixels_composited += (double)c->pixels_composited;
}

/* rank 0: p records of NF + 1 doubles (a NULL flag, then the values) into
 * the broadcast summary */
static void reduce(int p, const double *rec, double *sum)
{
    int r, f;
    double *mx = sum + 3, *mn = mx + NF, *mean = mn + NF, *tot = mean + NF, *arg = tot + NF;
    memset(sum, 0, SUM_N * sizeof *sum);
    for (r = 0; r < p; r++) {
        const double *v = rec + (size_t)r * (NF + 1);
        if (v[0] != 0.0) {
            sum[0] = 1; sum[1] = r;
            return;
        }
        for (f = 0; f < NF; f++)
            if (!isfinite(v[1 + f])) {
                sum[0] = 2; sum[1] = r; sum[2] = f;
                return;
            }
    }
    for (f = 0; f < NF; f++) {
        mx[f] = mn[f] = rec[1 + f];
        tot[f] = 0.0;
        arg[f] = 0;
        for (r = 0; r < p; r++) {
            double x = rec[(size_t)r * (NF + 1) + 1 + f];
            if (x > mx[f]) {
                mx[f] = x;
                arg[f] = r;
            }
            if (x < mn[f]) mn[f] = x;
            tot[f] += x;
        }
        mean[f] = tot[f] / p;
    }
}

pvr_status pvr_stats_reduce(pvr_transport *t, const pvr_local_stats *mine, pvr_stats_summary *out, pvr_err *err)
{
    const int p = t ? pvr_transport_size(t) : 1, rank = t ? pvr_transport_rank(t) : 0;
    double rec[NF + 1], sum[SUM_N], *all = NULL;
    size_t *lens = NULL;
    pvr_status s = PVR_OK;
    int r;
    memset(rec, 0, sizeof rec);
    if (!mine || !out) rec[0] = 1.0;
    else pack(mine, rec + 1);
    if (p == 1) {
        reduce(1, rec, sum);
    } else {
        if (rank == 0 && !(lens = calloc((size_t)p, sizeof *lens))) s = PVR_ENOMEM;
        /* a rank out of memory still takes part: its record is marked bad */
        if (s) rec[0] = 1.0;
        {
            pvr_status g = pvr_gatherv(t, 0, rec, sizeof rec, rank == 0 && lens ? (void **)&all : NULL, lens);
            if (g) {
                free(lens);
                return pvr_err_set(err, g, "stats: gathering on rank %d: %s", rank,
                                   pvr_transport_errmsg(t)[0] ? pvr_transport_errmsg(t) : pvr_strerror(g));
            }
        }
        if (rank == 0) {
            if (!lens || !all) {
                memset(sum, 0, sizeof sum);
                sum[0] = 1;
            } else {
                for (r = 0; r < p; r++)
                    if (lens[r] != sizeof rec) break;
                if (r < p) {
                    memset(sum, 0, sizeof sum);
                    sum[0] = 3;
                    sum[1] = r;
                } else {
                    reduce(p, all, sum);
                }
            }
        }
        free(all);
        free(lens);
        if ((s = pvr_bcast(t, 0, sum, sizeof sum)))
            return pvr_err_set(err, s, "stats: broadcasting on rank %d: %s", rank,
                               pvr_transport_errmsg(t)[0] ? pvr_transport_errmsg(t) : pvr_strerror(s));
    }
    if (sum[0] == 1)
        return pvr_err_set(err, PVR_EINVAL, "stats: rank %d passed no stats or no summary (or ran out of memory)",
                           (int)sum[1]);
    if (sum[0] == 2)
        return pvr_err_set(err, PVR_EINVAL, "stats: rank %d's %s is not finite", (int)sum[1],
                           field_name[(int)sum[2]]);
    if (sum[0] == 3) return pvr_err_set(err, PVR_EPROTO, "stats: rank %d's record arrived damaged", (int)sum[1]);
    out->ranks = p;
    unpack(sum + 3, &out->max);
    unpack(sum + 3 + NF, &out->min);
    unpack(sum + 3 + 2 * NF, &out->mean);
    unpack(sum + 3 + 3 * NF, &out->sum);
    unpack(sum + 3 + 4 * NF, &out->max_rank);
    return PVR_OK;
}
