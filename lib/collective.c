/*
 * collective.c - tree collectives written once over the transport wrappers.
 *
 * Both use a binomial tree over "virtual ranks" vr = (rank - root) mod P,
 * so any rank can be the root and any P works (no power of two needed).
 *
 * pvr_bcast (the paper's Figure 4): a rank with vr != 0 receives from its
 * parent vr - 2^k, where 2^k is the lowest set bit of vr, then sends to its
 * children vr + 2^j for j < k (vr = 0: all j) that exist, largest subtree
 * first. log2(P) rounds.
 *
 * pvr_gatherv: the mirror image. A rank collects its own block and then, for
 * j = 0, 1, ..., the blocks of the subtree rooted at child vr + 2^j (which
 * covers vr + 2^j .. vr + 2^(j+1) - 1, clipped to P), appending them; the
 * result is contiguous in vr order. Then it sends its subtree to its parent
 * as two messages: a length table (count, then count lengths, each as 8
 * little-endian bytes) and the concatenated data. The parent checks the
 * count is what the tree says, the lengths add up without overflow, and the
 * data message has exactly that length (else PVR_EPROTO). The root finally
 * rotates vr order into rank order.
 *
 * Tags PVR_TAG_USER_MAX + 1.. (lib/tags.h) are reserved for these, so they never match a
 * caller's messages; as every message is matched per (source, tag) in
 * order, back-to-back collectives cannot mix either. A protocol error
 * found here makes the handle failed, as a failed op would.
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include "pvr/transport_plugin.h"
#include "tags.h"

#define COLL_TAG_BCAST PVRI_TAG_BCAST
#define COLL_TAG_GTABLE PVRI_TAG_GTABLE
#define COLL_TAG_GDATA PVRI_TAG_GDATA

/* pvri_transport_fail's message (checked as a format), then the handle is
 * marked failed; returns s */
static pvr_status coll_failed(pvr_transport *t, pvr_status s)
{
    t->failed = 1;
    return s;
}
#define coll_fail(t, s, ...) coll_failed((t), pvri_transport_fail((t), (s), __VA_ARGS__))

pvr_status pvr_bcast(pvr_transport *t, int root, void *buf, size_t len)
{
    int p, vr, mask;
    pvr_status s;
    if (!t) return PVR_EINVAL;
    if (t->failed) return PVR_ESTATE;
    p = pvr_transport_size(t);
    if (root < 0 || root >= p)
        return pvri_transport_fail(t, PVR_EINVAL, "bcast: root %d out of range 0..%d", root, p - 1);
    if (!buf && len) return pvri_transport_fail(t, PVR_EINVAL, "bcast: NULL buffer");
    vr = (pvr_transport_rank(t) - root + p) % p;
    for (mask = 1; mask < p; mask <<= 1) {
        if (vr & mask) {
            size_t got = 0;
            int parent = (vr - mask + root) % p;
            if ((s = pvr_recv(t, parent, COLL_TAG_BCAST, buf, len, &got)) != PVR_OK) return s;
            if (got != len)
                return coll_fail(t, PVR_EPROTO, "%s: rank %d sent %llu bytes, expected %llu", "bcast",
                                 parent, (unsigned long long)got, (unsigned long long)len);
            break;
        }
    }
    for (mask >>= 1; mask > 0; mask >>= 1) {
        if (vr + mask < p) {
            int child = (vr + mask + root) % p;
            if ((s = pvr_send(t, child, COLL_TAG_BCAST, buf, len)) != PVR_OK) return s;
        }
    }
    return PVR_OK;
}

static void coll_put_u64(unsigned char *d, uint64_t v)
{
    for (int i = 0; i < 8; i++) d[i] = (unsigned char)(v >> (8 * i));
}

static uint64_t coll_get_u64(const unsigned char *d)
{
    uint64_t v = 0;
    for (int i = 0; i < 8; i++) v |= (uint64_t)d[i] << (8 * i);
    return v;
}

pvr_status pvr_gatherv(pvr_transport *t, int root, const void *sbuf, size_t slen, void **rbuf,
                       size_t *lens)
{
    int p, me, vr, mask, n = 1;
    size_t *vlens = NULL, total, cap;
    unsigned char *data = NULL, *table = NULL;
    pvr_status s = PVR_OK;

    if (!t) return PVR_EINVAL;
    if (t->failed) return PVR_ESTATE;
    p = pvr_transport_size(t);
    me = pvr_transport_rank(t);
    if (root < 0 || root >= p)
        return pvri_transport_fail(t, PVR_EINVAL, "gatherv: root %d out of range 0..%d", root, p - 1);
    if (!sbuf && slen) return pvri_transport_fail(t, PVR_EINVAL, "gatherv: NULL send buffer");
    if (me == root && (!rbuf || !lens))
        return pvri_transport_fail(t, PVR_EINVAL, "gatherv: root needs rbuf and lens");
    if (rbuf && me == root) *rbuf = NULL;
    vr = (me - root + p) % p;

    /* vlens[i]: length of the block of virtual rank vr + i in our subtree. */
    vlens = malloc((size_t)p * sizeof *vlens);
    table = malloc(8 * ((size_t)p + 1));
    data = malloc(slen ? slen : 1);
    if (!vlens || !table || !data) {
        s = pvri_transport_fail(t, PVR_ENOMEM, "gatherv: out of memory");
        goto done;
    }
    if (slen) memcpy(data, sbuf, slen);
    vlens[0] = slen;
    total = slen;

    for (mask = 1; mask < p; mask <<= 1) {
        if (vr & mask) {
            int parent = (vr - mask + root) % p;
            coll_put_u64(table, (uint64_t)n);
            for (int i = 0; i < n; i++) coll_put_u64(table + 8 * (i + 1), (uint64_t)vlens[i]);
            if ((s = pvr_send(t, parent, COLL_TAG_GTABLE, table, 8 * ((size_t)n + 1))) != PVR_OK)
                goto done;
            s = pvr_send(t, parent, COLL_TAG_GDATA, data, total);
            goto done;
        }
        if (vr + mask < p) {
            int child = (vr + mask + root) % p;
            int want = mask < p - (vr + mask) ? mask : p - (vr + mask);
            size_t got = 0, sum = 0;
            unsigned char *grown;
            if ((s = pvr_recv(t, child, COLL_TAG_GTABLE, table, 8 * ((size_t)want + 1), &got)) !=
                PVR_OK)
                goto done;
            if (got != 8 * ((size_t)want + 1) || coll_get_u64(table) != (uint64_t)want) {
                s = coll_fail(t, PVR_EPROTO, "%s: rank %d sent a length table of %llu bytes, "
                              "expected %llu", "gatherv", child, (unsigned long long)got,
                              (unsigned long long)(8 * ((size_t)want + 1)));
                goto done;
            }
            for (int i = 0; i < want; i++) {
                uint64_t l = coll_get_u64(table + 8 * (i + 1));
                if (l > (uint64_t)(SIZE_MAX / 2) || (size_t)l > SIZE_MAX / 2 - sum ||
                    sum + (size_t)l > SIZE_MAX / 2 - total) {
                    s = coll_fail(t, PVR_EPROTO, "%s: rank %d sent a length table that overflows "
                                  "(entry %llu of %llu)", "gatherv", child,
                                  (unsigned long long)i, (unsigned long long)want);
                    goto done;
                }
                sum += (size_t)l;
                vlens[n + i] = (size_t)l;
            }
            cap = total + sum;
            grown = realloc(data, cap ? cap : 1);
            if (!grown) {
                s = pvri_transport_fail(t, PVR_ENOMEM, "gatherv: out of memory for %zu bytes", cap);
                t->failed = 1;
                goto done;
            }
            data = grown;
            if ((s = pvr_recv(t, child, COLL_TAG_GDATA, data + total, sum, &got)) != PVR_OK) goto done;
            if (got != sum) {
                s = coll_fail(t, PVR_EPROTO, "%s: rank %d sent %llu data bytes, its table says %llu",
                              "gatherv", child, (unsigned long long)got, (unsigned long long)sum);
                goto done;
            }
            total += sum;
            n += want;
        }
    }

    /* Root: vr order is ranks root, root+1, ..., P-1, 0, ..., root-1. */
    if (n != p) {
        s = coll_fail(t, PVR_EPROTO, "%s: rank %d collected %llu of %llu blocks", "gatherv", me,
                      (unsigned long long)n, (unsigned long long)p);
        goto done;
    }
    if (root == 0) { /* virtual order is rank order: hand the buffer over, no copy */
        for (int r = 0; r < p; r++) lens[r] = vlens[r];
        *rbuf = data;
        data = NULL;
    } else {
        size_t split = 0; /* bytes of vr 0 .. P-root-1, i.e. ranks root..P-1 */
        unsigned char *out = malloc(total ? total : 1);
        if (!out) {
            s = pvri_transport_fail(t, PVR_ENOMEM, "gatherv: out of memory for %zu bytes", total);
            goto done;
        }
        for (int i = 0; i < p - root; i++) split += vlens[i];
        memcpy(out, data + split, total - split);
        memcpy(out + (total - split), data, split);
        for (int r = 0; r < p; r++) lens[r] = vlens[(r - root + p) % p];
        *rbuf = out;
    }
done:
    free(vlens);
    free(table);
    free(data);
    return s;
}
