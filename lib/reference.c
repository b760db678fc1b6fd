/*
 * reference.c - the double-precision reference renderer and image error
 * metrics (see pvr/reference.h).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "pvri.h"
#include "pvr/reference.h"
#include <time.h>

static double ref_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

void pvr_reference_params_default(pvr_reference_params *p)
{
    if (!p) return;
    p->rate = 16;
    p->supersample = 2;
    p->field = NULL;
}

typedef struct ref_ctx {
    const pvr_volume *v;
    const pvr_tf *tf;
    const pvr_render_params *rp;
    pvr_field_fn field;
    double range[2], inv;
    double dt, r;          /* step (world) and dt / dt_ref */
    double L[3];
    double vhi[3];         /* index-space box 0..N-1 */
    double *vg;            /* per voxel: normalised value and gradient (4 doubles), the volume model */
} ref_ctx;

static double ref_voxel(const ref_ctx *c, int i, int j, int k)
{
    double x = pvr_volume_get(c->v, i, j, k);
    return isfinite(x) ? (x - c->range[0]) * c->inv : NAN;
}

/* Value (normalised) and gradient (normalised units per world unit) at
 * index-space point p. */
static void ref_sample(const ref_ctx *c, const double p[3], double *u, double g[3])
{
    const pvr_volume *v = c->v;
    int a;
    if (c->field) {
        double w[3], h[3];
        for (a = 0; a < 3; a++) {
            w[a] = v->origin[a] + p[a] * v->spacing[a];
            h[a] = 1e-4 * v->spacing[a];
        }
        *u = (c->field(w[0], w[1], w[2]) - c->range[0]) * c->inv;
        if (g) {
            g[0] = (c->field(w[0] + h[0], w[1], w[2]) - c->field(w[0] - h[0], w[1], w[2])) * c->inv / (2 * h[0]);
            g[1] = (c->field(w[0], w[1] + h[1], w[2]) - c->field(w[0], w[1] - h[1], w[2])) * c->inv / (2 * h[1]);
            g[2] = (c->field(w[0], w[1], w[2] + h[2]) - c->field(w[0], w[1], w[2] - h[2])) * c->inv / (2 * h[2]);
        }
        return;
    }
    {
        int ci[3], dx, dy, dz;
        double f[3], acc[4] = {0, 0, 0, 0};
        for (a = 0; a < 3; a++) {
            ci[a] = (int)p[a];
            if (ci[a] > v->dims[a] - 2) ci[a] = v->dims[a] - 2;
            f[a] = p[a] - ci[a];
        }
        for (dz = 0; dz < 2; dz++)
            for (dy = 0; dy < 2; dy++)
                for (dx = 0; dx < 2; dx++) {
                    const double *q = c->vg + 4 * ((size_t)(ci[0] + dx) +
                                                   (size_t)v->dims[0] * ((size_t)(ci[1] + dy) + (size_t)v->dims[1] * (size_t)(ci[2] + dz)));
                    double w = (dx ? f[0] : 1 - f[0]) * (dy ? f[1] : 1 - f[1]) * (dz ? f[2] : 1 - f[2]);
                    acc[0] += w * q[0];
                    acc[1] += w * q[1];
                    acc[2] += w * q[2];
                    acc[3] += w * q[3];
                }
        *u = acc[0];
        if (g) {
            g[0] = acc[1];
            g[1] = acc[2];
            g[2] = acc[3];
        }
    }
}

/* The volume model in double: normalised values and central-difference
 * gradients (one-sided on faces) per voxel, computed once per call. */
static double *ref_build_vg(const ref_ctx *c)
{
    const pvr_volume *v = c->v;
    size_t n = (size_t)v->dims[0] * (size_t)v->dims[1] * (size_t)v->dims[2];
    double *vg = malloc(n * 4 * sizeof(double));
    int k;
    if (!vg) return NULL;
#pragma omp parallel for schedule(static)
    for (k = 0; k < v->dims[2]; k++) {
        int i, j, a;
        for (j = 0; j < v->dims[1]; j++)
            for (i = 0; i < v->dims[0]; i++) {
                int q[3] = {i, j, k};
                double *o = vg + 4 * ((size_t)i + (size_t)v->dims[0] * ((size_t)j + (size_t)v->dims[1] * (size_t)k));
                o[0] = ref_voxel(c, i, j, k);
                for (a = 0; a < 3; a++) {
                    int lo[3] = {i, j, k}, hi[3] = {i, j, k};
                    if (q[a] > 0) lo[a]--;
                    if (q[a] < v->dims[a] - 1) hi[a]++;
                    o[1 + a] = (ref_voxel(c, hi[0], hi[1], hi[2]) - ref_voxel(c, lo[0], lo[1], lo[2])) /
                               ((hi[a] - lo[a]) * v->spacing[a]);
                }
            }
    }
    return vg;
}

static void ref_ray(const ref_ctx *c, const double org[3], const double dir[3], double out[4])
{
    const pvr_volume *v = c->v;
    double po[3], pd[3], t0 = -INFINITY, t1 = INFINITY, C[3] = {0, 0, 0}, A = 0, H[3], hn, t;
    long k, n;
    int a;
    out[0] = out[1] = out[2] = out[3] = 0;
    for (a = 0; a < 3; a++) {
        po[a] = (org[a] - v->origin[a]) / v->spacing[a];
        pd[a] = dir[a] / v->spacing[a];
        if (pd[a] == 0) {
            if (po[a] < 0 || po[a] > c->vhi[a]) return;
        } else {
            double ta = -po[a] / pd[a], tb = (c->vhi[a] - po[a]) / pd[a];
            if (ta > tb) { double x = ta; ta = tb; tb = x; }
            if (ta > t0) t0 = ta;
            if (tb < t1) t1 = tb;
        }
    }
    if (t0 < 0) t0 = 0;
    if (!(t0 < t1)) return;
    for (a = 0; a < 3; a++) H[a] = c->L[a] - dir[a];
    hn = sqrt(H[0] * H[0] + H[1] * H[1] + H[2] * H[2]);
    for (a = 0; a < 3; a++) H[a] = hn > 0 ? H[a] / hn : 0;
    n = (long)floor((t1 - t0) / c->dt + 0.5);
    for (k = 0; k < n; k++) {
        double p[3], u, g[3], rgba[4], x, al, s = 1, sp = 0, w;
        int lit = c->rp->shading != PVR_SHADE_NONE;
        t = t0 + (k + 0.5) * c->dt;
        for (a = 0; a < 3; a++) {
            p[a] = po[a] + t * pd[a];
            if (p[a] < 0) p[a] = 0;
            if (p[a] > c->vhi[a]) p[a] = c->vhi[a];
        }
        ref_sample(c, p, &u, lit ? g : NULL);
        if (u != u) continue;
        x = c->range[0] + u * (c->range[1] - c->range[0]);
        pvr_tf_eval(c->tf, x, c->range, rgba);
        al = pvr_opacity_correct(rgba[3], c->r);
        if (!(al > 0)) continue;
        if (lit) {
            double gn = sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
            double d = 1;
            if (gn > 1e-10 && isfinite(gn)) {
                double nrm[3] = {g[0] / gn, g[1] / gn, g[2] / gn};
                d = fabs(nrm[0] * c->L[0] + nrm[1] * c->L[1] + nrm[2] * c->L[2]);
                if (c->rp->shading == PVR_SHADE_PHONG)
                    sp = c->rp->specular * pow(fabs(nrm[0] * H[0] + nrm[1] * H[1] + nrm[2] * H[2]), c->rp->shininess);
            }
            s = c->rp->ambient + c->rp->diffuse * d;
        }
        w = (1 - A) * al;
        for (a = 0; a < 3; a++) {
            double col = rgba[a] * s + sp;
            C[a] += w * (col > 1 ? 1 : col);
        }
        A += w;
    }
    out[0] = C[0];
    out[1] = C[1];
    out[2] = C[2];
    out[3] = A;
}

pvr_status pvr_render_reference(const pvr_volume *v, const pvr_tf *tf, const pvr_camera *cam,
                                const pvr_render_params *rp, const pvr_reference_params *rf, pvr_image *out,
                                pvr_err *err)
{
    ref_ctx c;
    pvr_reference_params def;
    double minsp;
    int a, y, ss;
    if (!v || !tf || !cam || !rp || !out) return pvr_err_set(err, PVR_EINVAL, "reference: missing argument");
    if (!rf) {
        pvr_reference_params_default(&def);
        rf = &def;
    }
    if (rf->rate < 1 || rf->supersample < 1 || rf->supersample > 16)
        return pvr_err_set(err, PVR_EINVAL, "reference: rate must be >= 1 and supersample 1..16");
    if (out->width != cam->width || out->height != cam->height)
        return pvr_err_set(err, PVR_EINVAL, "reference: image and camera sizes differ");
    memset(&c, 0, sizeof c);
    c.v = v;
    c.tf = tf;
    c.rp = rp;
    c.field = rf->field;
    pvr_volume_range(v, c.range);
    c.inv = 1.0 / (c.range[1] - c.range[0]);
    {
        pvr_status s = pvri_check_ray_samples(v->dims, v->spacing, rf->rate, err);
        if (s) return s;
    }
    minsp = v->spacing[0];
    for (a = 1; a < 3; a++)
        if (v->spacing[a] < minsp) minsp = v->spacing[a];
    c.dt = minsp / rf->rate;
    c.r = 1.0 / rf->rate;
    pvr_light_dir(rp, cam, c.L);
    for (a = 0; a < 3; a++) c.vhi[a] = v->dims[a] - 1;
    ss = rf->supersample;
    if (!c.field && !(c.vg = ref_build_vg(&c))) return pvr_err_set(err, PVR_ENOMEM, "reference: out of memory");
    pvr_image_clear(out);
#pragma omp parallel for schedule(dynamic, 1)
    for (y = 0; y < cam->height; y++) {
        int x, sx, sy, ch;
        for (x = 0; x < cam->width; x++) {
            double acc[4] = {0, 0, 0, 0}, o4[4];
            float *px = out->px + 4 * ((size_t)y * (size_t)out->width + (size_t)x);
            for (sy = 0; sy < ss; sy++)
                for (sx = 0; sx < ss; sx++) {
                    double org[3], dir[3];
                    pvr_camera_ray(cam, x + (sx + 0.5) / ss, y + (sy + 0.5) / ss, org, dir);
                    ref_ray(&c, org, dir, o4);
                    for (ch = 0; ch < 4; ch++) acc[ch] += o4[ch];
                }
            for (ch = 0; ch < 4; ch++) px[ch] = (float)(acc[ch] / (ss * ss));
        }
    }
    out->active.x0 = out->active.y0 = 0;
    out->active.x1 = out->width;
    out->active.y1 = out->height;
    free(c.vg);
    return PVR_OK;
}

pvr_status pvr_image_compare(const pvr_image *img, const pvr_image *ref, pvr_image_error *e)
{
    size_t n, i;
    double s2 = 0, mx = 0;
    if (!img || !ref || !e || img->width != ref->width || img->height != ref->height) return PVR_EINVAL;
    n = (size_t)img->width * (size_t)img->height * 4;
    for (i = 0; i < n; i++) {
        double d = (double)img->px[i] - (double)ref->px[i];
        s2 += d * d;
        if (!(fabs(d) <= mx)) mx = fabs(d);
    }
    e->rmse = sqrt(s2 / (double)n);
    e->max_abs = mx;
    e->psnr = e->rmse > 0 ? 20.0 * log10(1.0 / e->rmse) : INFINITY;
    return PVR_OK;
}

static int cmp_d(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

pvr_status pvr_choose_settings(const pvr_volume *v, const pvr_tf *tf, const pvr_camera *cam,
                               const pvr_render_params *base, double budget, int max_side, pvr_render_params *out,
                               double *err_out, double *time_out, int *met, pvr_err *err)
{
    static const double rates[] = {0.5, 1, 2, 4, 8};
    static const int sss[] = {1, 2};
    static const double erts[] = {0.99, 1};
    pvr_camera small;
    pvr_image *ref = NULL, *img = NULL;
    pvr_brick *b = NULL;
    pvr_reference_params rf;
    pvr_status s;
    double scale, best_t = INFINITY, best_e = INFINITY, acc_e = INFINITY, acc_t = 0;
    int lo[3] = {0, 0, 0}, hi[3], ir, ip, is, ie, have = 0;
    pvr_render_params acc_rp;
    if (!v || !tf || !cam || !base || !out || !(budget > 0) || max_side < 8)
        return pvr_err_set(err, PVR_EINVAL, "calibration: bad arguments (budget must be > 0)");
    small = *cam;
    scale = (double)max_side / (cam->width > cam->height ? cam->width : cam->height);
    if (scale < 1) {
        small.width = (int)(cam->width * scale + 0.5);
        small.height = (int)(cam->height * scale + 0.5);
        if (small.width < 1) small.width = 1;
        if (small.height < 1) small.height = 1;
    }
    if ((s = pvr_camera_update(&small))) return pvr_err_set(err, s, "calibration: bad camera");
    hi[0] = v->dims[0] - 1; hi[1] = v->dims[1] - 1; hi[2] = v->dims[2] - 1;
    if ((s = pvr_brick_create(v, lo, hi, NULL, &b, err))) return s;
    if ((s = pvr_image_create(small.width, small.height, &ref)) || (s = pvr_image_create(small.width, small.height, &img))) {
        pvr_err_set(err, s, "calibration: out of memory");
        goto out;
    }
    pvr_reference_params_default(&rf);
    if ((s = pvr_render_reference(v, tf, &small, base, &rf, ref, err))) goto out;
    acc_rp = *base;
    /* Candidates in order of expected cost (samples ~ rate x ss^2, a
     * little more with pre-integration); once one meets the budget, only
     * those whose expected cost is within 2x of it can still be faster. */
    {
        typedef struct cand { double cost; int ir, ip, is, ie; } cand;
        cand cs[5 * 2 * 2 * 2];
        int nc = 0, ic, j;
        double best_cost = INFINITY;
        for (ir = 0; ir < 5; ir++)
            for (ip = 0; ip < 2; ip++)
                for (is = 0; is < 2; is++)
                    for (ie = 0; ie < 2; ie++) {
                        cand x = {rates[ir] * sss[is] * sss[is] * (ip ? 1.3 : 1.0) * (ie ? 1.05 : 1.0), ir, ip, is, ie};
                        for (j = nc; j > 0 && cs[j - 1].cost > x.cost; j--) cs[j] = cs[j - 1];
                        cs[j] = x;
                        nc++;
                    }
        for (ic = 0; ic < nc; ic++) {
            pvr_render_params rp = *base;
            pvr_image_error e;
            double t[3];
            int k;
            if (cs[ic].cost > 2 * best_cost) break;
            rp.rate = rates[cs[ic].ir];
            rp.preintegrate = cs[ic].ip;
            rp.supersample = sss[cs[ic].is];
            rp.ert = erts[cs[ic].ie];
            if ((s = pvr_render_brick(b, tf, &small, &rp, img, NULL, err))) goto out; /* warm-up: caches */
            for (k = 0; k < 3; k++) {
                double t0 = ref_now();
                if ((s = pvr_render_brick(b, tf, &small, &rp, img, NULL, err))) goto out;
                t[k] = ref_now() - t0;
            }
            qsort(t, 3, sizeof t[0], cmp_d);
            pvr_image_compare(img, ref, &e);
            if (e.rmse < acc_e) {
                acc_e = e.rmse;
                acc_t = t[1];
                acc_rp = rp;
            }
            if (e.rmse <= budget && t[1] < best_t) {
                best_t = t[1];
                best_e = e.rmse;
                *out = rp;
                have = 1;
                if (cs[ic].cost < best_cost) best_cost = cs[ic].cost;
            }
        }
    }
    if (!have) {
        *out = acc_rp;
        best_e = acc_e;
        best_t = acc_t;
    }
    if (err_out) *err_out = best_e;
    if (time_out) *time_out = best_t;
    if (met) *met = have;
    s = PVR_OK;
out:
    pvr_image_destroy(ref);
    pvr_image_destroy(img);
    pvr_brick_destroy(b);
    return s;
}
