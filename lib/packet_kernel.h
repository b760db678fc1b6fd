/*
 * packet_kernel.h - the ray-packet loop, written once over a small set of
 * vector operations. raycast_simd.c includes it once per instruction set
 * with W (lanes), VF / VI (float / int32 vectors), the V* and I* operations,
 * PK_FN / PK_INL (function attributes: the instruction set's target) and
 * PK(name) (this instance's name for a function) defined. It holds no
 * intrinsics itself; everything specific to an instruction set is in
 * raycast_simd.c.
 *
 * Each operation mirrors the scalar loop of raycast.c (pvri_value,
 * pvri_gradient, pvri_shade_at, tf_lookup, phong, the compositing), in the
 * same order, with separate multiplies and adds (no fused multiply-add), so
 * a lane computes the bits the scalar loop computes for its ray.
 */

#define VLERP(a, b, f) VADD((a), VMUL((f), VSUB((b), (a))))

/* The voxels at storage byte index ib + off voxels and the next along x,
 * as floats (raw for integer types, u for float32; float32 indices in
 * IPAIRORDER). */
PK_INL void PK(pair)(const int type, const char *vox, VI ib, ptrdiff_t off, VF *a, VF *b)
{
    const int es = type == PVR_UINT8 ? 1 : type == PVR_FLOAT32 ? 4 : 2;
    VI i = IADD(ib, ISET1((int)(off * es)));
    if (type == PVR_FLOAT32) {
        FPAIR(vox, i, a, b);
    } else {
        VI g = IGATHER(vox, i);
        if (type == PVR_UINT8) {
            *a = VFROMI(IAND(g, ISET1(0xFF)));
            *b = VFROMI(IAND(ISRL(g, 8), ISET1(0xFF)));
        } else if (type == PVR_UINT16) {
            *a = VFROMI(IAND(g, ISET1(0xFFFF)));
            *b = VFROMI(ISRL(g, 16));
        } else {
            *a = VFROMI(ISRA(ISLL(g, 16), 16));
            *b = VFROMI(ISRA(g, 16));
        }
    }
}

/* The 4 voxels at x - 1 .. x + 2 of the row at ib + off. */
PK_INL void PK(row4)(const int type, const char *vox, VI ib, ptrdiff_t off, VF r[4])
{
    if (type == PVR_UINT8) {
        VI g = IGATHER(vox, IADD(ib, ISET1((int)off - 1)));
        r[0] = VFROMI(IAND(g, ISET1(0xFF)));
        r[1] = VFROMI(IAND(ISRL(g, 8), ISET1(0xFF)));
        r[2] = VFROMI(IAND(ISRL(g, 16), ISET1(0xFF)));
        r[3] = VFROMI(ISRL(g, 24));
    } else {
        PK(pair)(type, vox, ib, off - 1, &r[0], &r[1]);
        PK(pair)(type, vox, ib, off + 1, &r[2], &r[3]);
    }
}

/* tf_lookup of raycast.h for every lane. */
PK_INL void PK(tf)(const ray_ctx *c, VF u, VF rgba[4])
{
    const VF tmax = VSET1(c->tabmax);
    VF f = VMUL(u, tmax), w;
    VI j, jb;
    f = VAND(f, VGT(f, VZERO));
    f = VMIN(tmax, f);
    j = VTRUNC(f);
    w = VSUB(f, VFROMI(j));
    jb = ISLL(j, 4); /* 16 bytes per entry */
    rgba[0] = VLERP(FGATHER(c->tab, jb), FGATHER(c->tab + 4, jb), w);
    rgba[1] = VLERP(FGATHER(c->tab + 1, jb), FGATHER(c->tab + 5, jb), w);
    rgba[2] = VLERP(FGATHER(c->tab + 2, jb), FGATHER(c->tab + 6, jb), w);
    rgba[3] = VLERP(FGATHER(c->tab + 3, jb), FGATHER(c->tab + 7, jb), w);
}

/* Lane l of the packet has finished: its colour goes to its ray's pixel. */
static inline void PK(finish)(pk_lanes *L, int l, const pvri_rays *r)
{
    float *o = r->out + 4 * (size_t)L->ray[l];
    o[0] = L->C[0][l];
    o[1] = L->C[1][l];
    o[2] = L->C[2][l];
    o[3] = L->C[3][l];
    lane_kill(L, l);
}

/*
 * The packet loop: W lanes, each holding one ray; a lane whose ray ends
 * (its last owned sample, early termination) takes the next ray of the
 * list, so lanes stay busy until the list runs out. Per iteration: the
 * positions of every lane's current sample (PK(positions), exact doubles
 * from the sample index, as sample_pos), then the lanes that are idle or
 * whose sample lies in an empty macrocell are brought, one by one in C, to
 * their next sample to take (lane_advance: refills, skips), then every lane
 * with a sample takes it at once.
 */
PK_FN void PK(cast)(const ray_ctx *c, const int mode, const int type, const pvri_rays *r, uint64_t *nsamp,
                    uint64_t *nterm, uint64_t *nskip)
{
    pk_lanes L;
    pk_queue q;
    const char *vox = c->vox;
    const ptrdiff_t sy = c->sy, sz = c->sz;
    const int lg = type == PVR_UINT8 ? 0 : type == PVR_FLOAT32 ? 2 : 1;
    const VF one = VSET1(1.0f), ert = VSET1(float_at_least(c->ert));
    uint64_t ns = 0, nt = 0, nk = 0;
    int l;
    lanes_init(&L, c, W);
    q.next = 0;
    q.done = 0;
    for (;;) {
        int att = PK(positions)(c, &L), live = 0;
        VF f[3], u, rgba[4], ok, A;
        VI bv, ib, cix, ciy, ciz;
        if (att)
            for (l = 0; l < W; l++)
                if (att >> l & 1) lane_advance(&L, l, c, r, &q, mode, &nk);
        ok = VLIVE(&L);
        live = VMASK(ok);
        if (!live) break;
        ns += (uint64_t)popcount8(live);
        f[0] = VLOAD(L.f[0]);
        f[1] = VLOAD(L.f[1]);
        f[2] = VLOAD(L.f[2]);
        bv = ILOAD(L.bv);
        ib = ISLL(bv, lg);
        if (type == PVR_FLOAT32) ib = IPAIRORDER(ib); /* float pairs are read in pair order (FPAIR) */
        if (mode == PVR_SHADE_PHONG) {
            VF R00[4], R10[4], R01[4], R11[4];
            PK(row4)(type, vox, ib, 0, R00);
            PK(row4)(type, vox, ib, sy, R10);
            PK(row4)(type, vox, ib, sz, R01);
            PK(row4)(type, vox, ib, sy + sz, R11);
            u = VLERP(VLERP(VLERP(R00[1], R00[2], f[0]), VLERP(R10[1], R10[2], f[0]), f[1]),
                      VLERP(VLERP(R01[1], R01[2], f[0]), VLERP(R11[1], R11[2], f[0]), f[1]), f[2]);
            if (type != PVR_FLOAT32) u = VADD(VMUL(u, VSET1(c->vscale)), VSET1(c->voff));
            ok = VAND(ok, VEQ(u, u));
            PK(tf)(c, u, rgba);
            ok = VAND(ok, VGT(rgba[3], VZERO));
            if (VMASK(ok)) {
                VF ym0a, ym0b, ym1a, ym1b, y20a, y20b, y21a, y21b, zm0a, zm0b, zm1a, zm1b, z20a, z20b, z21a, z21b;
                VF e0, e1, gx, gy, gz, s0, s1, nm, n2, lit, inv, nx, ny, nz, d, s, nh, sp;
                PK(pair)(type, vox, ib, -sy, &ym0a, &ym0b);
                PK(pair)(type, vox, ib, sz - sy, &ym1a, &ym1b);
                PK(pair)(type, vox, ib, 2 * sy, &y20a, &y20b);
                PK(pair)(type, vox, ib, sz + 2 * sy, &y21a, &y21b);
                PK(pair)(type, vox, ib, -sz, &zm0a, &zm0b);
                PK(pair)(type, vox, ib, sy - sz, &zm1a, &zm1b);
                PK(pair)(type, vox, ib, 2 * sz, &z20a, &z20b);
                PK(pair)(type, vox, ib, sy + 2 * sz, &z21a, &z21b);
                cix = ILOAD(L.ci[0]);
                ciy = ILOAD(L.ci[1]);
                ciz = ILOAD(L.ci[2]);
                /* x: differences interpolated over y, z at each x corner, scaled, then along x */
                s0 = VBLEND(VSET1(c->gsc[0]), VSET1(c->gsf[0]), IASF(ICMPEQ(cix, ISET1(0))));
                s1 = VBLEND(VSET1(c->gsc[0]), VSET1(c->gsf[0]), IASF(ICMPEQ(IADD(cix, ISET1(1)), ISET1(c->last[0]))));
                e0 = VMUL(s0, VLERP(VLERP(VSUB(R00[2], R00[0]), VSUB(R10[2], R10[0]), f[1]),
                                    VLERP(VSUB(R01[2], R01[0]), VSUB(R11[2], R11[0]), f[1]), f[2]));
                e1 = VMUL(s1, VLERP(VLERP(VSUB(R00[3], R00[1]), VSUB(R10[3], R10[1]), f[1]),
                                    VLERP(VSUB(R01[3], R01[1]), VSUB(R11[3], R11[1]), f[1]), f[2]));
                gx = VLERP(e0, e1, f[0]);
                s0 = VBLEND(VSET1(c->gsc[1]), VSET1(c->gsf[1]), IASF(ICMPEQ(ciy, ISET1(0))));
                s1 = VBLEND(VSET1(c->gsc[1]), VSET1(c->gsf[1]), IASF(ICMPEQ(IADD(ciy, ISET1(1)), ISET1(c->last[1]))));
                e0 = VMUL(s0, VLERP(VLERP(VSUB(R10[1], ym0a), VSUB(R10[2], ym0b), f[0]),
                                    VLERP(VSUB(R11[1], ym1a), VSUB(R11[2], ym1b), f[0]), f[2]));
                e1 = VMUL(s1, VLERP(VLERP(VSUB(y20a, R00[1]), VSUB(y20b, R00[2]), f[0]),
                                    VLERP(VSUB(y21a, R01[1]), VSUB(y21b, R01[2]), f[0]), f[2]));
                gy = VLERP(e0, e1, f[1]);
                s0 = VBLEND(VSET1(c->gsc[2]), VSET1(c->gsf[2]), IASF(ICMPEQ(ciz, ISET1(0))));
                s1 = VBLEND(VSET1(c->gsc[2]), VSET1(c->gsf[2]), IASF(ICMPEQ(IADD(ciz, ISET1(1)), ISET1(c->last[2]))));
                e0 = VMUL(s0, VLERP(VLERP(VSUB(R01[1], zm0a), VSUB(R01[2], zm0b), f[0]),
                                    VLERP(VSUB(R11[1], zm1a), VSUB(R11[2], zm1b), f[0]), f[1]));
                e1 = VMUL(s1, VLERP(VLERP(VSUB(z20a, R00[1]), VSUB(z20b, R00[2]), f[0]),
                                    VLERP(VSUB(z21a, R10[1]), VSUB(z21b, R10[2]), f[0]), f[1]));
                gz = VLERP(e0, e1, f[2]);
                /* phong() of raycast.c */
                nm = VAND(VAND(VEQ(gx, gx), VEQ(gy, gy)), VEQ(gz, gz));
                gx = VAND(gx, nm);
                gy = VAND(gy, nm);
                gz = VAND(gz, nm);
                n2 = VADD(VADD(VMUL(gx, gx), VMUL(gy, gy)), VMUL(gz, gz));
                lit = VGT(n2, VSET1(1e-20f));
                inv = VDIV(one, VSQRT(n2));
                nx = VAND(VMUL(gx, inv), lit);
                ny = VAND(VMUL(gy, inv), lit);
                nz = VAND(VMUL(gz, inv), lit);
                d = VADD(VADD(VMUL(nx, VSET1(c->L[0])), VMUL(ny, VSET1(c->L[1]))), VMUL(nz, VSET1(c->L[2])));
                d = VBLEND(one, VABS(d), lit);
                s = VADD(VSET1(c->ka), VMUL(VSET1(c->kd), d));
                nh = VADD(VADD(VMUL(nx, VLOAD(L.H[0])), VMUL(ny, VLOAD(L.H[1]))), VMUL(nz, VLOAD(L.H[2])));
                nh = VABS(nh);
                if (c->shin_int > 0) {
                    VF x = nh;
                    int ni = c->shin_int;
                    sp = one;
                    while (ni) {
                        if (ni & 1) sp = VMUL(sp, x);
                        x = VMUL(x, x);
                        ni >>= 1;
                    }
                } else {
                    float t[W];
                    VSTORE(t, nh);
                    for (l = 0; l < W; l++) t[l] = powf(t[l], c->shin);
                    sp = VLOAD(t);
                }
                sp = VAND(VMUL(VSET1(c->ks), sp), lit);
                rgba[0] = VMIN(one, VADD(VMUL(rgba[0], s), sp));
                rgba[1] = VMIN(one, VADD(VMUL(rgba[1], s), sp));
                rgba[2] = VMIN(one, VADD(VMUL(rgba[2], s), sp));
            }
        } else {
            VF v000, v100, v010, v110, v001, v101, v011, v111;
            PK(pair)(type, vox, ib, 0, &v000, &v100);
            PK(pair)(type, vox, ib, sy, &v010, &v110);
            PK(pair)(type, vox, ib, sz, &v001, &v101);
            PK(pair)(type, vox, ib, sy + sz, &v011, &v111);
            u = VLERP(VLERP(VLERP(v000, v100, f[0]), VLERP(v010, v110, f[0]), f[1]),
                      VLERP(VLERP(v001, v101, f[0]), VLERP(v011, v111, f[0]), f[1]), f[2]);
            if (type != PVR_FLOAT32) u = VADD(VMUL(u, VSET1(c->vscale)), VSET1(c->voff));
            ok = VAND(ok, VEQ(u, u));
            PK(tf)(c, u, rgba);
            ok = VAND(ok, VGT(rgba[3], VZERO));
            if (mode == PVR_SHADE_GOURAUD && VMASK(ok)) {
                const char *sh = (const char *)c->shade;
                VI is = ISLL(bv, 1);
                VF s00, s10, s01, s11, t00, t10, t01, t11, s;
                PK(pair)(PVR_UINT16, sh, is, 0, &s00, &s10);
                PK(pair)(PVR_UINT16, sh, is, sy, &s01, &s11);
                PK(pair)(PVR_UINT16, sh, is, sz, &t00, &t10);
                PK(pair)(PVR_UINT16, sh, is, sy + sz, &t01, &t11);
                s = VLERP(VLERP(VLERP(s00, s10, f[0]), VLERP(s01, s11, f[0]), f[1]),
                          VLERP(VLERP(t00, t10, f[0]), VLERP(t01, t11, f[0]), f[1]), f[2]);
                s = VMUL(s, VSET1(c->shade_unit));
                rgba[0] = VMIN(one, VMUL(rgba[0], s));
                rgba[1] = VMIN(one, VMUL(rgba[1], s));
                rgba[2] = VMIN(one, VMUL(rgba[2], s));
            }
        }
        /* front-to-back compositing of the lanes that took an opaque sample */
        A = VLOAD(L.C[3]);
        {
            VF w = VMUL(VSUB(one, A), rgba[3]);
            VSTORE(L.C[0], VBLEND(VLOAD(L.C[0]), VADD(VLOAD(L.C[0]), VMUL(w, rgba[0])), ok));
            VSTORE(L.C[1], VBLEND(VLOAD(L.C[1]), VADD(VLOAD(L.C[1]), VMUL(w, rgba[1])), ok));
            VSTORE(L.C[2], VBLEND(VLOAD(L.C[2]), VADD(VLOAD(L.C[2]), VMUL(w, rgba[2])), ok));
            A = VBLEND(A, VADD(A, w), ok);
            VSTORE(L.C[3], A);
        }
        {
            /* lanes that terminated, and those past their last sample */
            int term = VMASK(VAND(ok, VGE(A, ert))), fin = term | PK(step)(&L, live & ~term);
            nt += (uint64_t)popcount8(term);
            for (; fin; fin &= fin - 1) {
                for (l = 0; !(fin >> l & 1); l++) continue;
                PK(finish)(&L, l, r);
            }
        }
    }
    *nsamp += ns;
    *nterm += nt;
    *nskip += nk;
}

#undef VLERP

/* The instance's entry points, one per (shading, voxel type); phong's
 * alone where PK_PHONG_ONLY is defined. */
#define PK_ENTRY1(NAME, MODE, TYPE)                                                                                \
    PK_ENTRY void PK(NAME)(const ray_ctx *c, const pvri_rays *r, uint64_t *n, uint64_t *t, uint64_t *s)           \
    {                                                                                                              \
        PK(cast)(c, MODE, TYPE, r, n, t, s);                                                                       \
    }
#ifndef PK_PHONG_ONLY
PK_ENTRY1(none_u8, PVR_SHADE_NONE, PVR_UINT8)
PK_ENTRY1(none_i16, PVR_SHADE_NONE, PVR_INT16)
PK_ENTRY1(none_u16, PVR_SHADE_NONE, PVR_UINT16)
PK_ENTRY1(none_f32, PVR_SHADE_NONE, PVR_FLOAT32)
PK_ENTRY1(gouraud_u8, PVR_SHADE_GOURAUD, PVR_UINT8)
PK_ENTRY1(gouraud_i16, PVR_SHADE_GOURAUD, PVR_INT16)
PK_ENTRY1(gouraud_u16, PVR_SHADE_GOURAUD, PVR_UINT16)
PK_ENTRY1(gouraud_f32, PVR_SHADE_GOURAUD, PVR_FLOAT32)
#endif
PK_ENTRY1(phong_u8, PVR_SHADE_PHONG, PVR_UINT8)
PK_ENTRY1(phong_i16, PVR_SHADE_PHONG, PVR_INT16)
PK_ENTRY1(phong_u16, PVR_SHADE_PHONG, PVR_UINT16)
PK_ENTRY1(phong_f32, PVR_SHADE_PHONG, PVR_FLOAT32)
#undef PK_ENTRY1
