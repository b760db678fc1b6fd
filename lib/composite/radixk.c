/*
 * radixk.c - radix-k compositing (Peterka et al., SC 2009), any p.
 *
 * p = k_1 k_2 ... k_m (the factorization below). The ranks are placed by
 * their position in the visibility order, written in mixed radix,
 * pos = d_1 + k_1 (d_2 + k_2 (d_3 + ...)). Round i groups the k_i ranks
 * whose digits differ in d_i alone: they hold the same region (cut by the
 * digits before i) composited over k_i consecutive blocks of the
 * visibility order, member d_i holding block d_i, so the group is front to
 * back in d_i and one direct-send round among them (group.c) leaves member
 * d_i with part d_i of the region composited over all k_i blocks. After
 * round m each rank holds 1/p of the image composited over all p ranks.
 * Regions are cut into k_i row bands (columns when the region has fewer
 * rows than k_i): full-width bands are contiguous in memory.
 *
 * Special cases: all k_i = 2 pairs the same k-d subtrees as binary-swap
 * (siblings are adjacent in every visibility order), so for p = 2^n it
 * composites every pixel with the same operations in the same order
 * (the same bits, other pieces); one round of k = p is direct-send.
 *
 * Factorization: "radix-k" aims at groups of RK_DEFAULT_K, "radix-k:K"
 * at groups of at most K (K >= 2): p's prime factors, largest first, each
 * put into the group with the smallest product it fits in under K, else
 * a new group (a prime above K is a group of its own); groups largest
 * first. "radix-k:AxBx..." gives the groups themselves (their product
 * must be p).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "composite.h"

#define RK_DEFAULT_K 8
#define RK_MAX_ROUNDS 32

int pvri_radixk_parse(const char *param, int *target, int *k, int *m)
{
    const char *q = param;
    long v;
    char *end;
    *target = RK_DEFAULT_K;
    *m = 0;
    if (!param || !*param) return 0;
    v = strtol(q, &end, 10);
    if (end == q || v < 2 || v > 1 << 20) return -1;
    if (!*end) {
        *target = (int)v;
        return 0;
    }
    for (;;) { /* AxBx... */
        if (*m >= RK_MAX_ROUNDS) return -1;
        k[(*m)++] = (int)v;
        if (!*end) return 0;
        if (*end != 'x') return -1;
        q = end + 1;
        v = strtol(q, &end, 10);
        if (end == q || v < 2 || v > 1 << 20 || *q == '-' || *q == '+') return -1;
    }
}

int pvri_radixk_factor(int p, int target, int *k)
{
    int primes[RK_MAX_ROUNDS], np = 0, m = 0, n = p, f, i, j;
    for (f = 2; (long long)f * f <= n; f++)
        while (n % f == 0) {
            primes[np++] = f;
            n /= f;
        }
    if (n > 1) primes[np++] = n;
    for (i = np - 1; i >= 0; i--) { /* largest first */
        int best = -1;
        for (j = 0; j < m; j++)
            if ((long long)k[j] * primes[i] <= target && (best < 0 || k[j] < k[best])) best = j;
        if (best >= 0) k[best] *= primes[i];
        else k[m++] = primes[i];
    }
    for (i = 1; i < m; i++) /* largest group first */
        for (j = i; j > 0 && k[j] > k[j - 1]; j--) {
            int x = k[j];
            k[j] = k[j - 1];
            k[j - 1] = x;
        }
    return m;
}

/* Cuts region into n parts: row bands, or columns when it has fewer rows. */
void pvri_radixk_split(pvr_rect region, int n, pvr_rect *parts)
{
    int h = region.y1 - region.y0, w = region.x1 - region.x0, j;
    for (j = 0; j < n; j++) {
        parts[j] = region;
        if (h >= n || w < n) {
            parts[j].y0 = region.y0 + (int)((long long)h * j / n);
            parts[j].y1 = region.y0 + (int)((long long)h * (j + 1) / n);
        } else {
            parts[j].x0 = region.x0 + (int)((long long)w * j / n);
            parts[j].x1 = region.x0 + (int)((long long)w * (j + 1) / n);
        }
    }
}

static pvr_status radixk_composite(pvri_comp *c, pvr_rect *piece)
{
    pvr_image *img = c->img;
    pvr_rect region = {0, 0, img->width, img->height}, *parts = NULL;
    int k[RK_MAX_ROUNDS], m, target, i, j, kmax = 1, *members = NULL;
    const int pos = c->pos[c->rank];
    long long unit = 1;
    pvr_status s = PVR_OK;
    if (pvri_radixk_parse(c->param, &target, k, &m))
        return pvr_err_set(c->err, PVR_EINVAL, "radix-k: bad factorization '%s' (want K or AxBx...)", c->param);
    if (m == 0) {
        m = pvri_radixk_factor(c->p, target, k);
    } else {
        long long prod = 1;
        for (i = 0; i < m; i++) prod *= k[i];
        if (prod != c->p)
            return pvr_err_set(c->err, PVR_EINVAL, "radix-k: the groups %s multiply to %lld, not to the %d ranks",
                               c->param, prod, c->p);
    }
    for (i = 0; i < m; i++)
        if (k[i] > kmax) kmax = k[i];
    members = malloc((size_t)kmax * sizeof *members);
    parts = malloc((size_t)kmax * sizeof *parts);
    if (!members || !parts) {
        s = pvr_err_set(c->err, PVR_ENOMEM, "radix-k: out of memory");
        goto out;
    }
    for (i = 0; i < m && !s; i++) {
        int d = (int)((pos / unit) % k[i]);
        for (j = 0; j < k[i]; j++) members[j] = c->order[pos + (long long)(j - d) * unit];
        pvri_radixk_split(region, k[i], parts);
        s = pvri_group_round(c, members, k[i], d, parts, PVRI_TAG_RADIXK(i));
        region = parts[d];
        unit *= k[i];
    }
    *piece = pvr_rect_intersect(img->active, region);
out:
    free(members);
    free(parts);
    return s;
}

const pvri_compositor_ops pvri_radixk_ops = {.name = "radix-k", .needs_caps = PVR_CAP_TWO_SIDED,
                                             .composite = radixk_composite, .params = "K, AxB..."};
