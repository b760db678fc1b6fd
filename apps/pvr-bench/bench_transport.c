/*
 * bench_transport.c - `pvr-bench transport`: latency and bandwidth of each
 * transport backend, with memcpy of the same size as the yardstick.
 *
 * One command launches its own ranks. The parent re-executes itself
 * (/proc/self/exe) as a 2-rank job per backend:
 *   mpi:      mpirun --oversubscribe -np 2 SELF transport --worker --backend mpi ...
 *   shm, zmq: DIR/pvr-run -n 2 -t NAME -- SELF transport --worker --backend NAME ...
 * (DIR = the directory of pvr-bench, where pvr-run is built). Rank 0 of the
 * worker prints one "row,..." line per measurement on stdout; the parent
 * collects them, prints a table and optionally writes CSV. A backend that is
 * not built in, cannot start or fails is reported and the others still run.
 *
 * Measurements (each a median over many timed iterations, rank 0's clock):
 *   pingpong    8 bytes there and back; latency = half the round trip
 *   sendrecv    both ranks exchange N bytes at once (pvr_sendrecv); the
 *               bandwidth is N / time, i.e. per rank and direction
 *   put_fence   both ranks put N bytes into the other's window, then fence
 *   put_notify  both put N bytes, notify the other, wait for its notify
 *   memcpy      N bytes in one process (rank 0), measured in the same run;
 *               reported in the memcpy_GBps column of every row of size N
 * The first iteration of every size is a warm-up whose data is checked.
 */
#define _DEFAULT_SOURCE
#include <getopt.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include "bench_util.h"
#include "pvr/transport.h"

#ifndef PVR_VERSION
#define PVR_VERSION "unknown"
#endif

#define BT_DEFAULT_SIZES "1K,4K,16K,64K,256K,1M,4M,16M,64M"
#define BT_CSV_HEADER "backend,op,p,bytes,latency_us,bandwidth_GBps,memcpy_GBps"
#define BT_TAG 7
#define BT_BYTES_PER_SIZE ((size_t)512 << 20) /* bound on bytes moved per (op, size) */
#define BT_MAX_BACKENDS 8

typedef struct bt_opts {
    const char *backends;
    const char *sizes;
    const char *csv;
    int iters;
    double timeout_s;
    int worker;
    const char *backend;
} bt_opts;

static void bt_usage(FILE *f)
{
    fprintf(f,
            "usage: pvr-bench transport [--backends LIST] [--sizes LIST] [--iters N]\n"
            "                           [--csv FILE] [--timeout SECONDS]\n\n"
            "Measures every backend with 2 ranks it launches itself (mpirun for mpi,\n"
            "pvr-run for shm and zmq): 8-byte ping-pong latency (half round trip),\n"
            "pairwise sendrecv bandwidth, and put+fence / put+notify bandwidth where the\n"
            "backend has one-sided calls, each next to memcpy of the same size. Medians.\n\n"
            "options:\n"
            "  --backends LIST   comma-separated backends (default: all built in)\n"
            "  --sizes LIST      message sizes, bytes or K/M/G (default %s)\n"
            "  --iters N         timed iterations per measurement, at most (default 100;\n"
            "                    large sizes use fewer so each moves <= 512 MiB; the\n"
            "                    ping-pong uses 20*N)\n"
            "  --csv FILE        also write rows to FILE with the header\n"
            "                    %s\n"
            "  --timeout S       bound on each backend's run in seconds (default 300)\n"
            "  -h, --help        this text\n"
            "  -V, --version     the version\n\n"
            "examples:\n"
            "  pvr-bench transport\n"
            "  pvr-bench transport --backends shm,mpi --sizes 1K,64K,1M,16M --csv t.csv\n"
            "  pvr-bench transport --backends mpi --iters 20\n",
            BT_DEFAULT_SIZES, BT_CSV_HEADER);
}

/* ---------------------------------------------------------------- worker */

static void bt_fill(unsigned char *p, size_t n, int seed)
{
    for (size_t i = 0; i < n; i++) p[i] = (unsigned char)((i * 131u + (size_t)seed * 17u + 1u) & 0xffu);
}

static int bt_check(const unsigned char *p, size_t n, int seed)
{
    for (size_t i = 0; i < n; i++)
        if (p[i] != (unsigned char)((i * 131u + (size_t)seed * 17u + 1u) & 0xffu)) return -1;
    return 0;
}

typedef struct bt_worker {
    pvr_transport *t;
    const char *name;
    int rank, peer, size;
    unsigned char *sbuf, *rbuf, *mbuf;
    unsigned char *win;
} bt_worker;

static int bt_fail(bt_worker *w, const char *what, pvr_status s)
{
    fprintf(stderr, "pvr-bench[%s rank %d]: %s: %s (%s)\n", w->name, w->rank, what, pvr_strerror(s),
            pvr_transport_errmsg(w->t));
    return 1;
}

static void bt_row(const bt_worker *w, const char *op, size_t bytes, double sec, double memcpy_gbps)
{
    if (w->rank != 0) return;
    printf("row,%s,%s,%d,%zu,%.3f,%.4f,%.4f\n", w->name, op, w->size, bytes, sec * 1e6,
           sec > 0 ? (double)bytes / sec / 1e9 : 0.0, memcpy_gbps);
    fflush(stdout);
}

static size_t bt_iters_for(size_t n, int iters)
{
    size_t k = n ? BT_BYTES_PER_SIZE / n : (size_t)iters;
    if (k > (size_t)iters) k = (size_t)iters;
    if (k < 3) k = 3;
    return k;
}

static int bt_pingpong(bt_worker *w, int iters, double *samples)
{
    pvr_status s;
    size_t len;
    int n = 20 * iters, warm = 50;
    for (int i = -warm; i < n; i++) {
        double t0 = bench_now();
        if (w->rank == 0) {
            if ((s = pvr_send(w->t, w->peer, BT_TAG, w->sbuf, 8))) return bt_fail(w, "pingpong send", s);
            if ((s = pvr_recv(w->t, w->peer, BT_TAG, w->rbuf, 8, &len))) return bt_fail(w, "pingpong recv", s);
            if (len != 8) return bt_fail(w, "pingpong length", PVR_EPROTO);
            if (i >= 0) samples[i] = (bench_now() - t0) / 2.0;
        } else {
            if ((s = pvr_recv(w->t, w->peer, BT_TAG, w->rbuf, 8, &len))) return bt_fail(w, "pingpong recv", s);
            if ((s = pvr_send(w->t, w->peer, BT_TAG, w->sbuf, 8))) return bt_fail(w, "pingpong send", s);
        }
    }
    if (w->rank == 0 && bt_check(w->rbuf, 8, w->peer) != 0) {
        fprintf(stderr, "pvr-bench[%s]: pingpong data corrupted\n", w->name);
        return 1;
    }
    bt_row(w, "pingpong", 8, bench_median(samples, (size_t)n), 0.0);
    return 0;
}

static double bt_memcpy(bt_worker *w, size_t n, size_t iters, double *samples)
{
    for (size_t i = 0; i <= iters; i++) {
        double t0 = bench_now();
        memcpy(w->mbuf, w->sbuf, n);
        /* keep the copy observable so it is not optimized away */
        __asm__ __volatile__("" : : "r"(w->mbuf) : "memory");
        if (i > 0) samples[i - 1] = bench_now() - t0;
    }
    {
        double m = bench_median(samples, iters);
        return m > 0 ? (double)n / m / 1e9 : 0.0;
    }
}

/* op: 0 sendrecv, 1 put_fence, 2 put_notify */
static int bt_exchange(bt_worker *w, int op, size_t n, size_t iters, double *samples, double *med)
{
    static const char *const names[] = {"sendrecv", "put_fence", "put_notify"};
    pvr_status s;
    for (size_t i = 0; i <= iters; i++) {
        double t0;
        size_t got = 0;
        if (op != 0 && i == 0) memset(w->win, 0, n);
        if ((s = pvr_barrier(w->t))) return bt_fail(w, "barrier", s);
        t0 = bench_now();
        if (op == 0) {
            s = pvr_sendrecv(w->t, w->peer, BT_TAG, w->sbuf, n, w->peer, BT_TAG, w->rbuf, n, &got);
            if (s) return bt_fail(w, names[op], s);
            if (got != n) return bt_fail(w, "sendrecv length", PVR_EPROTO);
        } else {
            if ((s = pvr_put(w->t, w->peer, 0, w->sbuf, n))) return bt_fail(w, "put", s);
            if (op == 1) {
                if ((s = pvr_fence(w->t))) return bt_fail(w, "fence", s);
            } else {
                if ((s = pvr_notify(w->t, w->peer, BT_TAG))) return bt_fail(w, "notify", s);
                if ((s = pvr_wait(w->t, w->peer, BT_TAG))) return bt_fail(w, "wait", s);
            }
        }
        if (i > 0) {
            samples[i - 1] = bench_now() - t0;
        } else if (bt_check(op == 0 ? w->rbuf : w->win, n, w->peer) != 0) {
            fprintf(stderr, "pvr-bench[%s rank %d]: %s of %zu bytes delivered wrong data\n", w->name,
                    w->rank, names[op], n);
            return 1;
        }
    }
    *med = bench_median(samples, iters);
    return 0;
}

static int bt_worker_main(const bt_opts *o, const size_t *sizes, size_t nsizes)
{
    bt_worker w;
    pvr_err err;
    pvr_status s;
    size_t maxn = 8;
    double *samples = NULL;
    int rc = 1;
    unsigned caps;

    memset(&w, 0, sizeof w);
    w.name = o->backend;
    s = pvr_transport_open(o->backend, NULL, &w.t, &err);
    if (s) {
        fprintf(stderr, "pvr-bench[%s]: open: %s: %s\n", o->backend, pvr_strerror(s), err.msg);
        return 1;
    }
    w.rank = pvr_transport_rank(w.t);
    w.size = pvr_transport_size(w.t);
    if (w.size != 2) {
        fprintf(stderr, "pvr-bench[%s]: the worker needs exactly 2 ranks, has %d\n", w.name, w.size);
        goto done;
    }
    w.peer = 1 - w.rank;
    caps = pvr_transport_caps(w.t);
    for (size_t i = 0; i < nsizes; i++)
        if (sizes[i] > maxn) maxn = sizes[i];
    w.sbuf = malloc(maxn);
    w.rbuf = malloc(maxn);
    w.mbuf = malloc(maxn);
    samples = malloc((size_t)(20 * o->iters + 8) * sizeof *samples);
    if (!w.sbuf || !w.rbuf || !w.mbuf || !samples) {
        fprintf(stderr, "pvr-bench[%s]: out of memory for %zu-byte buffers\n", w.name, maxn);
        goto done;
    }
    bt_fill(w.sbuf, maxn, w.rank);
    memset(w.rbuf, 0, maxn); /* touch every page before timing */
    memset(w.mbuf, 0, maxn);

    if (bt_pingpong(&w, o->iters, samples)) goto done;

    if (caps & PVR_CAP_ONE_SIDED) {
        void *base = NULL;
        if ((s = pvr_transport_expose(w.t, maxn, &base))) {
            bt_fail(&w, "expose", s);
            goto done;
        }
        w.win = base;
    }
    for (size_t k = 0; k < nsizes; k++) {
        size_t n = sizes[k], it = bt_iters_for(n, o->iters);
        double mc = 0.0, med;
        if (w.rank == 0) mc = bt_memcpy(&w, n, it, samples);
        if (bt_exchange(&w, 0, n, it, samples, &med)) goto done;
        bt_row(&w, "sendrecv", n, med, mc);
        if (caps & PVR_CAP_ONE_SIDED) {
            if (bt_exchange(&w, 1, n, it, samples, &med)) goto done;
            bt_row(&w, "put_fence", n, med, mc);
        }
        if ((caps & PVR_CAP_ONE_SIDED) && (caps & PVR_CAP_NOTIFY)) {
            if (bt_exchange(&w, 2, n, it, samples, &med)) goto done;
            bt_row(&w, "put_notify", n, med, mc);
        }
    }
    if (w.win && (s = pvr_transport_unexpose(w.t))) {
        bt_fail(&w, "unexpose", s);
        goto done;
    }
    if ((s = pvr_barrier(w.t))) {
        bt_fail(&w, "final barrier", s);
        goto done;
    }
    rc = 0;
done:
    pvr_transport_close(w.t);
    free(w.sbuf);
    free(w.rbuf);
    free(w.mbuf);
    free(samples);
    return rc;
}

/* ---------------------------------------------------------------- parent */

typedef struct bt_row_rec {
    char backend[16], op[16];
    int p;
    size_t bytes;
    double lat_us, bw, mc;
} bt_row_rec;

typedef struct bt_collect {
    const char *backend;
    bt_row_rec *rows;
    size_t n, cap;
    int oom;
} bt_collect;

static void bt_on_line(const char *line, void *ctx)
{
    bt_collect *c = ctx;
    bt_row_rec r;
    char be[16], op[16];
    memset(&r, 0, sizeof r);
    if (strncmp(line, "row,", 4) == 0 &&
        sscanf(line + 4, "%15[^,],%15[^,],%d,%zu,%lf,%lf,%lf", be, op, &r.p, &r.bytes, &r.lat_us, &r.bw,
               &r.mc) == 7) {
        if (c->n == c->cap) {
            size_t nc = c->cap ? 2 * c->cap : 32;
            bt_row_rec *nr = realloc(c->rows, nc * sizeof *nr);
            if (!nr) {
                c->oom = 1;
                return;
            }
            c->rows = nr;
            c->cap = nc;
        }
        memcpy(r.backend, be, sizeof be);
        memcpy(r.op, op, sizeof op);
        c->rows[c->n++] = r;
        return;
    }
    if (*line) fprintf(stderr, "  [%s] %s\n", c->backend, line);
}

static int bt_parent(const bt_opts *o)
{
    char self[4096], dir[4096], runner[4200], iters[32];
    const char *names[BT_MAX_BACKENDS];
    char status[BT_MAX_BACKENDS][160];
    char blist[256];
    size_t nb = 0, before;
    bt_collect col;
    FILE *csv = NULL;
    int any_ok = 0;

    memset(&col, 0, sizeof col);
    if (bench_self_exe(self, sizeof self) != 0 || bench_self_dir(dir, sizeof dir) != 0) {
        fprintf(stderr, "pvr-bench: cannot resolve /proc/self/exe\n");
        return 1;
    }
    snprintf(runner, sizeof runner, "%s/pvr-run", dir);
    snprintf(iters, sizeof iters, "%d", o->iters);
    if (o->backends) {
        char *save = NULL, *tok;
        snprintf(blist, sizeof blist, "%s", o->backends);
        for (tok = strtok_r(blist, ",", &save); tok && nb < BT_MAX_BACKENDS; tok = strtok_r(NULL, ",", &save))
            names[nb++] = tok;
    } else {
        /* shm, zmq, mpi order when built in */
        static const char *const order[] = {"shm", "zmq", "mpi"};
        for (size_t i = 0; i < 3; i++)
            if (pvr_transport_available(order[i])) names[nb++] = order[i];
    }
    if (nb == 0) {
        fprintf(stderr, "pvr-bench: no backends to measure\n");
        return 1;
    }
    if (o->csv && !(csv = bench_csv_open(o->csv, BT_CSV_HEADER))) {
        perror(o->csv);
        return 1;
    }
    /* mpirun refuses to run as root without these; harmless otherwise */
    setenv("OMPI_ALLOW_RUN_AS_ROOT", "1", 1);
    setenv("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1", 1);

    for (size_t b = 0; b < nb; b++) {
        const char *be = names[b];
        char *argv[24];
        int a = 0, rc;
        if (strcmp(be, "mpi") != 0 && strcmp(be, "shm") != 0 && strcmp(be, "zmq") != 0) {
            snprintf(status[b], sizeof status[b], "unknown backend");
            continue;
        }
        if (!pvr_transport_available(be)) {
            snprintf(status[b], sizeof status[b], "not built in");
            continue;
        }
        if ((a = bench_launcher_argv(argv, be, "2", runner)) < 0) {
            snprintf(status[b], sizeof status[b], "skipped: %.100s not found", runner);
            continue;
        }
        argv[a++] = self;
        argv[a++] = "transport";
        argv[a++] = "--worker";
        argv[a++] = "--backend";
        argv[a++] = (char *)be;
        argv[a++] = "--sizes";
        argv[a++] = (char *)o->sizes;
        argv[a++] = "--iters";
        argv[a++] = iters;
        argv[a] = NULL;
        fprintf(stderr, "pvr-bench: measuring %s ...\n", be);
        col.backend = be;
        before = col.n;
        rc = bench_run_child(argv, o->timeout_s, bt_on_line, &col);
        if (rc == 0 && col.n > before) {
            snprintf(status[b], sizeof status[b], "ok (%zu rows)", col.n - before);
            any_ok = 1;
        } else if (rc == -2) {
            snprintf(status[b], sizeof status[b], "FAILED: timed out after %.0f s (%zu rows)", o->timeout_s,
                     col.n - before);
        } else if (rc == 127 && col.n == before) {
            snprintf(status[b], sizeof status[b], "FAILED: could not run %.100s (exit 127)", argv[0]);
        } else if (rc == -1) {
            snprintf(status[b], sizeof status[b], "FAILED: could not start %s", argv[0]);
        } else {
            snprintf(status[b], sizeof status[b], "FAILED: exit status %d (%zu rows)", rc, col.n - before);
        }
    }

    if (col.n) {
        static const char *const head[] = {"backend", "op",    "p",          "bytes",
                                           "latency_us", "GB/s", "memcpy GB/s", "of memcpy"};
        bench_table tb;
        bench_table_init(&tb, 8, head);
        for (size_t i = 0; i < col.n; i++) {
            const bt_row_rec *r = &col.rows[i];
            char p[16], by[32], lat[32], bw[32], mc[32], frac[32];
            const char *cells[8];
            snprintf(p, sizeof p, "%d", r->p);
            bench_fmt_bytes(r->bytes, by, sizeof by);
            snprintf(lat, sizeof lat, "%.2f", r->lat_us);
            snprintf(bw, sizeof bw, "%.3f", r->bw);
            if (r->mc > 0) {
                snprintf(mc, sizeof mc, "%.3f", r->mc);
                snprintf(frac, sizeof frac, "%.0f%%", 100.0 * r->bw / r->mc);
            } else {
                snprintf(mc, sizeof mc, "-");
                snprintf(frac, sizeof frac, "-");
            }
            cells[0] = r->backend; cells[1] = r->op; cells[2] = p; cells[3] = by;
            cells[4] = lat; cells[5] = bw; cells[6] = mc; cells[7] = frac;
            bench_table_row(&tb, cells);
            if (csv && r->mc > 0)
                fprintf(csv, "%s,%s,%d,%zu,%.3f,%.4f,%.4f\n", r->backend, r->op, r->p, r->bytes, r->lat_us,
                        r->bw, r->mc);
            else if (csv) /* no memcpy yardstick for the ping-pong: empty field */
                fprintf(csv, "%s,%s,%d,%zu,%.3f,%.4f,\n", r->backend, r->op, r->p, r->bytes, r->lat_us,
                        r->bw);
        }
        bench_table_print(&tb, stdout);
        bench_table_free(&tb);
    }
    printf("\nbackends:\n");
    for (size_t b = 0; b < nb; b++) printf("  %-4s %s\n", names[b], status[b]);
    if (col.oom) printf("  (some rows were dropped: out of memory)\n");
    if (csv) {
        if (fclose(csv) != 0) {
            perror(o->csv);
            any_ok = 0;
        } else {
            printf("csv: %s\n", o->csv);
        }
    }
    free(col.rows);
    return any_ok ? 0 : 1;
}

/* ---------------------------------------------------------------- entry */

int bench_transport_main(int argc, char **argv)
{
    static const struct option longopts[] = {
        {"backends", required_argument, NULL, 'b'}, {"sizes", required_argument, NULL, 's'},
        {"iters", required_argument, NULL, 'i'},    {"csv", required_argument, NULL, 'c'},
        {"timeout", required_argument, NULL, 'T'},  {"worker", no_argument, NULL, 'W'},
        {"backend", required_argument, NULL, 'B'},  {"help", no_argument, NULL, 'h'},
        {"version", no_argument, NULL, 'V'},        {NULL, 0, NULL, 0},
    };
    bt_opts o;
    size_t *sizes = NULL, nsizes = 0;
    char err[256];
    int c, rc;

    memset(&o, 0, sizeof o);
    o.sizes = BT_DEFAULT_SIZES;
    o.iters = 100;
    o.timeout_s = 300;
    optind = 1;
    while ((c = getopt_long(argc, argv, "b:s:i:c:T:hV", longopts, NULL)) != -1) {
        char *end;
        switch (c) {
        case 'b': o.backends = optarg; break;
        case 's': o.sizes = optarg; break;
        case 'c': o.csv = optarg; break;
        case 'W': o.worker = 1; break;
        case 'B': o.backend = optarg; break;
        case 'i': {
            long v = strtol(optarg, &end, 10);
            if (*end || v < 1 || v > 100000) {
                fprintf(stderr, "pvr-bench transport: --iters must be 1..100000, got '%s'\n", optarg);
                return 2;
            }
            o.iters = (int)v;
            break;
        }
        case 'T': {
            double v = strtod(optarg, &end);
            if (*end || !(v > 0) || v > 86400) {
                fprintf(stderr, "pvr-bench transport: --timeout must be 0..86400 seconds, got '%s'\n",
                        optarg);
                return 2;
            }
            o.timeout_s = v;
            break;
        }
        case 'h': bt_usage(stdout); return 0;
        case 'V': printf("pvr-bench %s\n", PVR_VERSION); return 0;
        default: bt_usage(stderr); return 2;
        }
    }
    if (optind < argc) {
        fprintf(stderr, "pvr-bench transport: unexpected argument '%s'\n", argv[optind]);
        return 2;
    }
    if (bench_parse_size_list(o.sizes, &sizes, &nsizes, err, sizeof err) != 0) {
        fprintf(stderr, "pvr-bench transport: --sizes: %s\n", err);
        return 2;
    }
    for (size_t i = 0; i < nsizes; i++)
        if (sizes[i] == 0 || sizes[i] > ((size_t)1 << 32)) {
            fprintf(stderr, "pvr-bench transport: --sizes: %zu is outside 1 B .. 4 GiB\n", sizes[i]);
            free(sizes);
            return 2;
        }
    if (o.worker) {
        if (!o.backend) {
            fprintf(stderr, "pvr-bench transport: --worker needs --backend\n");
            free(sizes);
            return 2;
        }
        rc = bt_worker_main(&o, sizes, nsizes);
    } else {
        rc = bt_parent(&o);
    }
    free(sizes);
    return rc;
}
