/*
 * comm_check - one rank of a whole distributed frame on a communicator of
 * the host's own (an MPI program that initializes MPI itself).
 *
 *   mpirun -np P comm_check --comm MODE [--tag-ub N] [--scene SPEC]
 *                           [--strategies a,b,c] [--size WxH] [--tol T]
 *
 * MODE picks the communicator handed to the mpi transport:
 *   world     MPI_COMM_WORLD itself (the control);
 *   reversed  MPI_Comm_split of the world with reversed rank keys, so pvr's
 *             rank 0 (the one that reads and scatters) is world rank P - 1;
 *   group     MPI_Comm_create_group of world ranks P-1, P-2, .., 1 (that
 *             order): world rank 0 is outside the group and idles;
 *   halves    MPI_Comm_split into even and odd world ranks (reversed keys
 *             again), each half an independent job at the same time with
 *             its own scene and view.
 * On every communicator, pvr rank 0 renders the whole volume in one process
 * and compares each strategy's distributed image with it (early ray
 * termination off): "comm: MODE job J strategy S p P maxdiff D".
 *
 * The MPI calls the transport makes are watched through the MPI profiling
 * interface (this file defines MPI_Isend, MPI_Irecv and MPI_Improbe and
 * forwards them to PMPI_*): every MPI tag must be within 0..32767, the
 * standard's guaranteed MPI_TAG_UB, and none may travel on the host's
 * communicator or on MPI_COMM_WORLD (the transport must use its dups).
 * --tag-ub N makes MPI_Comm_get_attr(MPI_COMM_WORLD, MPI_TAG_UB) answer N,
 * as an MPI with the smallest legal bound would.
 *
 * After the frames, ranks 0 and 1 of each communicator exchange callers'
 * tags: the largest one pvr_transport_max_tag() promises goes through,
 * one above it (when there is one) is PVR_EINVAL naming the bound and
 * leaves the handle usable; tags beyond 32767 do not reach MPI unless the
 * bound allows them.
 *
 * Exit 0 when every check held on this rank, 1 when one failed, 2 on a
 * setup error. A transport error ends the job with MPI_Abort (the host
 * initialized MPI: transport.h).
 */
#include <mpi.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "pvr/pvr.h"

/* ------------------------------------------------ the profiling layer */

static MPI_Comm watch_host = MPI_COMM_NULL; /* the communicator given to pvr */
static int fake_ub;                         /* --tag-ub: 0 = MPI's own */
static struct {
    long calls;       /* tagged point-to-point calls seen */
    int max_tag;      /* largest MPI tag in them */
    int bad_tag;      /* first tag out of 0..limit, -1 none */
    long on_host;     /* calls on the host's communicator or the world */
} wire = {0, -1, -1, 0};
static int wire_limit = 32767;

static void watch(int tag, MPI_Comm comm)
{
    wire.calls++;
    if (tag > wire.max_tag) wire.max_tag = tag;
    if ((tag < 0 || tag > wire_limit) && wire.bad_tag < 0) wire.bad_tag = tag;
    if (comm == MPI_COMM_WORLD || (watch_host != MPI_COMM_NULL && comm == watch_host)) wire.on_host++;
}

int MPI_Isend(const void *buf, int count, MPI_Datatype dt, int dest, int tag, MPI_Comm comm, MPI_Request *req)
{
    watch(tag, comm);
    return PMPI_Isend(buf, count, dt, dest, tag, comm, req);
}

int MPI_Irecv(void *buf, int count, MPI_Datatype dt, int source, int tag, MPI_Comm comm, MPI_Request *req)
{
    watch(tag, comm);
    return PMPI_Irecv(buf, count, dt, source, tag, comm, req);
}

int MPI_Improbe(int source, int tag, MPI_Comm comm, int *flag, MPI_Message *msg, MPI_Status *status)
{
    watch(tag, comm);
    return PMPI_Improbe(source, tag, comm, flag, msg, status);
}

int MPI_Comm_get_attr(MPI_Comm comm, int keyval, void *value, int *flag)
{
    static int ub;
    if (fake_ub > 0 && comm == MPI_COMM_WORLD && keyval == MPI_TAG_UB) {
        ub = fake_ub;
        *(int **)value = &ub;
        *flag = 1;
        return MPI_SUCCESS;
    }
    return PMPI_Comm_get_attr(comm, keyval, value, flag);
}

/* ------------------------------------------------------------ the job */

static int w_rank = -1;

#define CHECK(cond, ...)                                                                   \
    do {                                                                                   \
        if (!(cond)) {                                                                     \
            fprintf(stderr, "comm_check[world %d]: check failed: %s: ", w_rank, #cond);    \
            fprintf(stderr, __VA_ARGS__);                                                  \
            fputc('\n', stderr);                                                           \
            fails++;                                                                       \
        }                                                                                  \
    } while (0)

/* Ends the whole job: after a transport error the host must not
 * MPI_Finalize (transport.h). */
static void die(const char *what, pvr_status s, const char *msg)
{
    fprintf(stderr, "comm_check[world %d]: %s: %s: %s\n", w_rank, what, pvr_strerror(s), msg ? msg : "");
    fflush(NULL);
    MPI_Abort(MPI_COMM_WORLD, 2);
    exit(2);
}

typedef struct job {
    const char *scene, *strategies;
    int w, h;
    double az, el, tol;
} job;

/* The frames on t, compared with a one-process render on pvr rank 0. */
static int run_frames(pvr_transport *t, const job *jb, const char *mode, int jid)
{
    int rank = pvr_transport_rank(t), fails = 0;
    pvr_ctx *ctx = NULL;
    pvr_volume *vol = NULL;
    pvr_tf *tf = NULL;
    pvr_image *img = NULL, *ref = NULL;
    pvr_camera cam;
    pvr_render_params rp;
    pvr_err e = {{0}};
    pvr_status s;
    char list[256], *tok, *save = NULL;
    double lo[3], hi[3];

    if ((s = pvr_ctx_create(t, "serial", &ctx, &e))) die("ctx_create", s, e.msg);
    if (rank == 0) {
        if ((s = pvr_volume_open(jb->scene, &vol, &e))) die("volume_open", s, e.msg);
        if ((s = pvr_tf_preset("transparent", &tf))) die("tf_preset", s, "");
    }
    if ((s = pvr_ctx_distribute(ctx, vol, NULL, &e))) die("distribute", s, e.msg);
    pvr_render_params_default(&rp);
    rp.ert = 1; /* no early termination: the images must agree to 1e-5 */
    pvr_ctx_volume_box(ctx, lo, hi);
    if ((s = pvr_camera_orbit(&cam, lo, hi, jb->az, jb->el, 1, 30, 0, jb->w, jb->h))) die("camera", s, "");
    if (rank == 0) {
        int d[3], l0[3] = {0, 0, 0}, h0[3];
        pvr_brick *b;
        pvr_render_params plain = rp;
        pvr_volume_dims(vol, d);
        h0[0] = d[0] - 1;
        h0[1] = d[1] - 1;
        h0[2] = d[2] - 1;
        if ((s = pvr_brick_create(vol, l0, h0, NULL, &b, &e))) die("brick_create", s, e.msg);
        if (pvr_image_create(jb->w, jb->h, &ref) || pvr_image_create(jb->w, jb->h, &img))
            die("image_create", PVR_ENOMEM, "");
        plain.skip_empty = 0; /* the reference is the plain path */
        s = pvr_render_brick(b, tf, &cam, &plain, ref, NULL, &e);
        pvr_brick_destroy(b);
        if (s) die("reference render", s, e.msg);
    }
    snprintf(list, sizeof list, "%s", jb->strategies);
    for (tok = strtok_r(list, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
        pvr_frame_stats st;
        if ((s = pvr_ctx_set_compositor(ctx, tok))) die("set_compositor", s, tok);
        if ((s = pvr_ctx_frame(ctx, &cam, tf, &rp, img, &st, &e))) die("frame", s, e.msg);
        if (rank == 0) {
            double d = pvr_image_max_abs_diff(ref, img), amax = 0;
            const float *px = pvr_image_cpixels(ref);
            int n;
            for (n = 0; n < jb->w * jb->h; n++)
                if (px[4 * n + 3] > amax) amax = px[4 * n + 3];
            printf("comm: %s job %d strategy %s p %d maxdiff %.3g max_alpha %.3f\n", mode, jid, tok,
                   pvr_transport_size(t), d, amax);
            CHECK(d <= jb->tol, "%s: distributed image differs from the one-process render by %g", tok, d);
            CHECK(amax >= 0.05, "the scene shows nothing (max alpha %g)", amax);
        }
    }
    pvr_image_destroy(img);
    pvr_image_destroy(ref);
    pvr_tf_destroy(tf);
    pvr_volume_destroy(vol);
    pvr_ctx_destroy(ctx);
    return fails;
}

/* Callers' tags between ranks 0 and 1 of t. */
static int run_user_tags(pvr_transport *t, int ub)
{
    int rank = pvr_transport_rank(t), fails = 0, max = pvr_transport_max_tag(t), i, v;
    int tags[4], nt = 0;
    size_t len;
    pvr_status s;
    int want_max = ub < PVR_TAG_USER_MAX - 1 ? ub : PVR_TAG_USER_MAX - 1;
    CHECK(max == want_max, "pvr_transport_max_tag %d, want %d", max, want_max);
    if (pvr_transport_size(t) < 2 || rank > 1) return fails;
    tags[nt++] = 0;
    tags[nt++] = 32767;
    tags[nt++] = max;
    for (i = 0; i < nt; i++) {
        v = 1000 + i;
        if (rank == 0) s = pvr_send(t, 1, tags[i], &v, sizeof v);
        else {
            v = -1;
            s = pvr_recv(t, 0, tags[i], &v, sizeof v, &len);
            CHECK(s != PVR_OK || v == 1000 + i, "tag %d: got %d", tags[i], v);
        }
        CHECK(s == PVR_OK, "tag %d: %s: %s", tags[i], pvr_status_name(s), pvr_transport_errmsg(t));
    }
    if (max < PVR_TAG_USER_MAX - 1) {
        char bound[32];
        v = 7;
        s = rank == 0 ? pvr_send(t, 1, max + 1, &v, sizeof v) : pvr_recv(t, 0, max + 1, &v, sizeof v, &len);
        snprintf(bound, sizeof bound, "%d", max);
        CHECK(s == PVR_EINVAL, "tag %d above the bound gave %s", max + 1, pvr_status_name(s));
        CHECK(strstr(pvr_transport_errmsg(t), bound) && strstr(pvr_transport_errmsg(t), "bound"),
              "message '%s' does not name the bound %s", pvr_transport_errmsg(t), bound);
        /* an argument error: the handle is still usable */
        v = 4242;
        if (rank == 0) s = pvr_send(t, 1, 5, &v, sizeof v);
        else {
            v = 0;
            s = pvr_recv(t, 0, 5, &v, sizeof v, &len);
            CHECK(v == 4242, "after the refused tag: got %d", v);
        }
        CHECK(s == PVR_OK, "after the refused tag: %s: %s", pvr_status_name(s), pvr_transport_errmsg(t));
    }
    return fails;
}

int main(int argc, char **argv)
{
    const char *mode = NULL;
    job jb = {"builtin:shells:40", "serial,direct-send,binary-swap", 96, 80, 30, 20, 1e-5};
    pvr_transport_config cfg;
    pvr_transport *t = NULL;
    pvr_err e = {{0}};
    pvr_status s;
    MPI_Comm comm = MPI_COMM_NULL;
    int ws, i, fails = 0, jid = 0, cr = -1, cp = 0, owned_comm = 0;

    for (i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!v) { fprintf(stderr, "comm_check: %s needs a value\n", a); return 2; }
        i++;
        if (!strcmp(a, "--comm")) mode = v;
        else if (!strcmp(a, "--tag-ub")) fake_ub = atoi(v);
        else if (!strcmp(a, "--scene")) jb.scene = v;
        else if (!strcmp(a, "--strategies")) jb.strategies = v;
        else if (!strcmp(a, "--tol")) jb.tol = atof(v);
        else if (!strcmp(a, "--size")) { if (sscanf(v, "%dx%d", &jb.w, &jb.h) != 2) return 2; }
        else if (!strcmp(a, "--transport")) { if (strcmp(v, "mpi")) return 2; }
        else { fprintf(stderr, "comm_check: unknown option %s\n", a); return 2; }
    }
    if (!mode || (strcmp(mode, "world") && strcmp(mode, "reversed") && strcmp(mode, "group") && strcmp(mode, "halves"))) {
        fprintf(stderr, "comm_check: --comm world|reversed|group|halves\n");
        return 2;
    }
    MPI_Init(&argc, &argv);
    MPI_Comm_rank(MPI_COMM_WORLD, &w_rank);
    MPI_Comm_size(MPI_COMM_WORLD, &ws);

    if (!strcmp(mode, "world")) {
        comm = MPI_COMM_WORLD;
    } else if (!strcmp(mode, "reversed")) {
        MPI_Comm_split(MPI_COMM_WORLD, 0, ws - 1 - w_rank, &comm);
        owned_comm = 1;
    } else if (!strcmp(mode, "group")) {
        MPI_Group world, sub;
        int *ranks = malloc((size_t)ws * sizeof *ranks), n = 0;
        if (!ranks || ws < 2) MPI_Abort(MPI_COMM_WORLD, 2);
        for (i = ws - 1; i >= 1; i--) ranks[n++] = i;
        MPI_Comm_group(MPI_COMM_WORLD, &world);
        MPI_Group_incl(world, n, ranks, &sub);
        if (w_rank != 0) {
            MPI_Comm_create_group(MPI_COMM_WORLD, sub, 99, &comm);
            owned_comm = 1;
        }
        MPI_Group_free(&sub);
        MPI_Group_free(&world);
        free(ranks);
    } else { /* halves */
        jid = w_rank % 2;
        MPI_Comm_split(MPI_COMM_WORLD, jid, ws - w_rank, &comm);
        owned_comm = 1;
        if (jid == 1) { /* the other job: another scene and view */
            jb.scene = "builtin:ml:36";
            jb.az = -50;
            jb.el = 35;
            jb.w = 88;
            jb.h = 72;
        }
    }

    if (comm != MPI_COMM_NULL) {
        int ub = fake_ub, flag = 0, *attr = NULL;
        MPI_Comm_rank(comm, &cr);
        MPI_Comm_size(comm, &cp);
        if (!ub) {
            PMPI_Comm_get_attr(MPI_COMM_WORLD, MPI_TAG_UB, &attr, &flag);
            ub = flag && attr ? *attr : 32767;
        }
        watch_host = comm;
        pvr_transport_config_default(&cfg);
        cfg.mpi_comm = &comm;
        cfg.timeout_ms = 20000;
        if ((s = pvr_transport_open("mpi", &cfg, &t, &e))) die("open", s, e.msg);
        CHECK(pvr_transport_rank(t) == cr && pvr_transport_size(t) == cp, "pvr rank %d of %d, communicator %d of %d",
              pvr_transport_rank(t), pvr_transport_size(t), cr, cp);
        fails += run_frames(t, &jb, mode, jid);
        if (cp > 1) CHECK(wire.calls > 0, "no MPI_Isend/Irecv/Improbe seen: the profiling layer is not in the path");
        CHECK(wire.bad_tag < 0, "the frames put MPI tag %d on the wire (limit %d)", wire.bad_tag, wire_limit);
        CHECK(wire.on_host == 0, "%ld calls on the host's communicator or MPI_COMM_WORLD", wire.on_host);
        if (pvr_transport_rank(t) == 0)
            printf("comm: %s job %d frames: %ld tagged calls, largest MPI tag %d\n", mode, jid, wire.calls, wire.max_tag);
        wire_limit = ub; /* callers' tags may use the whole bound */
        wire.bad_tag = -1;
        fails += run_user_tags(t, ub);
        CHECK(wire.bad_tag < 0, "MPI tag %d on the wire (limit %d)", wire.bad_tag, wire_limit);
        CHECK(wire.on_host == 0, "%ld calls on the host's communicator or MPI_COMM_WORLD", wire.on_host);
        if (pvr_barrier(t)) die("barrier", PVR_ETRANSPORT, pvr_transport_errmsg(t));
        pvr_transport_close(t);
        if (owned_comm) MPI_Comm_free(&comm);
    } else {
        printf("comm: world rank %d is outside the group and idles\n", w_rank);
    }
    MPI_Barrier(MPI_COMM_WORLD);
    MPI_Finalize();
    return fails ? 1 : 0;
}
