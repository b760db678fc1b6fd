/*
 * frames.c - scenes with a known composite and frames on loop threads
 * (frames.h).
 */
#include "frames.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *const scene_names[SC_COUNT] = {"stack", "stack-back", "cube", "cube-ortho", "inside"};
const char *ip_scene_name(int kind) { return kind >= 0 && kind < SC_COUNT ? scene_names[kind] : "?"; }

const char *ip_path_name(int path)
{
    return path == PATH_INPLACE ? "in-place" : path == PATH_COPY ? "copy" : path == PATH_MIXED ? "mixed" : "?";
}

static unsigned long long lcg(unsigned long long *s)
{
    *s = *s * 6364136223846793005ULL + 1442695040888963407ULL;
    return *s >> 33;
}

static float frand(unsigned long long *s) { return (float)(lcg(s) % 100000) / 99999.0f; }

/* Entry and exit of the ray org + t dir into the box [lo, hi]; 0 on a miss. */
static int ray_box(const double org[3], const double dir[3], const double lo[3], const double hi[3], int ray,
                   double *tin, double *tout)
{
    double a = -1e300, b = 1e300;
    for (int k = 0; k < 3; k++) {
        if (fabs(dir[k]) < 1e-12) {
            if (org[k] <= lo[k] || org[k] >= hi[k]) return 0;
            continue;
        }
        double t1 = (lo[k] - org[k]) / dir[k], t2 = (hi[k] - org[k]) / dir[k];
        if (t1 > t2) {
            double x = t1;
            t1 = t2;
            t2 = x;
        }
        if (t1 > a) a = t1;
        if (t2 < b) b = t2;
    }
    if (ray && a < 0) a = 0; /* perspective: from the eye on */
    if (b - a <= 1e-3) return 0;
    *tin = a;
    *tout = b;
    return 1;
}

void ip_scene_make(ip_scene *sc, int kind, int p, int w, int h, unsigned seed)
{
    double eye[3], focus[3], up[3] = {0, 1, 0}, fov;
    int ortho, x, y, r;
    pvr_err err;
    size_t npx = (size_t)w * (size_t)h;
    unsigned long long s = (unsigned long long)seed * 2654435761ULL + (unsigned long long)kind * 97 + (unsigned)p;
    memset(sc, 0, sizeof *sc);
    sc->kind = kind;
    sc->p = p;
    sc->w = w;
    sc->h = h;
    switch (kind) {
    case SC_STACK: /* 16 ranks at most all split z: a stack of slabs, seen through */
    case SC_STACK_BACK:
        sc->gdims[0] = 9; sc->gdims[1] = 9; sc->gdims[2] = 200;
        ortho = 1;
        fov = 3.2;
        eye[0] = 4.3; eye[1] = 3.8; eye[2] = kind == SC_STACK ? -60 : 260;
        focus[0] = 3.9; focus[1] = 4.2; focus[2] = kind == SC_STACK ? 150 : 40;
        break;
    case SC_CUBE:
        sc->gdims[0] = 33; sc->gdims[1] = 33; sc->gdims[2] = 33;
        ortho = 0;
        fov = 45;
        eye[0] = 61.3; eye[1] = -43.1; eye[2] = 52.7;
        focus[0] = 16.2; focus[1] = 15.9; focus[2] = 16.4;
        up[0] = 0; up[1] = 0; up[2] = 1;
        break;
    case SC_CUBE_ORTHO:
        sc->gdims[0] = 33; sc->gdims[1] = 25; sc->gdims[2] = 41;
        ortho = 1;
        fov = 40;
        eye[0] = -31.7; eye[1] = 48.9; eye[2] = -22.3;
        focus[0] = 16.1; focus[1] = 12.2; focus[2] = 20.3;
        break;
    default: /* SC_INSIDE: the eye inside a brick, a wide view */
        sc->gdims[0] = 41; sc->gdims[1] = 33; sc->gdims[2] = 29;
        ortho = 0;
        fov = 100;
        eye[0] = 13.3; eye[1] = 17.7; eye[2] = 11.1;
        focus[0] = 35.2; focus[1] = 4.3; focus[2] = 20.9;
        up[0] = 0; up[1] = 0; up[2] = 1;
        break;
    }
    if (pvr_camera_lookat(&sc->cam, eye, focus, up, fov, ortho, w, h) != PVR_OK) abort();
    if (pvr_decomp_create(sc->gdims, p, &sc->d, &err) != PVR_OK) abort();
    sc->ref = calloc(npx * 4, sizeof(float));
    sc->ref_et = calloc(npx * 4, sizeof(float));
    for (r = 0; r < p; r++) {
        sc->part[r] = calloc(npx * 4, sizeof(float));
        sc->act[r].x0 = sc->act[r].y0 = sc->act[r].x1 = sc->act[r].y1 = 0;
    }
    for (y = 0; y < h; y++)
        for (x = 0; x < w; x++) {
            double org[3], dir[3], tin[IP_MAXP], tout;
            int hit[IP_MAXP], n = 0, ok = 1, ord[IP_MAXP];
            pvr_camera_ray(&sc->cam, x + 0.5, y + 0.5, org, dir);
            for (r = 0; r < p; r++) {
                int lo[3], hi[3];
                double blo[3], bhi[3];
                pvr_decomp_brick(sc->d, r, lo, hi);
                for (int k = 0; k < 3; k++) {
                    blo[k] = lo[k];
                    bhi[k] = hi[k];
                }
                hit[r] = ray_box(org, dir, blo, bhi, !ortho, &tin[r], &tout);
                if (hit[r]) ord[n++] = r;
            }
            /* sort the hit ranks by entry (insertion; n <= 16) */
            for (int i = 1; i < n; i++)
                for (int j = i; j > 0 && tin[ord[j]] < tin[ord[j - 1]]; j--) {
                    int q = ord[j];
                    ord[j] = ord[j - 1];
                    ord[j - 1] = q;
                }
            for (int i = 1; i < n; i++)
                if (tin[ord[i]] - tin[ord[i - 1]] < 1e-3) ok = 0;
            if (!ok) continue;
            if (n > 1) sc->layered_px++;
            {
                float acc[4] = {0, 0, 0, 0}, acc_et[4] = {0, 0, 0, 0};
                for (int i = 0; i < n; i++) {
                    float *px = sc->part[ord[i]] + 4 * ((size_t)y * (size_t)w + (size_t)x), al, t;
                    pvr_rect one = {x, y, x + 1, y + 1};
                    if (ord[i] % 7 == 5) continue;  /* a rank that renders nothing */
                    if (lcg(&s) % 4 == 0) continue; /* a hole */
                    al = 0.1f + 0.8f * frand(&s);
                    px[0] = al * frand(&s);
                    px[1] = al * frand(&s);
                    px[2] = al * frand(&s);
                    px[3] = al;
                    sc->act[ord[i]] = pvr_rect_union(sc->act[ord[i]], one);
                    t = 1.0f - acc[3];
                    for (int c = 0; c < 4; c++) acc[c] += t * px[c];
                    if (acc_et[3] < IP_ERT) { /* the ray goes on only while not opaque enough */
                        t = 1.0f - acc_et[3];
                        for (int c = 0; c < 4; c++) acc_et[c] += t * px[c];
                    }
                }
                memcpy(sc->ref + 4 * ((size_t)y * (size_t)w + (size_t)x), acc, sizeof acc);
                memcpy(sc->ref_et + 4 * ((size_t)y * (size_t)w + (size_t)x), acc_et, sizeof acc_et);
            }
        }
}

void ip_scene_free(ip_scene *sc)
{
    for (int r = 0; r < sc->p; r++) free(sc->part[r]);
    free(sc->ref);
    free(sc->ref_et);
    pvr_decomp_destroy(sc->d);
    memset(sc, 0, sizeof *sc);
}

double ip_diff(const float *a, const float *b, size_t n)
{
    double m = 0;
    for (size_t i = 0; i < n; i++) {
        double d = fabs((double)a[i] - (double)b[i]);
        if (!(d <= 1e30)) return 1e30; /* NaN */
        if (d > m) m = d;
    }
    return m;
}

/* One composite + gather on img; rank 0's result into out_px. */
static pvr_status frame_once(ip_frame *f, int rank, pvr_transport *w, pvr_image *img, float *out_px,
                             pvr_status *comp, pvr_status *gath, pvr_err *err)
{
    const ip_scene *sc = f->sc;
    pvr_composite_job job;
    pvr_rect piece = {0, 0, 0, 0};
    pvr_status s;
    memcpy(pvr_image_pixels(img), sc->part[rank], (size_t)sc->w * (size_t)sc->h * 4 * sizeof(float));
    pvr_image_set_active(img, sc->act[rank]);
    memset(&job, 0, sizeof job);
    job.t = w;
    job.decomp = sc->d;
    job.cam = &sc->cam;
    for (int k = 0; k < 3; k++) job.spacing[k] = 1;
    job.flags = f->flags | (f->path == PATH_MIXED && rank % 3 == 1 ? PVR_COMPOSITE_COPY : 0);
    job.ert = f->ert;
    s = *comp = pvr_composite(f->strategy, &job, img, &piece, &f->st[rank], err);
    if (s == PVR_OK) {
        pvr_image *out = NULL;
        if (rank == 0 && pvr_image_create(sc->w, sc->h, &out) == PVR_OK) {
            float *px = pvr_image_pixels(out);
            for (size_t i = 0; i < (size_t)sc->w * (size_t)sc->h * 4; i++) px[i] = NAN;
        }
        s = *gath = pvr_gather_image_job(&job, img, piece, out, &f->st[rank], err);
        if (out) {
            memcpy(out_px, pvr_image_cpixels(out), (size_t)sc->w * (size_t)sc->h * 4 * sizeof(float));
            pvr_image_destroy(out);
        }
    }
    return s;
}

static void frame_rank(int rank, void *arg)
{
    ip_frame *f = arg;
    const ip_scene *sc = f->sc;
    pvr_err err = {{0}};
    pvr_transport *t, *w = NULL;
    pvr_image *img = NULL;
    pvr_status s, c2, g2;
    int shared = f->path == PATH_INPLACE || (f->path == PATH_MIXED && rank % 3 != 2);
    f->final[rank] = f->setup[rank] = f->comp[rank] = f->gath[rank] = f->final2[rank] = PVR_ECANCELED;
    if (f->backend) {
        pvr_transport_config cfg;
        pvr_transport_config_default(&cfg);
        cfg.rank = rank;
        cfg.size = sc->p;
        cfg.job = f->shm_job;
        cfg.timeout_ms = f->timeout_ms;
        if (pvr_transport_open(f->backend, &cfg, &t, &err) != PVR_OK) t = NULL;
    } else {
        t = ip_open(f->job, rank, f->timeout_ms, &err);
    }
    if (!t) {
        snprintf(f->err[rank], sizeof f->err[rank], "open: %s", err.msg);
        if (f->keep_open) pthread_barrier_wait(&f->done);
        return;
    }
    if ((s = pvr_transport_fault_wrap(t, rank == f->fault_rank ? &f->spec : NULL, &w, &err)) != PVR_OK) {
        f->setup[rank] = f->final[rank] = s;
        snprintf(f->err[rank], sizeof f->err[rank], "wrap: %s", err.msg);
        pvr_transport_close(t);
        if (f->keep_open) pthread_barrier_wait(&f->done);
        return;
    }
    if (shared) {
        s = pvr_image_create_shared(w, sc->w, sc->h, &img);
    } else {
        s = PVR_OK;
        if (f->path == PATH_MIXED) { /* expose is collective: a window, unused */
            void *base;
            s = pvr_transport_expose(w, (size_t)sc->w * (size_t)sc->h * 4 * sizeof(float), &base);
        }
        if (s == PVR_OK) s = pvr_image_create(sc->w, sc->h, &img);
    }
    f->setup[rank] = s;
    if (s == PVR_OK) s = frame_once(f, rank, w, img, f->out, &f->comp[rank], &f->gath[rank], &err);
    else snprintf(err.msg, sizeof err.msg, "image: %s (%s)", pvr_status_name(s), pvr_transport_errmsg(w));
    f->final[rank] = s;
    if (s) snprintf(f->err[rank], sizeof f->err[rank], "%s", err.msg);
    f->calls[rank] = pvr_fault_calls(w, PVR_FAULT_OP_ALL);
    for (unsigned long i = 0; i < f->calls[rank] && i < IP_LOG; i++)
        f->cls[rank][i] = (unsigned short)pvr_fault_call_class(w, i + 1);
    if (rank == f->fault_rank) f->injected = pvr_fault_injected(w);
    if (f->retry && img) {
        pvr_fault_set(w, NULL); /* the retry itself is fault-free */
        f->final2[rank] = frame_once(f, rank, w, img, f->out2, &c2, &g2, &err);
    }
    pvr_image_destroy(img);
    if (f->keep_open) pthread_barrier_wait(&f->done);
    pvr_transport_close(w);
}

void ip_frame_run(ip_frame *f)
{
    const ip_scene *sc = f->sc;
    size_t n = (size_t)sc->w * (size_t)sc->h * 4;
    f->out = malloc(n * sizeof(float));
    f->out2 = malloc(n * sizeof(float));
    for (size_t i = 0; i < n; i++) f->out[i] = f->out2[i] = NAN;
    if (f->keep_open) pthread_barrier_init(&f->done, NULL, (unsigned)sc->p);
    if (pvr_loop_job_create(sc->p, f->path == PATH_COPY ? PVR_LOOP_NO_LOADSTORE : 0, &f->job) != PVR_OK) {
        f->finished = 0;
        return;
    }
    f->finished = ip_run_threads(sc->p, frame_rank, f, f->bound_ms ? f->bound_ms : 60000);
    pvr_loop_job_release(f->job);
    f->job = NULL;
    if (f->keep_open && f->finished) pthread_barrier_destroy(&f->done);
}

void ip_frame_free(ip_frame *f)
{
    free(f->out);
    free(f->out2);
    f->out = f->out2 = NULL;
}

const char *ip_frame_report(const ip_frame *f, char *buf, size_t cap)
{
    size_t o = 0;
    buf[0] = 0;
    for (int r = 0; r < f->sc->p && o + 1 < cap; r++) {
        int k = snprintf(buf + o, cap - o, "\n  rank %d: %s (setup %s, composite %s, gather %s, %lu calls) %s", r,
                         pvr_status_name(f->final[r]), pvr_status_name(f->setup[r]), pvr_status_name(f->comp[r]),
                         pvr_status_name(f->gath[r]), f->calls[r], f->err[r]);
        if (k < 0) break;
        o += (size_t)k;
    }
    return buf;
}
