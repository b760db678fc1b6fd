/*
 * raycast_simd.c - ray packets: 8 rays at a time with AVX2 (phong also with
 * AVX-512VL's 32 registers), 4 with SSE2, chosen at run time; the one file
 * with instruction-set specific code (intrinsics in functions marked with
 * their target, so the rest of the library stays plain C99 and runs on any
 * x86-64; elsewhere, or with a compiler without these extensions, only the
 * scalar path exists).
 *
 * A packet is a set of lanes, each working through one ray of a tile's list
 * and taking the next ray when its own ends (its last owned sample, early
 * termination), so lanes stay busy to the end of the list. Per iteration:
 *   1. every lane's sample position, in double from the sample index
 *      exactly as sample_pos computes it (AVX2: 4 doubles per register), its
 *      cell, fractions and storage index, and whether its macrocell is
 *      empty (a byte gather);
 *   2. lanes that are idle or sit in an empty macrocell are brought, one at
 *      a time in plain C, to their next sample to take (refill with the next
 *      ray: ray_span; skip: skip_cell, counting cells_skipped), so skipping
 *      is per ray, exactly as in cast_ray;
 *   3. all lanes with a sample take it together: gathers of the cell's
 *      voxels (uint8 rows of 4 in one 32-bit load per lane, 16-bit pairs in
 *      one, float32 pairs in one 64-bit load), interpolation, the TF lookup,
 *      gouraud's preshade or phong's gradient from the 32-voxel stencil and
 *      Blinn-Phong, masked compositing; lanes reaching the early
 *      termination threshold or their last sample finish.
 * Positions are not accumulated (each is t_entry + (k + 1/2) dt), so the
 * lattice and the ownership of samples are those of the scalar loop to the
 * bit, and the arithmetic of step 3 is the scalar loop's operation for
 * operation (no fused multiply-add: separate products and sums, in the
 * same order), so each path gives the scalar path's pixels and counters.
 * tests/core/test_simd.c checks every path the CPU has against scalar.
 *
 * Gathers take 32-bit byte offsets: a brick whose storage reaches 2^31
 * bytes is rendered by the scalar path (pvri_cast_packets returns 0).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "raycast.h"

#if defined(__GNUC__) && (defined(__x86_64__) || defined(__i386__)) && !defined(PVR_NO_SIMD)
#define PVR_X86_SIMD 1
#include <immintrin.h>
#endif

const char *pvri_simd_name(int path)
{
    return path == PVRI_SIMD_AVX512 ? "avx512"
           : path == PVRI_SIMD_AVX2 ? "avx2"
           : path == PVRI_SIMD_SSE2 ? "sse2"
                                    : "scalar";
}

int pvri_simd_path(void)
{
    const char *e = getenv("PVR_SIMD");
    int best = PVRI_SIMD_SCALAR, want;
#ifdef PVR_X86_SIMD
    __builtin_cpu_init();
    if (__builtin_cpu_supports("sse2")) best = PVRI_SIMD_SSE2;
    if (__builtin_cpu_supports("avx2")) best = PVRI_SIMD_AVX2;
    if (best == PVRI_SIMD_AVX2 && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl") &&
        __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512bw"))
        best = PVRI_SIMD_AVX512;
#endif
    if (!e || !*e) return best;
    want = strcmp(e, "scalar") == 0 ? PVRI_SIMD_SCALAR
           : strcmp(e, "sse2") == 0 ? PVRI_SIMD_SSE2
           : strcmp(e, "avx2") == 0 ? PVRI_SIMD_AVX2
                                    : best;
    return want < best ? want : best;
}

/* The preshade run one voxel at a time (the reference, and the tails). */
static void shade_run_scalar(const void *vox, const int type, ptrdiff_t idx, int n, ptrdiff_t sy, ptrdiff_t sz,
                             const float s[3], const float L[3], float ka, float kd, float qs, uint16_t *shade)
{
    int i;
    for (i = 0; i < n; i++) shade[idx + i] = pvri_shade_voxel(vox, type, idx + i, sy, sz, s, L, ka, kd, qs);
}

#ifdef PVR_X86_SIMD

/* --- what the instances share: lanes, the ray list, per-lane C ------------ */

#define PK_WMAX 8

typedef struct pk_lanes {
    double po[3][PK_WMAX], pd[3][PK_WMAX], te[PK_WMAX], k[PK_WMAX], k1[PK_WMAX];
    float C[4][PK_WMAX], H[3][PK_WMAX];
    float f[3][PK_WMAX]; /* the current sample's fractions, cell, storage index */
    int ci[3][PK_WMAX];
    int bv[PK_WMAX];
    int ray[PK_WMAX];    /* the lane's ray, -1: idle */
    int w;               /* lanes in use */
    int safe_bv, safe_ci[3]; /* an idle lane's cell: the owned box's first, all of whose stencil is stored */
} pk_lanes;

typedef struct pk_queue {
    int next, done;
} pk_queue;

static int popcount8(int m)
{
    int n = 0;
    for (; m; m &= m - 1) n++;
    return n;
}

static void lane_kill(pk_lanes *L, int l)
{
    int a;
    L->ray[l] = -1;
    for (a = 0; a < 3; a++) {
        L->ci[a][l] = L->safe_ci[a];
        L->f[a][l] = 0;
    }
    L->bv[l] = L->safe_bv;
}

static void lanes_init(pk_lanes *L, const ray_ctx *c, int w)
{
    const pvr_brick *b = c->b;
    int l, a;
    memset(L, 0, sizeof *L);
    L->w = w;
    for (a = 0; a < 3; a++) L->safe_ci[a] = b->lo[a];
    L->safe_bv = (int)((b->lo[0] - c->plo[0]) + c->sy * (b->lo[1] - c->plo[1]) + c->sz * (b->lo[2] - c->plo[2]));
    for (l = 0; l < PK_WMAX; l++) lane_kill(L, l);
}

/* The cell, fractions and storage index of lane l's sample k, as cell_at
 * of raycast.c; returns 1 when its macrocell is empty. */
static int lane_pos(pk_lanes *L, int l, const ray_ctx *c)
{
    double po[3], pd[3], p[3];
    int a;
    for (a = 0; a < 3; a++) {
        po[a] = L->po[a][l];
        pd[a] = L->pd[a][l];
    }
    sample_pos(po, pd, L->te[l], c->dt, (long)L->k[l], p);
    for (a = 0; a < 3; a++) {
        int ci = (int)p[a];
        if (ci > c->cmax[a]) ci = c->cmax[a];
        L->ci[a][l] = ci;
        L->f[a][l] = (float)(p[a] - ci);
    }
    L->bv[l] = (int)((L->ci[0][l] - c->plo[0]) + c->sy * (L->ci[1][l] - c->plo[1]) + c->sz * (L->ci[2][l] - c->plo[2]));
    if (!c->mc_empty) return 0;
    return c->mc_empty[((L->ci[0][l] >> 3) - c->mlo[0]) +
                       c->mcd[0] * (((L->ci[1][l] >> 3) - c->mlo[1]) + c->mcd[1] * ((L->ci[2][l] >> 3) - c->mlo[2]))];
}

/* Gives lane l the next ray of the list that has samples here (rays that
 * have none get 0); 0 when the list is exhausted. */
static int lane_start(pk_lanes *L, int l, const ray_ctx *c, const pvri_rays *r, pk_queue *q, int mode)
{
    while (q->next < r->n) {
        int i = q->next++, a;
        double po[3], pd[3], te;
        long k0, k1;
        float *o = r->out + 4 * (size_t)i;
        if (!ray_span(c, r->org + 3 * (size_t)i, r->dir + 3 * (size_t)i, r->jit ? r->jit[i] : 0.0, po, pd, &te, &k0,
                      &k1)) {
            o[0] = o[1] = o[2] = o[3] = 0;
            continue;
        }
        for (a = 0; a < 3; a++) {
            L->po[a][l] = po[a];
            L->pd[a][l] = pd[a];
        }
        L->te[l] = te;
        L->k[l] = (double)k0;
        L->k1[l] = (double)k1;
        L->C[0][l] = L->C[1][l] = L->C[2][l] = L->C[3][l] = 0;
        if (mode == PVR_SHADE_PHONG) {
            float H[3];
            ray_halfway(c, r->dir + 3 * (size_t)i, H);
            for (a = 0; a < 3; a++) L->H[a][l] = H[a];
        }
        L->ray[l] = i;
        return 1;
    }
    q->done = 1;
    return 0;
}

/* Brings lane l to its next sample to take, as cast_ray's loop does: an
 * empty macrocell is skipped (skip_cell), a ray whose samples end is
 * finished and the next ray started. Leaves the lane idle when the list is
 * exhausted. */
static void lane_advance(pk_lanes *L, int l, const ray_ctx *c, const pvri_rays *r, pk_queue *q, int mode,
                         uint64_t *nskip)
{
    for (;;) {
        double po[3], pd[3];
        long k;
        int a;
        if (L->ray[l] < 0) {
            if (q->done || !lane_start(L, l, c, r, q, mode)) {
                lane_kill(L, l);
                return;
            }
        }
        if (!lane_pos(L, l, c)) return;
        (*nskip)++;
        for (a = 0; a < 3; a++) {
            po[a] = L->po[a][l];
            pd[a] = L->pd[a][l];
        }
        k = (long)L->k[l];
        if (skip_cell(c, po, pd, L->te[l], L->ci[0][l], L->ci[1][l], L->ci[2][l], &k, (long)L->k1[l]) &&
            (double)(k + 1) <= L->k1[l]) {
            L->k[l] = (double)(k + 1);
            continue;
        }
        {
            float *o = r->out + 4 * (size_t)L->ray[l];
            o[0] = L->C[0][l];
            o[1] = L->C[1][l];
            o[2] = L->C[2][l];
            o[3] = L->C[3][l];
            lane_kill(L, l);
        }
    }
}

/* The smallest float >= x: a float A passes A >= it exactly when the
 * scalar loop's (double)A >= x does. */
static float float_at_least(double x)
{
    float f = (float)x;
    if ((double)f < x) f = nextafterf(f, INFINITY);
    return f;
}

/* --- AVX2: 8 lanes ---------------------------------------------------------- */

#define W 8
#define VF __m256
#define VI __m256i
#define PK_FN static inline __attribute__((target("avx2"), always_inline))
#define PK_INL static inline __attribute__((target("avx2"), always_inline))
#define PK_ENTRY static __attribute__((target("avx2")))
#define PK(n) n##_avx2
#define VSET1(x) _mm256_set1_ps(x)
#define VZERO _mm256_setzero_ps()
#define VLOAD(p) _mm256_loadu_ps(p)
#define VSTORE(p, v) _mm256_storeu_ps((p), (v))
#define VADD(a, b) _mm256_add_ps((a), (b))
#define VSUB(a, b) _mm256_sub_ps((a), (b))
#define VMUL(a, b) _mm256_mul_ps((a), (b))
#define VDIV(a, b) _mm256_div_ps((a), (b))
#define VSQRT(a) _mm256_sqrt_ps(a)
#define VMIN(a, b) _mm256_min_ps((a), (b))
#define VAND(a, b) _mm256_and_ps((a), (b))
#define VABS(a) _mm256_andnot_ps(_mm256_set1_ps(-0.0f), (a))
#define VBLEND(a, b, m) _mm256_blendv_ps((a), (b), (m))
#define VGT(a, b) _mm256_cmp_ps((a), (b), _CMP_GT_OQ)
#define VGE(a, b) _mm256_cmp_ps((a), (b), _CMP_GE_OQ)
#define VEQ(a, b) _mm256_cmp_ps((a), (b), _CMP_EQ_OQ)
#define VMASK(a) _mm256_movemask_ps(a)
#define VFROMI(i) _mm256_cvtepi32_ps(i)
#define VTRUNC(a) _mm256_cvttps_epi32(a)
#define ISET1(x) _mm256_set1_epi32(x)
#define ILOAD(p) _mm256_loadu_si256((const __m256i *)(const void *)(p))
#define IADD(a, b) _mm256_add_epi32((a), (b))
#define IAND(a, b) _mm256_and_si256((a), (b))
#define ISRL(a, n) _mm256_srli_epi32((a), (n))
#define ISRA(a, n) _mm256_srai_epi32((a), (n))
#define ISLL(a, n) _mm256_slli_epi32((a), (n))
#define ICMPEQ(a, b) _mm256_cmpeq_epi32((a), (b))
#define IASF(a) _mm256_castsi256_ps(a)
#define IGATHER(base, i) _mm256_i32gather_epi32((const int *)(const void *)(base), (i), 1)
#define FGATHER(base, i) _mm256_i32gather_ps((base), (i), 1)
#define FPAIR(base, i, a, b) fpair_avx2((base), (i), (a), (b))
#define IPAIRORDER(i) _mm256_permutevar8x32_epi32((i), _mm256_setr_epi32(0, 1, 4, 5, 2, 3, 6, 7))
#define VLIVE(L) IASF(_mm256_cmpgt_epi32(ILOAD((L)->ray), _mm256_set1_epi32(-1)))

/* Two adjacent floats per lane: one 64-bit load each, then split. The
 * indices come in pair order (IPAIRORDER: lanes 0 1 4 5 | 2 3 6 7), so the
 * split of the two 4-lane loads lands in lane order with one shuffle each:
 * lo = a0 b0 a1 b1 | a4 b4 a5 b5, hi = a2 b2 a3 b3 | a6 b6 a7 b7. */
PK_INL void fpair_avx2(const char *base, __m256i i, __m256 *a, __m256 *b)
{
    __m256 lo = _mm256_castsi256_ps(_mm256_i32gather_epi64((const long long *)(const void *)base,
                                                           _mm256_castsi256_si128(i), 1));
    __m256 hi = _mm256_castsi256_ps(_mm256_i32gather_epi64((const long long *)(const void *)base,
                                                           _mm256_extracti128_si256(i, 1), 1));
    *a = _mm256_shuffle_ps(lo, hi, 0x88);
    *b = _mm256_shuffle_ps(lo, hi, 0xDD);
}

/* Step 1 for all lanes at once; returns the lanes needing step 2. */
PK_FN int positions_avx2(const ray_ctx *c, pk_lanes *L)
{
    const __m256d half = _mm256_set1_pd(0.5), dt = _mm256_set1_pd(c->dt);
    __m256i live = _mm256_cmpgt_epi32(ILOAD(L->ray), _mm256_set1_epi32(-1)), ci[3];
    int h, a, att;
    for (h = 0; h < 2; h++) {
        __m256d t = _mm256_add_pd(_mm256_loadu_pd(L->te + 4 * h),
                                  _mm256_mul_pd(_mm256_add_pd(_mm256_loadu_pd(L->k + 4 * h), half), dt));
        for (a = 0; a < 3; a++) {
            __m256d p = _mm256_add_pd(_mm256_loadu_pd(L->po[a] + 4 * h), _mm256_mul_pd(t, _mm256_loadu_pd(L->pd[a] + 4 * h)));
            __m128i i = _mm_min_epi32(_mm256_cvttpd_epi32(p), _mm_set1_epi32(c->cmax[a]));
            __m128 f = _mm256_cvtpd_ps(_mm256_sub_pd(p, _mm256_cvtepi32_pd(i)));
            _mm_storeu_si128((__m128i *)(void *)(L->ci[a] + 4 * h), i);
            _mm_storeu_ps(L->f[a] + 4 * h, f);
        }
    }
    for (a = 0; a < 3; a++) {
        ci[a] = _mm256_blendv_epi8(_mm256_set1_epi32(L->safe_ci[a]), ILOAD(L->ci[a]), live);
        _mm256_storeu_si256((__m256i *)(void *)L->ci[a], ci[a]);
    }
    {
        __m256i bv = _mm256_add_epi32(
            _mm256_add_epi32(_mm256_sub_epi32(ci[0], _mm256_set1_epi32(c->plo[0])),
                             _mm256_mullo_epi32(_mm256_sub_epi32(ci[1], _mm256_set1_epi32(c->plo[1])),
                                                _mm256_set1_epi32((int)c->sy))),
            _mm256_mullo_epi32(_mm256_sub_epi32(ci[2], _mm256_set1_epi32(c->plo[2])), _mm256_set1_epi32((int)c->sz)));
        _mm256_storeu_si256((__m256i *)(void *)L->bv, bv);
    }
    att = ~_mm256_movemask_ps(_mm256_castsi256_ps(live)) & 0xFF;
    if (c->mc_empty) {
        __m256i m = _mm256_add_epi32(
            _mm256_sub_epi32(_mm256_srai_epi32(ci[0], 3), _mm256_set1_epi32(c->mlo[0])),
            _mm256_mullo_epi32(
                _mm256_set1_epi32(c->mcd[0]),
                _mm256_add_epi32(_mm256_sub_epi32(_mm256_srai_epi32(ci[1], 3), _mm256_set1_epi32(c->mlo[1])),
                                 _mm256_mullo_epi32(_mm256_set1_epi32(c->mcd[1]),
                                                    _mm256_sub_epi32(_mm256_srai_epi32(ci[2], 3),
                                                                     _mm256_set1_epi32(c->mlo[2]))))));
        __m256i e;
        m = _mm256_and_si256(m, live); /* idle lanes read cell 0 */
        e = _mm256_and_si256(_mm256_i32gather_epi32((const int *)(const void *)c->mc_empty, m, 1), _mm256_set1_epi32(0xFF));
        att |= _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpgt_epi32(e, _mm256_setzero_si256())));
    }
    return att;
}

/* k += 1 for the lanes in mask; returns those now past their last sample. */
PK_FN int step_avx2(pk_lanes *L, int mask)
{
    const __m256i bit = _mm256_set_epi64x(8, 4, 2, 1);
    const __m256d one = _mm256_set1_pd(1.0);
    int h, over = 0;
    for (h = 0; h < 2; h++) {
        __m256d m = _mm256_castsi256_pd(_mm256_cmpeq_epi64(_mm256_and_si256(_mm256_set1_epi64x(mask >> (4 * h)), bit), bit));
        __m256d k = _mm256_add_pd(_mm256_loadu_pd(L->k + 4 * h), _mm256_and_pd(one, m));
        _mm256_storeu_pd(L->k + 4 * h, k);
        over |= _mm256_movemask_pd(_mm256_and_pd(m, _mm256_cmp_pd(k, _mm256_loadu_pd(L->k1 + 4 * h), _CMP_GT_OQ))) << (4 * h);
    }
    return over;
}

#include "packet_kernel.h"

/* --- AVX-512VL: phong's 8 lanes, the same instructions, 32 registers -------
 * The phong loop keeps some 40 vectors live (the 16-voxel rows, the 16
 * stencil pairs, fractions, colour); with AVX2's 16 registers gcc spills
 * them to the stack on every sample. Compiled for AVX-512VL, the very same
 * 256-bit operations (EVEX-encoded) have ymm16-31 too: fewer spills
 * (167 -> 123 vector stack references in phong_u8), the same bits (no
 * fused multiply-add either: -ffp-contract=off), 12% less time on a Zen 4
 * EPYC. The unshaded and gouraud loops fit AVX2's registers and measured
 * no faster, so the avx512 path runs AVX2's for them. positions and step
 * are AVX2's, inlined here with this target. */
#undef PK_FN
#undef PK_ENTRY
#undef PK_INL
#undef PK
#define PK_FN static inline __attribute__((target("avx2,avx512f,avx512vl,avx512dq,avx512bw"), always_inline))
#define PK_INL static inline __attribute__((target("avx2,avx512f,avx512vl,avx512dq,avx512bw"), always_inline))
#define PK_ENTRY static __attribute__((target("avx2,avx512f,avx512vl,avx512dq,avx512bw")))
#define PK(n) n##_avx512
#define positions_avx512 positions_avx2
#define step_avx512 step_avx2
#define PK_PHONG_ONLY
#include "packet_kernel.h"
#undef PK_PHONG_ONLY
#undef positions_avx512
#undef step_avx512

#undef W
#undef VF
#undef VI
#undef PK_FN
#undef PK_ENTRY
#undef PK_INL
#undef PK
#undef VSET1
#undef VZERO
#undef VLOAD
#undef VSTORE
#undef VADD
#undef VSUB
#undef VMUL
#undef VDIV
#undef VSQRT
#undef VMIN
#undef VAND
#undef VABS
#undef VBLEND
#undef VGT
#undef VGE
#undef VEQ
#undef VMASK
#undef VFROMI
#undef VTRUNC
#undef ISET1
#undef ILOAD
#undef IADD
#undef IAND
#undef ISRL
#undef ISRA
#undef ISLL
#undef ICMPEQ
#undef IASF
#undef IGATHER
#undef FGATHER
#undef FPAIR
#undef IPAIRORDER
#undef VLIVE

/* --- SSE2: 4 lanes; no gathers, so per-lane loads; positions per lane ----- */

#define W 4
#define VF __m128
#define VI __m128i
#define PK_FN static inline __attribute__((target("sse2"), always_inline))
#define PK_INL static inline __attribute__((target("sse2"), always_inline))
#define PK_ENTRY static __attribute__((target("sse2")))
#define PK(n) n##_sse2
#define VSET1(x) _mm_set1_ps(x)
#define VZERO _mm_setzero_ps()
#define VLOAD(p) _mm_loadu_ps(p)
#define VSTORE(p, v) _mm_storeu_ps((p), (v))
#define VADD(a, b) _mm_add_ps((a), (b))
#define VSUB(a, b) _mm_sub_ps((a), (b))
#define VMUL(a, b) _mm_mul_ps((a), (b))
#define VDIV(a, b) _mm_div_ps((a), (b))
#define VSQRT(a) _mm_sqrt_ps(a)
#define VMIN(a, b) _mm_min_ps((a), (b))
#define VAND(a, b) _mm_and_ps((a), (b))
#define VABS(a) _mm_andnot_ps(_mm_set1_ps(-0.0f), (a))
#define VBLEND(a, b, m) blend_sse2((a), (b), (m))
#define VGT(a, b) _mm_cmpgt_ps((a), (b))
#define VGE(a, b) _mm_cmpge_ps((a), (b))
#define VEQ(a, b) _mm_cmpeq_ps((a), (b))
#define VMASK(a) _mm_movemask_ps(a)
#define VFROMI(i) _mm_cvtepi32_ps(i)
#define VTRUNC(a) _mm_cvttps_epi32(a)
#define ISET1(x) _mm_set1_epi32(x)
#define ILOAD(p) _mm_loadu_si128((const __m128i *)(const void *)(p))
#define IADD(a, b) _mm_add_epi32((a), (b))
#define IAND(a, b) _mm_and_si128((a), (b))
#define ISRL(a, n) _mm_srli_epi32((a), (n))
#define ISRA(a, n) _mm_srai_epi32((a), (n))
#define ISLL(a, n) _mm_slli_epi32((a), (n))
#define ICMPEQ(a, b) _mm_cmpeq_epi32((a), (b))
#define IASF(a) _mm_castsi128_ps(a)
#define IGATHER(base, i) igather_sse2((base), (i))
#define FGATHER(base, i) fgather_sse2((base), (i))
#define FPAIR(base, i, a, b) fpair_sse2((base), (i), (a), (b))
#define IPAIRORDER(i) (i)
#define VLIVE(L) IASF(_mm_cmpgt_epi32(ILOAD((L)->ray), _mm_set1_epi32(-1)))

PK_INL __m128 blend_sse2(__m128 a, __m128 b, __m128 m) { return _mm_or_ps(_mm_and_ps(m, b), _mm_andnot_ps(m, a)); }

PK_INL __m128i igather_sse2(const char *base, __m128i i)
{
    int o[4], v[4], l;
    _mm_storeu_si128((__m128i *)(void *)o, i);
    for (l = 0; l < 4; l++) memcpy(&v[l], base + o[l], 4);
    return _mm_loadu_si128((const __m128i *)(const void *)v);
}

PK_INL __m128 fgather_sse2(const float *base, __m128i i)
{
    int o[4];
    float v[4];
    _mm_storeu_si128((__m128i *)(void *)o, i);
    v[0] = *(const float *)(const void *)((const char *)base + o[0]);
    v[1] = *(const float *)(const void *)((const char *)base + o[1]);
    v[2] = *(const float *)(const void *)((const char *)base + o[2]);
    v[3] = *(const float *)(const void *)((const char *)base + o[3]);
    return _mm_loadu_ps(v);
}

PK_INL void fpair_sse2(const char *base, __m128i i, __m128 *a, __m128 *b)
{
    int o[4], l;
    float va[4], vb[4];
    _mm_storeu_si128((__m128i *)(void *)o, i);
    for (l = 0; l < 4; l++) {
        memcpy(&va[l], base + o[l], 4);
        memcpy(&vb[l], base + o[l] + 4, 4);
    }
    *a = _mm_loadu_ps(va);
    *b = _mm_loadu_ps(vb);
}

PK_FN int step_sse2(pk_lanes *L, int mask)
{
    int l, over = 0;
    for (l = 0; l < W; l++)
        if (mask >> l & 1 && ++L->k[l] > L->k1[l]) over |= 1 << l;
    return over;
}

PK_FN int positions_sse2(const ray_ctx *c, pk_lanes *L)
{
    int l, att = 0;
    for (l = 0; l < W; l++) {
        if (L->ray[l] < 0) att |= 1 << l;
        else if (lane_pos(L, l, c)) att |= 1 << l;
    }
    return att;
}

#include "packet_kernel.h"

/* --- gouraud's preshade, 8 voxels of a row at a time (AVX2) ----------------- */

/* 8 consecutive voxels from storage index i as floats. */
__attribute__((target("avx2"))) static inline __m256 load8_avx2(const void *vox, const int type, ptrdiff_t i)
{
    switch (type) {
    case PVR_UINT8:
        return _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(_mm_loadl_epi64((const __m128i *)(const void *)((const uint8_t *)vox + i))));
    case PVR_INT16:
        return _mm256_cvtepi32_ps(_mm256_cvtepi16_epi32(_mm_loadu_si128((const __m128i *)(const void *)((const int16_t *)vox + i))));
    case PVR_UINT16:
        return _mm256_cvtepi32_ps(_mm256_cvtepu16_epi32(_mm_loadu_si128((const __m128i *)(const void *)((const uint16_t *)vox + i))));
    default: return _mm256_loadu_ps((const float *)vox + i);
    }
}

/* pvri_shade_voxel for 8 voxels, operation for operation. */
__attribute__((target("avx2"))) static inline void shade_run_avx2(const void *vox, const int type, ptrdiff_t idx, int n,
                                                                 ptrdiff_t sy, ptrdiff_t sz, const float s[3],
                                                                 const float L[3], float ka, float kd, float qs,
                                                                 uint16_t *shade)
{
    const __m256 s0 = _mm256_set1_ps(s[0]), s1 = _mm256_set1_ps(s[1]), s2 = _mm256_set1_ps(s[2]);
    const __m256 L0 = _mm256_set1_ps(L[0]), L1 = _mm256_set1_ps(L[1]), L2 = _mm256_set1_ps(L[2]);
    const __m256 one = _mm256_set1_ps(1.0f), vka = _mm256_set1_ps(ka), vkd = _mm256_set1_ps(kd);
    const __m256 vqs = _mm256_set1_ps(qs), half = _mm256_set1_ps(0.5f), top = _mm256_set1_ps(65535.0f);
    const __m256 eps = _mm256_set1_ps(1e-20f), sign = _mm256_set1_ps(-0.0f);
    int i = 0;
    for (; i + 8 <= n; i += 8) {
        ptrdiff_t x = idx + i;
        __m256 gx = _mm256_mul_ps(_mm256_sub_ps(load8_avx2(vox, type, x + 1), load8_avx2(vox, type, x - 1)), s0);
        __m256 gy = _mm256_mul_ps(_mm256_sub_ps(load8_avx2(vox, type, x + sy), load8_avx2(vox, type, x - sy)), s1);
        __m256 gz = _mm256_mul_ps(_mm256_sub_ps(load8_avx2(vox, type, x + sz), load8_avx2(vox, type, x - sz)), s2);
        __m256 nm = _mm256_and_ps(_mm256_and_ps(_mm256_cmp_ps(gx, gx, _CMP_EQ_OQ), _mm256_cmp_ps(gy, gy, _CMP_EQ_OQ)),
                                  _mm256_cmp_ps(gz, gz, _CMP_EQ_OQ));
        __m256 n2, lit, inv, d, sh;
        __m128i q;
        gx = _mm256_and_ps(gx, nm);
        gy = _mm256_and_ps(gy, nm);
        gz = _mm256_and_ps(gz, nm);
        n2 = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(gx, gx), _mm256_mul_ps(gy, gy)), _mm256_mul_ps(gz, gz));
        lit = _mm256_cmp_ps(n2, eps, _CMP_GT_OQ);
        inv = _mm256_div_ps(one, _mm256_sqrt_ps(n2));
        d = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(_mm256_mul_ps(gx, inv), L0), _mm256_mul_ps(_mm256_mul_ps(gy, inv), L1)),
                          _mm256_mul_ps(_mm256_mul_ps(gz, inv), L2));
        d = _mm256_blendv_ps(one, _mm256_andnot_ps(sign, d), lit);
        sh = _mm256_add_ps(_mm256_mul_ps(_mm256_add_ps(vka, _mm256_mul_ps(vkd, d)), vqs), half);
        sh = _mm256_min_ps(sh, top); /* NaN -> 65535, as the scalar test */
        {
            __m256i qi = _mm256_cvttps_epi32(sh);
            q = _mm_packus_epi32(_mm256_castsi256_si128(qi), _mm256_extracti128_si256(qi, 1));
        }
        _mm_storeu_si128((__m128i *)(void *)(shade + x), q);
    }
    shade_run_scalar(vox, type, idx + i, n - i, sy, sz, s, L, ka, kd, qs, shade);
}

void pvri_shade_run(int path, const void *vox, int type, ptrdiff_t idx, int n, ptrdiff_t sy, ptrdiff_t sz,
                    const float s[3], const float L[3], float ka, float kd, float qs, uint16_t *shade)
{
    if (path != PVRI_SIMD_AVX2 && path != PVRI_SIMD_AVX512) {
        shade_run_scalar(vox, type, idx, n, sy, sz, s, L, ka, kd, qs, shade);
        return;
    }
    switch (type) {
    case PVR_UINT8: shade_run_avx2(vox, PVR_UINT8, idx, n, sy, sz, s, L, ka, kd, qs, shade); break;
    case PVR_INT16: shade_run_avx2(vox, PVR_INT16, idx, n, sy, sz, s, L, ka, kd, qs, shade); break;
    case PVR_UINT16: shade_run_avx2(vox, PVR_UINT16, idx, n, sy, sz, s, L, ka, kd, qs, shade); break;
    default: shade_run_avx2(vox, PVR_FLOAT32, idx, n, sy, sz, s, L, ka, kd, qs, shade); break;
    }
}

/* --- dispatch ---------------------------------------------------------------- */


typedef void (*pk_fn)(const ray_ctx *, const pvri_rays *, uint64_t *, uint64_t *, uint64_t *);

/* [path - 1][shading][voxel type] */
static const pk_fn pk_table[3][3][4] = {
    {{none_u8_sse2, none_i16_sse2, none_u16_sse2, none_f32_sse2},
     {gouraud_u8_sse2, gouraud_i16_sse2, gouraud_u16_sse2, gouraud_f32_sse2},
     {phong_u8_sse2, phong_i16_sse2, phong_u16_sse2, phong_f32_sse2}},
    {{none_u8_avx2, none_i16_avx2, none_u16_avx2, none_f32_avx2},
     {gouraud_u8_avx2, gouraud_i16_avx2, gouraud_u16_avx2, gouraud_f32_avx2},
     {phong_u8_avx2, phong_i16_avx2, phong_u16_avx2, phong_f32_avx2}},
    {{none_u8_avx2, none_i16_avx2, none_u16_avx2, none_f32_avx2},
     {gouraud_u8_avx2, gouraud_i16_avx2, gouraud_u16_avx2, gouraud_f32_avx2},
     {phong_u8_avx512, phong_i16_avx512, phong_u16_avx512, phong_f32_avx512}},
};

int pvri_cast_packets(int path, const ray_ctx *c, int mode, const pvri_rays *r, uint64_t *nsamp, uint64_t *nterm,
                      uint64_t *nskip)
{
    const pvr_brick *b = c->b;
    if (path != PVRI_SIMD_SSE2 && path != PVRI_SIMD_AVX2 && path != PVRI_SIMD_AVX512) return 0;
    if (mode < 0 || mode > 2 || c->type < 0 || c->type > 3) return 0;
    /* byte offsets of every voxel read, stencil and padding included, fit in 31 bits */
    if (b->nvox > (size_t)(0x7fffffff - 64) / b->esize) return 0;
    pk_table[path - 1][mode][c->type](c, r, nsamp, nterm, nskip);
    return 1;
}

#else /* no x86 SIMD: the scalar path only */

void pvri_shade_run(int path, const void *vox, int type, ptrdiff_t idx, int n, ptrdiff_t sy, ptrdiff_t sz,
                    const float s[3], const float L[3], float ka, float kd, float qs, uint16_t *shade)
{
    (void)path;
    shade_run_scalar(vox, type, idx, n, sy, sz, s, L, ka, kd, qs, shade);
}

int pvri_cast_packets(int path, const ray_ctx *c, int mode, const pvri_rays *r, uint64_t *nsamp, uint64_t *nterm,
                      uint64_t *nskip)
{
    (void)path, (void)c, (void)mode, (void)r, (void)nsamp, (void)nterm, (void)nskip;
    return 0;
}

#endif
