/*
 * pvr-render - the command-line volume renderer.
 *
 * Parses options (getopt_long), opens the volume and transfer function,
 * sets up the camera, renders, and writes the image atomically. Every bad
 * input exits non-zero with a message naming the problem; no partial file
 * is ever left behind.
 */
#include <errno.h>
#include <fcntl.h>
#include <stdint.h>
#include <sys/stat.h>
#include <getopt.h>
#include <limits.h>
#include <pthread.h>
#include <signal.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#if defined(__GLIBC__) || defined(__linux__)
#include <malloc.h>
#endif
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>
#include <cjson/cJSON.h>
#include "pvr/pvr.h"

typedef struct opts {
    const char *volume, *output, *tf, *raw, *data_root;
    int width, height;
    pvr_render_params rp;
    double az, el, zoom, fov;
    int have_eye, have_focus, have_up, ortho, json, quiet;
    const char *transport, *compositor;
    int frames;
    double orbit;
    int have_orbit;
    int no_ert;
    int dense;
    int copy; /* --no-in-place */
    unsigned wire; /* --wire: 0 (f32), PVR_COMPOSITE_WIRE_F16 or _U8 */
    double budget;
    int verify; /* --verify: check the frame against a converged reference */
    const char *decomp; /* --decomp kd|slabs|blocks:AxBxC: the in-situ path */
    int dgrid[3];       /* blocks:AxBxC */
    double eye[3], focus[3], up[3];
    float bg[3];
    int have_bg, alpha, show_bricks, gif, fps; /* --background, --alpha, --show-bricks, -o x.gif, --fps */
    int balance;                               /* --balance: pvr_balance */
    /* -o as a frame pattern (only with --frames > 1): the one %d field */
    int pat;               /* 1: the name holds a field */
    size_t pat_at, pat_len; /* where the field starts, its length */
    int pat_width, pat_zero;
} opts;

static const char *prog = "pvr-render";

static void usage(FILE *f)
{
    fprintf(f,
            "usage: pvr-render [OPTIONS] VOLUME\n"
            "\n"
            "Ray casts a volume and writes the image.\n"
            "\n"
            "  VOLUME                 a .nrrd/.nhdr file; a raw file with --raw XxYxZ:TYPE[:SPACING];\n"
            "                         or builtin:head | builtin:ml:N[:TYPE] | builtin:shells:N[:TYPE]\n"
            "  -o, --output FILE      .png, .exr, .jpg or .gif (default pvr.png); with --frames, a\n"
            "                         .gif holds every frame as an animation\n"
            "  -s, --size WxH         image size (default 512x512)\n"
            "  -t, --tf NAME|FILE     a preset or a ParaView JSON file (default opaque); presets:\n"
            "                         opaque, transparent, ct-skin, ct-bone, ct-skin-bone,\n"
            "                         mri-head, mri-brain, rainbow, cool-warm, viridis\n"
            "  -S, --shading MODE     phong | gouraud | none (default phong)\n"
            "  -r, --rate R           samples per voxel along each ray (default 1)\n"
            "  -k, --supersample K    K x K rays per pixel (default 1)\n"
            "  -e, --ert A            early ray termination threshold, 1 = off (default 0.99)\n"
            "      --azimuth DEG --elevation DEG --zoom Z\n"
            "                         orbit camera around the volume centre (default 0 0 1); zoom 1\n"
            "                         fits the volume in view, zoom Z moves the eye Z times closer\n"
            "      --eye X,Y,Z --focus X,Y,Z\n"
            "                         look-at camera in world units (origin + index * spacing)\n"
            "      --up X,Y,Z         the up axis (default 0,0,-1): the look-at camera's up, or the\n"
            "                         axis the orbit camera's azimuth turns about\n"
            "      --fov DEG          vertical field of view (default 30)\n"
            "      --ortho            orthographic instead of perspective\n"
            "      --data-root DIR    a detached NRRD header may name data files only inside DIR\n"
            "      --raw XxYxZ:TYPE[:SPACING][:be]\n"
            "                         read VOLUME as headerless raw voxels (TYPE uint8, int16,\n"
            "                         uint16, float32; SPACING S or SX,SY,SZ)\n"
            "      --background R,G,B the image over this colour, 0..1, for every output (default:\n"
            "                         black for .png/.jpg/.gif, transparent for .exr)\n"
            "      --alpha            .png with straight (unassociated) alpha over no background\n"
            "      --show-bricks      each rank's part of the image in a tint of its own\n"
            "      --fps N            frames per second of a .gif animation (default 12)\n"
            "      --light X,Y,Z      a light fixed in the world, shining from direction X,Y,Z\n"
            "                         (default: a headlight; with a fixed light gouraud preshades\n"
            "                         once instead of every view)\n"
            );
    fprintf(f, /* in two parts: C99 compilers need only take 4095-character strings */
            "  -j, --threads N        worker threads per rank (default: the host's cores\n"
            "                         shared among the job's ranks on it)\n"
            "  -T, --transport NAME   mpi | shm | zmq: render distributed over the ranks of a job\n"
            "                         (default: PVR_TRANSPORT as pvr-run sets it, else one process)\n"
            "  -c, --compositor NAME  serial | direct-send | binary-swap | radix-k | radix-k:K\n"
            "                         (groups of at most K) | auto (the cost model's pick for\n"
            "                         p and the image size); default binary-swap\n"
            "  -n, --frames N         render N frames with the data resident (default 1)\n"
            "      --decomp LAYOUT    kd | slabs | blocks:AxBxC: each rank loads only its own block\n"
            "                         (the in-situ path, pvr_ctx_set_block; ghosts exchanged by pvr)\n"
            "                         instead of rank 0 reading and scattering the whole volume;\n"
            "                         raw files, raw-encoded NRRDs (pread of the block's rows) and\n"
            "                         builtin:ml / builtin:shells are read / evaluated on the block\n"
            "                         only; gzip/hex/ascii NRRDs and builtin:head are read whole\n"
            "      --orbit DEG        azimuth step between frames (default 360/N)\n"
            "      --preint           pre-integrated transfer function (needs --rate >= 0.5)\n"
            "      --balance MODE     how the ranks split the volume: cost (default) balances the\n"
            "                         macrocells the TF leaves non-empty (re-balanced when the TF\n"
            "                         changes, moving only the voxels that change owner); time\n"
            "                         then refines the split by the ranks' measured render times\n"
            "                         (up to 4 frames); cells gives every rank the same cells\n"
            "      --jitter           move each ray's samples along it by a fixed hash of its pixel\n"
            "                         (a fraction of a step): low rates show fine noise instead of\n"
            "                         rings; every rank agrees on it, so images stay p-invariant\n"
            );
    fprintf(f, /* two strings: C99 promises 4095 characters a literal */
            "      --error-budget E   choose rate, pre-integration, supersampling and early\n"
            "                         termination: the setting with the fewest samples whose RMSE\n"
            "                         against a converged double-precision reference stays under E,\n"
            "                         calibrated at the frame's resolution (on a few tiles where the\n"
            "                         image has content); prints what it chose, or that nothing met E\n"
            "                         and the best it found\n"
            "      --verify           with --error-budget: check the frame against a converged\n"
            "                         reference on sampled tiles; print the RMSE, the largest error\n"
            "                         and SSIM; exit status 3 when the RMSE exceeds E\n"
            "      --no-empty-skip    sample empty space too (no macrocell skipping, full footprints)\n"
            "      --no-sparse        send partial images dense (no run-length encoding)\n"
            "      --wire FORMAT      pixels between ranks as f32 (default, exact), f16 or u8\n"
            "                         (premultiplied 8-bit); blended in float either way\n"
            "      --no-in-place      shm: send pieces through the transport instead of letting\n"
            "                         peers read them in place from shared memory\n"
            "      --no-skip          the plain path: no empty-space skipping, no early ray\n"
            "                         termination, dense images (--no-empty-skip --ert 1 --no-sparse)\n"
            "      --json             print phase times and counters as one JSON object\n"
            "  -q, --quiet            print nothing on success\n"
            "  -h, --help             this text\n"
            "  -V, --version          the version\n"
            "\n"
            "examples:\n"
            "  pvr-render builtin:head -o head.png\n"
            "  pvr-render builtin:ml:128 --tf transparent --shading gouraud --rate 2 -o ml.exr\n"
            "  pvr-render data/brainsmall_128x128x84_uint8.nhdr --azimuth 90 --elevation 20\n"
            "  pvr-render vol.raw --raw 256x256x113:uint16:1,1,2 --tf skin.json --json\n"
            "  mpirun -np 8 pvr-render --transport mpi --compositor binary-swap builtin:ml:128\n"
            "  pvr-run -n 4 -t shm -- pvr-render --frames 36 builtin:head -o 'orbit%%03d.png'\n"
            "\n"
            "With --frames, an output name holding a printf %%d pattern gets every frame;\n"
            "otherwise the last frame is written. Only rank 0 writes.\n");
}

/* fmt is always a literal of this file (a user string goes in an argument) */
static int fail(const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 1, 2)))
#endif
    ;
static int fail(const char *fmt, ...)
{
    va_list ap;
    fprintf(stderr, "%s: ", prog);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    return 2;
}

static int parse_double(const char *s, double lo, double hi, int lo_open, double *out)
{
    char *end;
    double v;
    errno = 0;
    v = strtod(s, &end);
    if (end == s || *end || errno || !isfinite(v)) return -1;
    if (lo_open ? !(v > lo) : !(v >= lo)) return -1;
    if (!(v <= hi)) return -1;
    *out = v;
    return 0;
}

static int parse_int(const char *s, long lo, long hi, int *out)
{
    char *end;
    long v;
    errno = 0;
    v = strtol(s, &end, 10);
    if (end == s || *end || errno || v < lo || v > hi) return -1;
    *out = (int)v;
    return 0;
}

static int parse_vec3(const char *s, double v[3])
{
    char *end;
    int i;
    for (i = 0; i < 3; i++) {
        errno = 0;
        v[i] = strtod(s, &end);
        if (end == s || errno || !isfinite(v[i])) return -1;
        if (i < 2) {
            if (*end != ',') return -1;
            s = end + 1;
        } else if (*end) {
            return -1;
        }
    }
    return 0;
}

static int parse_size(const char *s, int *w, int *h)
{
    char *end;
    long a, b;
    errno = 0;
    a = strtol(s, &end, 10);
    if (end == s || (*end != 'x' && *end != 'X') || errno) return -1;
    s = end + 1;
    b = strtol(s, &end, 10);
    if (end == s || *end || errno) return -1;
    if (a < 1 || b < 1 || a > 16384 || b > 16384) return -1;
    *w = (int)a;
    *h = (int)b;
    return 0;
}

static int has_ext(const char *path, const char *ext)
{
    size_t n = strlen(path), m = strlen(ext), i;
    if (n <= m) return 0;
    for (i = 0; i < m; i++) {
        char c = path[n - m + i];
        if (c >= 'A' && c <= 'Z') c = (char)(c - 'A' + 'a');
        if (c != ext[i]) return 0;
    }
    return 1;
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/*
 * The output name as a frame pattern: literal text around at most one field
 * '%d', '%Nd' or '%0Nd' (N <= 9). Any other '%' is refused: the name is
 * never handed to printf as a format (a '%s' or '%n' from the command line
 * would read or write memory).
 */
static int parse_pattern(opts *o)
{
    const char *s = o->output, *pc;
    o->pat = 0;
    for (pc = strchr(s, '%'); pc; pc = strchr(pc + 1, '%')) {
        const char *q = pc + 1;
        int zero = 0, width = 0, digits = 0;
        if (*q == '0') {
            zero = 1;
            q++;
        }
        while (*q >= '0' && *q <= '9') {
            width = width * 10 + (*q++ - '0');
            if (++digits > 1) break;
        }
        if (*q != 'd' || digits > 1 || o->pat) return -1;
        o->pat = 1;
        o->pat_at = (size_t)(pc - s);
        o->pat_len = (size_t)(q + 1 - pc);
        o->pat_width = width;
        o->pat_zero = zero;
        pc = q;
    }
    return 0;
}

enum {
    OPT_AZ = 256, OPT_EL, OPT_ZOOM, OPT_EYE, OPT_FOCUS, OPT_UP, OPT_FOV, OPT_ORTHO, OPT_RAW, OPT_JSON,
    OPT_BG, OPT_ORBIT, OPT_NOSKIP, OPT_NOEMPTY, OPT_PREINT, OPT_BUDGET, OPT_NOSPARSE, OPT_LIGHT, OPT_NOINPLACE,
    OPT_DATAROOT, OPT_ALPHA, OPT_SHOWBRICKS, OPT_FPS, OPT_VERIFY, OPT_DECOMP, OPT_WIRE, OPT_JITTER, OPT_BALANCE
};

static int parse_args(int argc, char **argv, opts *o)
{
    static const struct option longopts[] = {
        {"output", required_argument, 0, 'o'},   {"size", required_argument, 0, 's'},
        {"tf", required_argument, 0, 't'},       {"shading", required_argument, 0, 'S'},
        {"rate", required_argument, 0, 'r'},     {"supersample", required_argument, 0, 'k'},
        {"ert", required_argument, 0, 'e'},      {"azimuth", required_argument, 0, OPT_AZ},
        {"elevation", required_argument, 0, OPT_EL}, {"zoom", required_argument, 0, OPT_ZOOM},
        {"eye", required_argument, 0, OPT_EYE},  {"focus", required_argument, 0, OPT_FOCUS},
        {"up", required_argument, 0, OPT_UP},    {"fov", required_argument, 0, OPT_FOV},
        {"ortho", no_argument, 0, OPT_ORTHO},    {"raw", required_argument, 0, OPT_RAW},
        {"threads", required_argument, 0, 'j'},  {"json", no_argument, 0, OPT_JSON},
        {"background", required_argument, 0, OPT_BG}, {"quiet", no_argument, 0, 'q'},
        {"help", no_argument, 0, 'h'},           {"version", no_argument, 0, 'V'},
        {"transport", required_argument, 0, 'T'}, {"compositor", required_argument, 0, 'c'},
        {"frames", required_argument, 0, 'n'},   {"orbit", required_argument, 0, OPT_ORBIT},
        {"no-skip", no_argument, 0, OPT_NOSKIP}, {"no-empty-skip", no_argument, 0, OPT_NOEMPTY},
        {"preint", no_argument, 0, OPT_PREINT}, {"error-budget", required_argument, 0, OPT_BUDGET},
        {"no-sparse", no_argument, 0, OPT_NOSPARSE}, {"light", required_argument, 0, OPT_LIGHT},
        {"no-in-place", no_argument, 0, OPT_NOINPLACE}, {"data-root", required_argument, 0, OPT_DATAROOT},
        {"alpha", no_argument, 0, OPT_ALPHA}, {"show-bricks", no_argument, 0, OPT_SHOWBRICKS},
        {"fps", required_argument, 0, OPT_FPS}, {"verify", no_argument, 0, OPT_VERIFY},
        {"decomp", required_argument, 0, OPT_DECOMP},
        {"wire", required_argument, 0, OPT_WIRE},
        {"jitter", no_argument, 0, OPT_JITTER}, {"balance", required_argument, 0, OPT_BALANCE},
        {0, 0, 0, 0}};
    int c;
    double v3[3];
    char num_a[32], num_b[32];
    memset(o, 0, sizeof *o);
    o->output = "pvr.png";
    o->tf = "opaque";
    o->width = o->height = 512;
    o->zoom = 1;
    o->fov = 30;
    o->frames = 1;
    o->compositor = "binary-swap";
    o->fps = 12;
    o->transport = getenv("PVR_TRANSPORT");
    if (o->transport && !*o->transport) o->transport = NULL;
    pvr_render_params_default(&o->rp);
    o->balance = PVR_BALANCE_COST;
    opterr = 0;
    while ((c = getopt_long(argc, argv, ":o:s:t:S:r:k:e:j:T:c:n:qhV", longopts, NULL)) != -1) {
        switch (c) {
        case 'o': o->output = optarg; break;
        case 's':
            if (parse_size(optarg, &o->width, &o->height))
                return fail("--size '%s': expected WxH with 1 <= W, H <= 16384%s", optarg, "");
            break;
        case 't': o->tf = optarg; break;
        case 'S':
            if (pvr_shading_parse(optarg, &o->rp.shading))
                return fail("--shading '%s': expected phong, gouraud or none%s", optarg, "");
            break;
        case 'r':
            if (parse_double(optarg, 0, 1024, 1, &o->rp.rate))
                return fail("--rate '%s': expected samples per voxel in (0, 1024]%s", optarg, "");
            break;
        case 'k':
            if (parse_int(optarg, 1, 16, &o->rp.supersample))
                return fail("--supersample '%s': expected an integer 1..16%s", optarg, "");
            break;
        case 'e':
            if (parse_double(optarg, 0, 1, 1, &o->rp.ert))
                return fail("--ert '%s': expected a threshold in (0, 1] (1 = off)%s", optarg, "");
            break;
        case OPT_AZ:
            if (parse_double(optarg, -1e6, 1e6, 0, &o->az)) return fail("--azimuth '%s': expected degrees%s", optarg, "");
            break;
        case OPT_EL:
            if (parse_double(optarg, -90, 90, 0, &o->el))
                return fail("--elevation '%s': expected degrees in [-90, 90]%s", optarg, "");
            break;
        case OPT_ZOOM:
            if (parse_double(optarg, 0, 1e6, 1, &o->zoom)) return fail("--zoom '%s': expected a number > 0%s", optarg, "");
            break;
        case OPT_EYE:
            if (parse_vec3(optarg, o->eye)) return fail("--eye '%s': expected X,Y,Z%s", optarg, "");
            o->have_eye = 1;
            break;
        case OPT_FOCUS:
            if (parse_vec3(optarg, o->focus)) return fail("--focus '%s': expected X,Y,Z%s", optarg, "");
            o->have_focus = 1;
            break;
        case OPT_UP:
            if (parse_vec3(optarg, o->up)) return fail("--up '%s': expected X,Y,Z%s", optarg, "");
            o->have_up = 1;
            break;
        case OPT_FOV:
            if (parse_double(optarg, 0, 179.9, 1, &o->fov))
                return fail("--fov '%s': expected degrees in (0, 180)%s", optarg, "");
            break;
        case OPT_ORTHO: o->ortho = 1; break;
        case OPT_RAW: o->raw = optarg; break;
        case OPT_DATAROOT: o->data_root = optarg; break;
        case 'j':
            if (parse_int(optarg, 1, 1024, &o->rp.threads)) return fail("--threads '%s': expected 1..1024%s", optarg, "");
            break;
        case OPT_JSON: o->json = 1; break;
        case OPT_BG:
            if (parse_vec3(optarg, v3) || v3[0] < 0 || v3[0] > 1 || v3[1] < 0 || v3[1] > 1 || v3[2] < 0 ||
                v3[2] > 1)
                return fail("--background '%s': expected R,G,B in [0, 1]%s", optarg, "");
            o->bg[0] = (float)v3[0]; o->bg[1] = (float)v3[1]; o->bg[2] = (float)v3[2];
            o->have_bg = 1;
            break;
        case OPT_ALPHA: o->alpha = 1; break;
        case OPT_SHOWBRICKS: o->show_bricks = 1; break;
        case OPT_BALANCE:
            if (strcmp(optarg, "cost") == 0) o->balance = PVR_BALANCE_COST;
            else if (strcmp(optarg, "time") == 0) o->balance = PVR_BALANCE_TIME;
            else if (strcmp(optarg, "cells") == 0) o->balance = PVR_BALANCE_CELLS;
            else return fail("--balance '%s': expected cost, time or cells%s", optarg, "");
            break;
        case OPT_FPS:
            if (parse_int(optarg, 1, 100, &o->fps)) return fail("--fps '%s': expected 1..100%s", optarg, "");
            break;
        case 'q': o->quiet = 1; break;
        case 'T':
            if (strcmp(optarg, "mpi") && strcmp(optarg, "shm") && strcmp(optarg, "zmq"))
                return fail("--transport '%s': expected mpi, shm or zmq%s", optarg, "");
            o->transport = optarg;
            break;
        case 'c':
            if (!pvr_compositor_available(optarg))
                return fail("--compositor '%s': expected serial, direct-send, binary-swap, radix-k, radix-k:K or auto%s",
                            optarg, "");
            o->compositor = optarg;
            break;
        case 'n':
            if (parse_int(optarg, 1, 100000, &o->frames)) return fail("--frames '%s': expected 1..100000%s", optarg, "");
            break;
        case OPT_NOSKIP: o->rp.skip_empty = 0; o->no_ert = 1; o->dense = 1; break;
        case OPT_NOSPARSE: o->dense = 1; break;
        case OPT_NOINPLACE: o->copy = 1; break;
        case OPT_WIRE:
            if (!strcmp(optarg, "f32")) o->wire = 0;
            else if (!strcmp(optarg, "f16")) o->wire = PVR_COMPOSITE_WIRE_F16;
            else if (!strcmp(optarg, "u8")) o->wire = PVR_COMPOSITE_WIRE_U8;
            else return fail("--wire '%s': expected f32, f16 or u8%s", optarg, "");
            break;
        case OPT_LIGHT:
            if (parse_vec3(optarg, o->rp.light) ||
                !(o->rp.light[0] != 0 || o->rp.light[1] != 0 || o->rp.light[2] != 0))
                return fail("--light '%s': expected a non-zero direction X,Y,Z%s", optarg, "");
            break;
        case OPT_NOEMPTY: o->rp.skip_empty = 0; break;
        case OPT_PREINT: o->rp.preintegrate = 1; break;
        case OPT_JITTER: o->rp.jitter = 1; break;
        case OPT_BUDGET:
            if (parse_double(optarg, 0, 1, 1, &o->budget))
                return fail("--error-budget '%s': expected an RMSE in (0, 1]%s", optarg, "");
            break;
        case OPT_VERIFY: o->verify = 1; break;
        case OPT_DECOMP: {
            char x1, x2, tail;
            o->decomp = optarg;
            if (strcmp(optarg, "kd") && strcmp(optarg, "slabs") &&
                (strncmp(optarg, "blocks:", 7) ||
                 sscanf(optarg + 7, "%d%c%d%c%d%c", &o->dgrid[0], &x1, &o->dgrid[1], &x2, &o->dgrid[2], &tail) != 5 ||
                 x1 != 'x' || x2 != 'x' || o->dgrid[0] < 1 || o->dgrid[1] < 1 || o->dgrid[2] < 1 ||
                 o->dgrid[0] > 4096 || o->dgrid[1] > 4096 || o->dgrid[2] > 4096))
                return fail("--decomp '%s': expected kd, slabs or blocks:AxBxC (A, B, C >= 1)%s", optarg, "");
            break;
        }
        case OPT_ORBIT:
            if (parse_double(optarg, -360, 360, 0, &o->orbit))
                return fail("--orbit '%s': expected degrees in [-360, 360]%s", optarg, "");
            o->have_orbit = 1;
            break;
        case 'h': usage(stdout); exit(0);
        case 'V': printf("pvr-render %s\n", pvr_version()); exit(0);
        case ':': return fail("option '%s' needs a value%s", argv[optind - 1], "");
        default: return fail("unknown option '%s' (see --help)%s", argv[optind - 1], "");
        }
    }
    if (optind != argc - 1) {
        if (optind >= argc) fprintf(stderr, "%s: no VOLUME given\n", prog);
        else fprintf(stderr, "%s: one VOLUME expected, got extra '%s'\n", prog, argv[optind + 1]);
        usage(stderr);
        return 2;
    }
    o->volume = argv[optind];
    if (!has_ext(o->output, ".png") && !has_ext(o->output, ".exr") && !has_ext(o->output, ".jpg") &&
        !has_ext(o->output, ".jpeg") && !has_ext(o->output, ".gif"))
        return fail("--output '%s': the file must end in .png, .exr, .jpg or .gif%s", o->output, "");
    o->gif = has_ext(o->output, ".gif") && o->frames > 1;
    if (o->alpha && !has_ext(o->output, ".png"))
        return fail("--alpha: straight alpha is written as PNG; '%s' is not a .png%s", o->output, "");
    if (o->alpha && o->have_bg)
        return fail("--alpha and --background exclude each other (alpha over no background, or the image over a "
                    "colour)%s%s", "", "");
    if (strlen(o->output) >= PATH_MAX - 16)
        return fail("--output: the name is too long (%s characters; the system allows %s)",
                    (snprintf(num_a, sizeof num_a, "%zu", strlen(o->output)), num_a),
                    (snprintf(num_b, sizeof num_b, "%d", PATH_MAX - 17), num_b));
    if (o->frames > 1 && !o->gif && parse_pattern(o))
        return fail("--output '%s': a name for several frames may hold one frame-number field (%%d, %%4d or "
                    "%%04d) and no other '%%'%s",
                    o->output, "");
    if (o->have_eye != o->have_focus)
        return fail("--eye and --focus go together%s%s", "", "");
    if (o->decomp && (o->verify || o->budget > 0))
        return fail("--decomp: --error-budget and --verify need the whole volume on rank 0; not with --decomp%s%s", "",
                    "");
    if (o->verify && !(o->budget > 0))
        return fail("--verify checks an error budget: give --error-budget E too%s%s", "", "");
    if (!o->have_orbit) o->orbit = o->frames > 1 ? 360.0 / o->frames : 0;
    if (o->no_ert) o->rp.ert = 1;
    {
        pvr_err e;
        if (pvr_render_params_check(&o->rp, &e)) return fail("%s%s", e.msg, "");
    }
    return 0;
}

/*
 * Signals. Every thread of this process (OpenMP workers, MPI's and zmq's
 * I/O threads, OIIO's) inherits a mask that blocks the terminating signals
 * (main blocks them before any thread exists), and one thread takes them
 * with sigwait. It lets a signal kill the process at once, except while an
 * image is being written: then it waits for the write (and its rename) to
 * finish. So no signal, on any thread, can leave a temporary or partial
 * image behind. SIGXFSZ (ulimit -f) is ignored, so an oversized write fails
 * with EFBIG and a message instead of killing the process mid-file.
 */
static pthread_mutex_t write_lock = PTHREAD_MUTEX_INITIALIZER;
static sigset_t term_set, wait_set; /* wait_set: term_set + the stop signal */
static pthread_t sig_thread;
static int sig_stop; /* SIGRTMIN: asks the thread to end at exit */

static void *signal_thread(void *arg)
{
    int sig = 0;
    (void)arg;
    for (;;) {
        if (sigwait(&wait_set, &sig) != 0) continue;
        if (sig == sig_stop) return NULL; /* the process is exiting */
        pthread_mutex_lock(&write_lock); /* a write under way lands first */
        signal(sig, SIG_DFL);
        {
            sigset_t one;
            sigemptyset(&one);
            sigaddset(&one, sig);
            pthread_sigmask(SIG_UNBLOCK, &one, NULL);
        }
        raise(sig); /* default action: the process ends by this signal */
        _exit(128 + sig);
    }
    return NULL;
}

/* At exit: end the signal thread and join it (so nothing of it is left). */
static void signals_stop(void)
{
    if (pthread_kill(sig_thread, sig_stop) == 0) pthread_join(sig_thread, NULL);
}

static int signals_setup(void)
{
    static const int sigs[] = {SIGINT, SIGTERM, SIGHUP, SIGQUIT, SIGUSR1, SIGUSR2, SIGALRM, SIGVTALRM, SIGPROF,
                               SIGXCPU};
    size_t i;
    sigemptyset(&term_set);
    for (i = 0; i < sizeof sigs / sizeof sigs[0]; i++) {
        struct sigaction old;
        /* A signal the caller set to be ignored stays ignored. */
        if (sigaction(sigs[i], NULL, &old) == 0 && old.sa_handler == SIG_IGN) continue;
        sigaddset(&term_set, sigs[i]);
    }
    sig_stop = SIGRTMIN;
    wait_set = term_set;
    sigaddset(&wait_set, sig_stop);
    signal(SIGXFSZ, SIG_IGN);
    if (pthread_sigmask(SIG_BLOCK, &wait_set, NULL) != 0) return -1;
    if (pthread_create(&sig_thread, NULL, signal_thread, NULL) != 0) {
        pthread_sigmask(SIG_UNBLOCK, &wait_set, NULL);
        return -1;
    }
    if (atexit(signals_stop) != 0) return -1;
    return 0;
}

static pvr_status write_image(const pvr_image *img, const char *name, const opts *o, pvr_err *err)
{
    pvr_write_opts wo;
    pvr_status s;
    memset(&wo, 0, sizeof wo);
    wo.alpha = o->alpha; /* the background, if any, is already in the image */
    pthread_mutex_lock(&write_lock);
    s = pvr_image_write_opts(img, name, &wo, err);
    pthread_mutex_unlock(&write_lock);
    return s;
}

static pvr_status write_anim(pvr_anim *an, pvr_err *err)
{
    pvr_status s;
    pthread_mutex_lock(&write_lock);
    s = pvr_anim_write(an, err);
    pthread_mutex_unlock(&write_lock);
    return s;
}

/* The output name of frame f (malloc'd): with --frames > 1 a pattern's
 * field gets the frame number, built by hand (never printf on user text). */
static char *frame_name(const opts *o, int f)
{
    size_t n = strlen(o->output);
    char num[32], *out;
    int k;
    if (!o->pat || o->frames <= 1) {
        out = malloc(n + 1);
        if (out) memcpy(out, o->output, n + 1);
        return out;
    }
    k = snprintf(num, sizeof num, o->pat_zero ? "%0*d" : "%*d", o->pat_width, f);
    if (k < 0) return NULL;
    out = malloc(n - o->pat_len + (size_t)k + 1);
    if (!out) return NULL;
    memcpy(out, o->output, o->pat_at);
    memcpy(out + o->pat_at, num, (size_t)k);
    memcpy(out + o->pat_at + (size_t)k, o->output + o->pat_at + o->pat_len, n - o->pat_at - o->pat_len + 1);
    return out;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static double median(double *v, int n)
{
    qsort(v, (size_t)n, sizeof *v, cmp_double);
    return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

/* Rank 0 reads the volume and TF; a failure is reported and the job told. */
static int load_inputs(const opts *o, pvr_volume **vol, pvr_tf **tf)
{
    pvr_err err = {{0}};
    pvr_status s;
    if (o->raw) {
        int rd[3];
        pvr_voxel_type ty;
        double sp[3];
        pvr_endian en;
        if (pvr_raw_spec_parse(o->raw, rd, &ty, sp, &en, &err)) {
            fprintf(stderr, "%s: --raw '%s': %s\n", prog, o->raw, err.msg);
            return 2;
        }
        s = pvr_volume_read_raw(o->volume, rd, ty, en, sp, vol, &err);
    } else {
        pvr_read_opts ro = {o->data_root, 0};
        s = pvr_volume_open_opts(o->volume, &ro, vol, &err);
    }
    if (s) {
        fprintf(stderr, "%s: %s\n", prog, err.msg[0] ? err.msg : pvr_strerror(s));
        return 1;
    }
    if ((s = pvr_tf_open_for(o->tf, *vol, tf, &err))) {
        fprintf(stderr, "%s: --tf '%s': %s\n", prog, o->tf, err.msg[0] ? err.msg : pvr_strerror(s));
        return 1;
    }
    {   /* opacity per unit distance needs the geometry (the reference renderer of --error-budget) */
        int d[3];
        double sp[3];
        pvr_volume_dims(*vol, d);
        pvr_volume_spacing(*vol, sp);
        pvr_tf_bind_volume(*tf, d, sp);
    }
    return 0;
}

static int make_camera(const opts *o, const pvr_ctx *ctx, int f, pvr_camera *cam)
{
    double up[3] = {0, 0, -1};
    pvr_err err = {{0}};
    if (o->have_up) memcpy(up, o->up, sizeof up);
    if (o->have_eye) {
        if (pvr_camera_lookat_err(cam, o->eye, o->focus, up, o->fov, o->ortho, o->width, o->height, &err)) {
            fprintf(stderr, "%s: bad look-at camera (--eye, --focus, --up): %s\n", prog, err.msg);
            return 1;
        }
    } else {
        double wlo[3], whi[3], diag = 0;
        int a;
        pvr_ctx_volume_box(ctx, wlo, whi);
        for (a = 0; a < 3; a++) diag += (whi[a] - wlo[a]) * (whi[a] - wlo[a]);
        if (!isfinite(diag) || !(diag > 0)) {
            fprintf(stderr,
                    "%s: cannot place the orbit camera: the volume's box (%g,%g,%g)-(%g,%g,%g) is %s"
                    " (check the spacing and origin)\n",
                    prog, wlo[0], wlo[1], wlo[2], whi[0], whi[1], whi[2], diag > 0 ? "too large" : "empty");
            return 1;
        }
        if (pvr_camera_orbit_up(cam, wlo, whi, o->az + f * o->orbit, o->el, o->zoom, o->fov, o->ortho, o->width,
                                o->height, up, &err)) {
            fprintf(stderr, "%s: cannot place the orbit camera (azimuth %g, elevation %g, zoom %g): %s\n", prog,
                    o->az + f * o->orbit, o->el, o->zoom, err.msg);
            return 1;
        }
    }
    return 0;
}

/* --- --decomp: every rank loads its own block (the in-situ path) ------------ */

/* This rank's box (point ownership: neighbours share their boundary plane)
 * of the layout over p ranks. */
static int decomp_box(const opts *o, const int dims[3], int p, int rank, int lo[3], int hi[3])
{
    pvr_err err = {{0}};
    int a, n[3] = {1, 1, p}, idx[3];
    if (!strcmp(o->decomp, "kd")) {
        pvr_decomp *d;
        if (pvr_decomp_create(dims, p, &d, &err)) {
            fprintf(stderr, "%s: --decomp kd: %s\n", prog, err.msg);
            return 1;
        }
        pvr_decomp_brick(d, rank, lo, hi);
        pvr_decomp_destroy(d);
        return 0;
    }
    if (o->decomp[0] == 'b') {
        memcpy(n, o->dgrid, sizeof n);
        if ((long long)n[0] * n[1] * n[2] != p) {
            fprintf(stderr, "%s: --decomp %s: %lld blocks for %d ranks (want one block per rank)\n", prog, o->decomp,
                    (long long)n[0] * n[1] * n[2], p);
            return 2;
        }
    }
    idx[0] = rank % n[0];
    idx[1] = rank / n[0] % n[1];
    idx[2] = rank / (n[0] * n[1]);
    for (a = 0; a < 3; a++) {
        lo[a] = (int)((long long)(dims[a] - 1) * idx[a] / n[a]);
        hi[a] = (int)((long long)(dims[a] - 1) * (idx[a] + 1) / n[a]);
        if (hi[a] <= lo[a]) {
            fprintf(stderr, "%s: --decomp %s: %d blocks along %c do not fit %d voxels (each needs a cell)\n", prog,
                    o->decomp, n[a], "xyz"[a], dims[a]);
            return 2;
        }
    }
    return 0;
}

typedef struct block_src {
    pvr_block b;
    void *mem;         /* the block's voxels when loaded alone */
    pvr_volume *whole; /* else the whole volume */
} block_src;

static size_t box_voxels(const int lo[3], const int hi[3])
{
    return (size_t)(hi[0] - lo[0] + 1) * (size_t)(hi[1] - lo[1] + 1) * (size_t)(hi[2] - lo[2] + 1);
}

/* A raw file: pread the block's rows only. */
static int block_raw(const opts *o, int p, int rank, block_src *bs)
{
    pvr_err err = {{0}};
    pvr_voxel_type ty;
    pvr_endian en;
    double sp[3];
    int d[3], lo[3], hi[3], fd, rc, a, j, k;
    size_t es, row;
    struct stat stt;
    char *m;
    const unsigned one = 1;
    int host_le = *(const unsigned char *)&one == 1;
    if (pvr_raw_spec_parse(o->raw, d, &ty, sp, &en, &err)) {
        fprintf(stderr, "%s: --raw '%s': %s\n", prog, o->raw, err.msg);
        return 2;
    }
    if ((rc = decomp_box(o, d, p, rank, lo, hi))) return rc;
    es = pvr_voxel_size(ty);
    if ((fd = open(o->volume, O_RDONLY | O_NONBLOCK)) < 0 || fstat(fd, &stt) != 0 || !S_ISREG(stt.st_mode)) {
        fprintf(stderr, "%s: %s: %s\n", prog, o->volume, fd < 0 ? strerror(errno) : "not a regular file");
        if (fd >= 0) close(fd);
        return 1;
    }
    if ((unsigned long long)stt.st_size != (unsigned long long)d[0] * d[1] * d[2] * es) {
        fprintf(stderr, "%s: %s: %lld bytes, the --raw geometry wants %llu\n", prog, o->volume,
                (long long)stt.st_size, (unsigned long long)d[0] * d[1] * d[2] * es);
        close(fd);
        return 1;
    }
    row = (size_t)(hi[0] - lo[0] + 1) * es;
    if (!(m = bs->mem = malloc(box_voxels(lo, hi) * es))) {
        close(fd);
        fprintf(stderr, "%s: out of memory for the block\n", prog);
        return 1;
    }
    for (k = lo[2]; k <= hi[2]; k++)
        for (j = lo[1]; j <= hi[1]; j++, m += row) {
            off_t at = (off_t)((((size_t)k * (size_t)d[1] + (size_t)j) * (size_t)d[0] + (size_t)lo[0]) * es);
            if (pread(fd, m, row, at) != (ssize_t)row) {
                fprintf(stderr, "%s: %s: reading row y %d z %d failed\n", prog, o->volume, j, k);
                close(fd);
                return 1;
            }
            if (es > 1 && (en == PVR_BIG_ENDIAN) == host_le)
                for (size_t i = 0; i < row; i += es) {
                    char t0 = m[i];
                    m[i] = m[i + 1];
                    m[i + 1] = t0;
                }
        }
    close(fd);
    pvr_block_init(&bs->b);
    for (a = 0; a < 3; a++) {
        bs->b.gdims[a] = d[a];
        bs->b.spacing[a] = sp[a];
        bs->b.lo[a] = lo[a];
        bs->b.hi[a] = hi[a];
    }
    bs->b.type = ty;
    bs->b.data = bs->mem;
    return 0;
}

/* builtin:ml:N[:TYPE] / builtin:shells:N[:TYPE]: the function on the block
 * only, stored as pvr_volume_open stores it (pvr/volume.h). 1 when spec is
 * not one of them. */
static int block_builtin(const opts *o, int p, int rank, block_src *bs, int *rc)
{
    const char *v = o->volume, *q;
    double (*f)(double, double, double);
    pvr_voxel_type ty = PVR_FLOAT32;
    char *end;
    long n;
    int d[3], lo[3], hi[3], a, i, j, k;
    double h;
    size_t es, at = 0;
    if (!strncmp(v, "builtin:ml:", 11)) f = pvr_marschner_lobb, q = v + 11;
    else if (!strncmp(v, "builtin:shells:", 15)) f = pvr_shells, q = v + 15;
    else return 1;
    n = strtol(q, &end, 10);
    if (end == q || n < 2 || n > 4096 || (*end && (*end != ':' || pvr_voxel_type_parse(end + 1, &ty)))) return 1;
    d[0] = d[1] = d[2] = (int)n;
    if ((*rc = decomp_box(o, d, p, rank, lo, hi))) return 0;
    es = pvr_voxel_size(ty);
    if (!(bs->mem = malloc(box_voxels(lo, hi) * es))) {
        fprintf(stderr, "%s: out of memory for the block\n", prog);
        *rc = 1;
        return 0;
    }
    h = 2.0 / (double)(n - 1);
    for (k = lo[2]; k <= hi[2]; k++)
        for (j = lo[1]; j <= hi[1]; j++)
            for (i = lo[0]; i <= hi[0]; i++, at++) {
                double x = f(-1 + i * h, -1 + j * h, -1 + k * h), c = x < 0 ? 0 : x > 1 ? 1 : x;
                char *dst = (char *)bs->mem + at * es;
                if (ty == PVR_FLOAT32) { float y = (float)x; memcpy(dst, &y, 4); }
                else if (ty == PVR_UINT8) *(uint8_t *)dst = (uint8_t)round(c * 255.0);
                else if (ty == PVR_UINT16) { uint16_t y = (uint16_t)round(c * 65535.0); memcpy(dst, &y, 2); }
                else { int16_t y = (int16_t)((long)round(c * 65535.0) - 32768L); memcpy(dst, &y, 2); }
            }
    pvr_block_init(&bs->b);
    for (a = 0; a < 3; a++) {
        bs->b.gdims[a] = d[a];
        bs->b.spacing[a] = h;
        bs->b.origin[a] = -1;
        bs->b.lo[a] = lo[a];
        bs->b.hi[a] = hi[a];
    }
    bs->b.type = ty;
    bs->b.data = bs->mem;
    *rc = 0;
    return 0;
}

/* A raw-encoded NRRD (attached or one detached data file): the header on
 * each rank, then pread of the block's rows only (pvr_volume_read_nrrd_box).
 * 1 (nothing done) when the file is not a NRRD or its data are not
 * boxable (gzip, hex, ascii, several files): those are read whole. */
static int block_nrrd(const opts *o, int p, int rank, block_src *bs, int *rc)
{
    pvr_err err = {{0}};
    pvr_read_opts ro = {o->data_root, 0};
    pvr_nrrd_info in;
    int lo[3], hi[3], a;
    size_t es;
    if (!has_ext(o->volume, ".nrrd") && !has_ext(o->volume, ".nhdr")) return 1;
    if (pvr_volume_nrrd_info(o->volume, &ro, &in, &err)) {
        fprintf(stderr, "%s: %s\n", prog, err.msg);
        *rc = 1;
        return 0;
    }
    if (!in.boxable) return 1;
    if ((*rc = decomp_box(o, in.dims, p, rank, lo, hi))) return 0;
    es = pvr_voxel_size(in.type);
    if (!(bs->mem = malloc(box_voxels(lo, hi) * es))) {
        fprintf(stderr, "%s: out of memory for the block\n", prog);
        *rc = 1;
        return 0;
    }
    if (pvr_volume_read_nrrd_box(o->volume, &ro, lo, hi, bs->mem, NULL, &in, &err)) {
        fprintf(stderr, "%s: %s\n", prog, err.msg);
        *rc = 1;
        return 0;
    }
    pvr_block_init(&bs->b);
    for (a = 0; a < 3; a++) {
        bs->b.gdims[a] = in.dims[a];
        bs->b.spacing[a] = in.spacing[a];
        bs->b.origin[a] = in.origin[a];
        bs->b.lo[a] = lo[a];
        bs->b.hi[a] = hi[a];
    }
    bs->b.type = in.type;
    bs->b.data = bs->mem;
    *rc = 0;
    return 0;
}

/* Anything else: the whole volume on each rank, the block a strided view
 * into it (no copy). */
static int block_whole(const opts *o, int p, int rank, block_src *bs)
{
    pvr_err err = {{0}};
    pvr_read_opts ro = {o->data_root, 0};
    int d[3], lo[3], hi[3], a, rc;
    size_t es;
    double sp[3], org[3];
    if (pvr_volume_open_opts(o->volume, &ro, &bs->whole, &err)) {
        fprintf(stderr, "%s: %s\n", prog, err.msg);
        return 1;
    }
    pvr_volume_dims(bs->whole, d);
    pvr_volume_spacing(bs->whole, sp);
    pvr_volume_origin(bs->whole, org);
    if ((rc = decomp_box(o, d, p, rank, lo, hi))) return rc;
    es = pvr_voxel_size(pvr_volume_type(bs->whole));
    pvr_block_init(&bs->b);
    for (a = 0; a < 3; a++) {
        bs->b.gdims[a] = d[a];
        bs->b.spacing[a] = sp[a];
        bs->b.origin[a] = org[a];
        bs->b.lo[a] = lo[a];
        bs->b.hi[a] = hi[a];
    }
    bs->b.type = pvr_volume_type(bs->whole);
    bs->b.data = (const char *)pvr_volume_cdata(bs->whole) +
                 (((size_t)lo[2] * (size_t)d[1] + (size_t)lo[1]) * (size_t)d[0] + (size_t)lo[0]) * es;
    bs->b.stride[0] = (ptrdiff_t)es;
    bs->b.stride[1] = (ptrdiff_t)(es * (size_t)d[0]);
    bs->b.stride[2] = (ptrdiff_t)(es * (size_t)d[0] * (size_t)d[1]);
    if (rank == 0 && !o->quiet)
        fprintf(stderr, "%s: --decomp: %s is read whole on each rank (raw files, raw-encoded NRRDs and "
                        "builtin:ml / builtin:shells are loaded per block)\n", prog, o->volume);
    return 0;
}

/* Loads this rank's block and hands it to the context (collective: a rank
 * that failed still takes part, so the others fail with a message); rank 0
 * also opens the TF. */
static int load_block(const opts *o, pvr_ctx *ctx, int p, int rank, pvr_tf **tf, int dims[3])
{
    pvr_err err = {{0}};
    block_src bs;
    int rc = 0;
    pvr_status s;
    memset(&bs, 0, sizeof bs);
    if (o->raw) rc = block_raw(o, p, rank, &bs);
    else if (block_builtin(o, p, rank, &bs, &rc) && block_nrrd(o, p, rank, &bs, &rc)) rc = block_whole(o, p, rank, &bs);
    if (!rc && rank == 0 && (s = pvr_tf_open_for(o->tf, bs.whole, tf, &err))) {
        fprintf(stderr, "%s: --tf '%s': %s\n", prog, o->tf, err.msg[0] ? err.msg : pvr_strerror(s));
        rc = 1;
    }
    memcpy(dims, bs.b.gdims, 3 * sizeof(int));
    s = pvr_ctx_set_block(ctx, rc ? NULL : &bs.b, &err);
    if (s && !rc) {
        fprintf(stderr, "%s[%d]: --decomp %s: %s\n", prog, rank, o->decomp, err.msg);
        rc = 1;
    }
    free(bs.mem);
    pvr_volume_destroy(bs.whole);
    return rc;
}

int main(int argc, char **argv)
{
    opts o;
    pvr_err err = {{0}};
    pvr_transport *t = NULL;
    pvr_ctx *ctx = NULL;
    pvr_volume *vol = NULL;
    pvr_tf *tf = NULL;
    pvr_image *img = NULL;
    pvr_anim *anim = NULL;
    pvr_camera cam;
    pvr_frame_stats st, last;
    pvr_status s;
    double *ph[4] = {NULL, NULL, NULL, NULL}, t_all, t_write = 0, med[4] = {0, 0, 0, 0};
    double *mean_r = NULL, *ratio_r = NULL, *cpu_max = NULL, *cpu_mean = NULL, *cpu_ratio = NULL, bal_s = 0;
    double med_mean = 0, med_ratio = 0, med_cmax = 0, med_cmean = 0, med_cratio = 0;
    uint64_t bal_moved = 0;
    int bal_n = 0;
    int rc, rank = 0, p = 1, f, k, dims[3] = {0, 0, 0};

#if defined(M_TRIM_THRESHOLD) && defined(M_MMAP_THRESHOLD)
    /* Keep freed memory in the process: frames allocate and free
     * image-sized buffers (transport receives, the tree gather), and with
     * glibc's defaults each frame page-faults them in anew (measured:
     * binary-swap + gather at p = 2, 512^2 went from 8.8 to 2.5 ms). */
    mallopt(M_MMAP_THRESHOLD, 256 << 20);
    mallopt(M_TRIM_THRESHOLD, 512 << 20);
#endif
    if ((rc = parse_args(argc, argv, &o))) return rc;
    if (signals_setup()) {
        fprintf(stderr, "%s: cannot set up signal handling: %s\n", prog, strerror(errno));
        return 1;
    }
    if (!o.transport) {
        /* Started by mpirun as one of several ranks: the others wait in
         * MPI_Init for this one, so it must join them. */
        const char *ws = getenv("OMPI_COMM_WORLD_SIZE");
        if (ws && strtol(ws, NULL, 10) > 1) {
            if (!pvr_transport_available("mpi")) {
                fprintf(stderr, "%s: started by mpirun as one of %s ranks, but built without the mpi transport\n",
                        prog, ws);
                return 2;
            }
            o.transport = "mpi";
        }
    }
    rc = 1;
    if (o.transport) {
        if ((s = pvr_transport_open(o.transport, NULL, &t, &err))) {
            fprintf(stderr, "%s: --transport %s: %s\n", prog, o.transport, err.msg[0] ? err.msg : pvr_strerror(s));
            return 1;
        }
        rank = pvr_transport_rank(t);
        p = pvr_transport_size(t);
    }
    if ((s = pvr_ctx_create(t, o.compositor, &ctx, &err))) {
        fprintf(stderr, "%s: %s\n", prog, err.msg);
        goto out;
    }
    pvr_ctx_set_threads(ctx, o.rp.threads);
    pvr_ctx_set_composite_flags(ctx, (o.dense ? PVR_COMPOSITE_DENSE : 0u) | (o.copy ? PVR_COMPOSITE_COPY : 0u) | o.wire);
    pvr_ctx_set_show_bricks(ctx, o.show_bricks);
    pvr_ctx_set_balance(ctx, (pvr_balance)o.balance);
    if (rank == 0 && o.gif && (s = pvr_anim_create(o.output, o.fps, &anim, &err))) {
        fprintf(stderr, "%s: %s\n", prog, err.msg);
        if (p > 1 && o.decomp) pvr_ctx_set_block(ctx, NULL, &err); /* tell the other ranks */
        else if (p > 1) pvr_ctx_abort(ctx, &err);
        goto out;
    }
    if (o.decomp) {
        if ((rc = load_block(&o, ctx, p, rank, &tf, dims))) goto out;
        rc = 1;
    } else if (rank == 0) {
        int lr = load_inputs(&o, &vol, &tf);
        if (lr) {
            rc = lr;
            if (p > 1) pvr_ctx_abort(ctx, &err); /* tell the other ranks */
            goto out;
        }
        pvr_volume_dims(vol, dims);
    }
    if (!o.decomp && (s = pvr_ctx_distribute(ctx, vol, NULL, &err))) {
        fprintf(stderr, "%s[%d]: %s\n", prog, rank, err.msg);
        goto out;
    }
    if (rank == 0 && o.budget > 0) {
        pvr_calib_result cr;
        if (make_camera(&o, ctx, 0, &cam) || (s = pvr_calibrate(vol, tf, &cam, &o.rp, o.budget, NULL, &cr, &err))) {
            fprintf(stderr, "%s: --error-budget: %s\n", prog, err.msg);
            if (p > 1) pvr_ctx_abort(ctx, &err);
            goto out;
        }
        o.rp = cr.rp;
        {
            char where[96];
            if (cr.ntiles == 1 && cr.tile == 0) snprintf(where, sizeof where, "the whole %dx%d frame", o.width, o.height);
            else snprintf(where, sizeof where, "%d tiles of %dx%d standing for %.0f%% of the frame", cr.ntiles, cr.tile,
                          cr.tile, 100 * cr.coverage);
            fprintf(o.json ? stderr : stdout,
                    "%s: error budget %g: %s rate %g, %s, %dx%d rays per pixel, early termination %s%s;"
                    " calibration RMSE %.5f, estimated for the %dx%d frame (%s; %d settings tried, %.3g samples a frame;"
                    " reference error %.2g%s) in %.2f s\n",
                    prog, o.budget, cr.met ? "chose" : "nothing tried meets it; the best achieved is", o.rp.rate,
                    o.rp.preintegrate ? "pre-integrated" : "point sampled", o.rp.supersample, o.rp.supersample,
                    o.rp.ert >= 1 ? "off" : "0.99", o.rp.jitter ? ", jittered" : "", cr.rmse, o.width, o.height, where, cr.tried, cr.cost,
                    cr.ref.estimate, cr.ref.converged ? "" : ", NOT converged", cr.seconds);
        }
    }
    if (!o.verify) { /* every rank now holds its brick; --verify's reference needs the volume */
        pvr_volume_destroy(vol);
        vol = NULL;
    }
    if (rank == 0 && (s = pvr_image_create(o.width, o.height, &img))) {
        fprintf(stderr, "%s: cannot allocate a %dx%d image\n", prog, o.width, o.height);
        if (p > 1) pvr_ctx_abort(ctx, &err); /* abort the frame */
        goto out;
    }
    for (k = 0; k < 4; k++)
        if (!(ph[k] = calloc((size_t)o.frames, sizeof(double)))) goto out;
    if (!(mean_r = calloc((size_t)o.frames, sizeof(double))) || !(ratio_r = calloc((size_t)o.frames, sizeof(double))) ||
        !(cpu_max = calloc((size_t)o.frames, sizeof(double))) || !(cpu_mean = calloc((size_t)o.frames, sizeof(double))) ||
        !(cpu_ratio = calloc((size_t)o.frames, sizeof(double))))
        goto out;
    memset(&last, 0, sizeof last);
    t_all = now_s();
    for (f = 0; f < o.frames; f++) {
        if (rank == 0 && make_camera(&o, ctx, f, &cam)) {
            if (p > 1) pvr_ctx_abort(ctx, &err);
            goto out;
        }
        if ((s = pvr_ctx_frame(ctx, rank == 0 ? &cam : NULL, tf, rank == 0 ? &o.rp : NULL, img, &st, &err))) {
            fprintf(stderr, "%s[%d]: frame %d: %s\n", prog, rank, f, err.msg[0] ? err.msg : pvr_strerror(s));
            goto out;
        }
        ph[0][f] = st.max_update; ph[1][f] = st.max_render; ph[2][f] = st.max_composite; ph[3][f] = st.max_gather;
        mean_r[f] = st.mean_render;
        ratio_r[f] = st.mean_render > 0 ? st.max_render / st.mean_render : 1;
        cpu_max[f] = st.max_render_cpu;
        cpu_mean[f] = st.mean_render_cpu;
        cpu_ratio[f] = st.mean_render_cpu > 0 ? st.max_render_cpu / st.mean_render_cpu : 1;
        bal_s += st.balance;
        bal_moved += st.voxels_moved;
        bal_n += st.rebalanced;
        last = st;
        if (rank == 0) {
            char *name = frame_name(&o, f);
            double t0 = now_s();
            if (!name) {
                fprintf(stderr, "%s: out of memory\n", prog);
                if (f < o.frames - 1) pvr_ctx_abort(ctx, &err);
                goto out;
            }
            if (o.have_bg) pvr_image_background(img, o.bg); /* in memory: every output type shows it */
            if (anim) s = pvr_anim_add(anim, img, NULL, &err);
            if (anim && !s && f == o.frames - 1) s = write_anim(anim, &err);
            if (!anim && (o.frames == 1 || o.pat || f == o.frames - 1)) s = write_image(img, name, &o, &err);
            if (s) {
                fprintf(stderr, "%s: %s\n", prog, err.msg[0] ? err.msg : pvr_strerror(s));
                free(name);
                /* the other ranks finish their frames; we stop after this one */
                if (f < o.frames - 1) pvr_ctx_abort(ctx, &err);
                goto out;
            }
            free(name);
            t_write += now_s() - t0;
            if (!o.json && !o.quiet && o.frames > 1)
                printf("  frame %3d  update %.4f  render %.4f  composite %.4f  gather %.4f\n", f, ph[0][f], ph[1][f],
                       ph[2][f], ph[3][f]);
        }
    }
    t_all = now_s() - t_all;
    for (k = 0; k < 4; k++) med[k] = median(ph[k], o.frames);
    med_mean = median(mean_r, o.frames);
    med_ratio = median(ratio_r, o.frames);
    med_cmax = median(cpu_max, o.frames);
    med_cmean = median(cpu_mean, o.frames);
    med_cratio = median(cpu_ratio, o.frames);
    if (rank == 0 && o.json) {
        /* The file name is the user's text: cJSON escapes it. */
        cJSON *js = cJSON_CreateString(o.output);
        char *jfile = js ? cJSON_PrintUnformatted(js) : NULL;
        cJSON_Delete(js);
        if (!jfile) {
            fprintf(stderr, "%s: out of memory\n", prog);
            goto out;
        }
        printf("{\"phases\": {\"update\": %.6f, \"render\": %.6f, \"composite\": %.6f, \"gather\": %.6f},"
               " \"counters\": {\"rays\": %llu, \"samples\": %llu, \"rays_terminated\": %llu,"
               " \"pixels_active\": %llu, \"voxels_shaded\": %llu, \"cells_skipped\": %llu, \"bytes_sent_max_rank\": %llu,"
               " \"bytes_sent_total\": %llu, \"bytes_in_place_total\": %llu, \"pixels_sent_rank0\": %llu, \"ranks_idle\": %d},"
               " \"ranks\": %d, \"transport\": \"%s\", \"compositor\": \"%s\", \"frames\": %d, \"fps\": %.4f,"
               " \"write\": %.6f, \"image\": {\"width\": %d, \"height\": %d, \"file\": %s},"
               " \"volume\": [%d, %d, %d],"
               " \"settings\": {\"shading\": \"%s\", \"rate\": %g, \"supersample\": %d, \"ert\": %g, \"skip_empty\": %d, \"preint\": %d, \"jitter\": %d, \"error_budget\": %g, \"sparse\": %d, \"simd\": \"%s\", \"wire\": \"%s\"},"
               " \"memory\": {\"brick_bytes_per_voxel\": %.4f, \"brick_bytes_max_rank\": %llu, \"peak_rss_max_rank\": %llu},"
               " \"balance\": {\"mode\": \"%s\", \"render_slowest\": %.6f, \"render_mean\": %.6f, \"slowest_over_mean\": %.4f,"
               " \"cpu_slowest\": %.6f, \"cpu_mean\": %.6f, \"cpu_slowest_over_mean\": %.4f,"
               " \"rebalances\": %d, \"seconds\": %.6f, \"voxels_moved\": %llu}}\n",
               med[0], med[1], med[2], med[3], (unsigned long long)last.total_rays,
               (unsigned long long)last.total_samples, (unsigned long long)last.counters.rays_terminated,
               (unsigned long long)last.counters.pixels_active, (unsigned long long)last.counters.voxels_shaded,
               (unsigned long long)last.counters.cells_skipped, (unsigned long long)last.max_bytes_sent, (unsigned long long)last.total_bytes_sent,
               (unsigned long long)last.total_bytes_in_place,
               (unsigned long long)last.comp.pixels_sent, last.ranks_idle, p,
               o.transport ? o.transport : "none", o.compositor, o.frames, o.frames / t_all, t_write, o.width,
               o.height, jfile, dims[0], dims[1], dims[2], pvr_shading_name(o.rp.shading), o.rp.rate,
               o.rp.supersample, o.rp.ert, o.rp.skip_empty, o.rp.preintegrate, o.rp.jitter, o.budget, !o.dense, pvr_render_simd(),
               o.wire == PVR_COMPOSITE_WIRE_F16 ? "f16" : o.wire == PVR_COMPOSITE_WIRE_U8 ? "u8" : "f32",
               (double)last.total_brick_bytes / ((double)dims[0] * dims[1] * dims[2]),
               (unsigned long long)last.max_brick_bytes, (unsigned long long)last.max_peak_rss,
               o.balance == PVR_BALANCE_COST ? "cost" : o.balance == PVR_BALANCE_TIME ? "time" : "cells", med[1], med_mean, med_ratio, med_cmax, med_cmean, med_cratio, bal_n,
               bal_s,
               (unsigned long long)bal_moved);
        cJSON_free(jfile);
    } else if (rank == 0 && !o.quiet) {
        printf("%s: %dx%dx%d on %d rank%s (%s, %s) -> %dx%d %s, %s shading\n", prog, dims[0], dims[1], dims[2], p,
               p > 1 ? "s" : "", o.transport ? o.transport : "one process", o.compositor, o.width, o.height,
               o.output, pvr_shading_name(o.rp.shading));
        printf("  %s update %.4f s  render %.4f s  composite %.4f s  gather %.4f s\n",
               o.frames > 1 ? "median" : "", med[0], med[1], med[2], med[3]);
        printf("  rays %llu  samples %llu  (rank 0: terminated early %llu, empty cells crossed %llu)"
               "  bytes sent: max rank %llu, total %llu\n",
               (unsigned long long)last.total_rays, (unsigned long long)last.total_samples,
               (unsigned long long)last.counters.rays_terminated, (unsigned long long)last.counters.cells_skipped,
               (unsigned long long)last.max_bytes_sent,
               (unsigned long long)last.total_bytes_sent);
        if (last.total_bytes_in_place)
            printf("  read in place from shared images: %llu bytes in all (not sent)\n",
                   (unsigned long long)last.total_bytes_in_place);
        if (o.frames > 1) printf("  %d frames in %.3f s: %.2f frames/s\n", o.frames, t_all, o.frames / t_all);
    }
    rc = 0;
    if (rank == 0 && o.verify) { /* the last frame, against a converged reference */
        pvr_verify_result vr;
        char where[96];
        if ((s = pvr_verify_frame(vol, tf, &cam, &o.rp, img, o.budget, NULL, &vr, &err))) {
            fprintf(stderr, "%s: --verify: %s\n", prog, err.msg);
            rc = 1;
            goto out;
        }
        if (vr.ntiles == 1 && vr.tile == 0) snprintf(where, sizeof where, "the whole %dx%d frame", o.width, o.height);
        else snprintf(where, sizeof where, "%d tiles of %dx%d standing for %.0f%% of the frame", vr.ntiles, vr.tile,
                      vr.tile, 100 * vr.coverage);
        fprintf(o.json ? stderr : stdout,
                "%s: verify: RMSE %.5f %s budget %g (%s), max error %.4f, SSIM %.5f, on %s;"
                " reference error %.2g%s; %.2f s\n",
                prog, vr.rmse, vr.met ? "<=" : ">", o.budget, vr.met ? "met" : "MISSED", vr.max_abs, vr.ssim, where,
                vr.ref.estimate, vr.ref.converged ? "" : " (NOT converged)", vr.seconds);
        if (!vr.met) rc = 3;
    }
out:
    for (k = 0; k < 4; k++) free(ph[k]);
    free(mean_r);
    free(ratio_r);
    free(cpu_max);
    free(cpu_mean);
    free(cpu_ratio);
    pvr_image_destroy(img);
    pvr_anim_destroy(anim);
    pvr_tf_destroy(tf);
    pvr_volume_destroy(vol);
    pvr_ctx_destroy(ctx);
    pvr_transport_close(t);
    return rc;
}
