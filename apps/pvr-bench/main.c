/*
 * pvr-bench - benchmarks for pvr. One program, several subcommands:
 *
 *   pvr-bench transport [options]   transport latency / bandwidth vs memcpy
 *   pvr-bench render [options]      ray-casting speed per shading mode
 *
 * Each subcommand lives in its own file (bench_<name>.c) and is listed in
 * the table below as {name, function, one-line help}. To add one: write
 * `int bench_<name>_main(int argc, char **argv)`, declare it in
 * bench_util.h, add a row here.
 */
#include <stdio.h>
#if defined(__GLIBC__) || defined(__linux__)
#include <malloc.h>
#endif
#include <string.h>
#include "bench_util.h"

#ifndef PVR_VERSION
#define PVR_VERSION "unknown"
#endif

typedef struct bench_cmd {
    const char *name;
    int (*run)(int argc, char **argv);
    const char *help;
} bench_cmd;

static const bench_cmd bench_cmds[] = {
    {"transport", bench_transport_main,
     "latency and bandwidth of each transport backend (two-sided, put) against memcpy"},
    {"render", bench_render_main, "ray-casting speed per shading mode and thread count (one process)"},
    {"skip", bench_skip_main, "render time, samples and bytes with each skip (empty space, ERT, sparse) on and off"},
    {"accuracy", bench_accuracy_main, "time against error over rate, pre-integration, shading, supersampling, ERT"},
    {"composite", bench_composite_main, "compositing strategies x backends x p x image size x empty pixels, checked"},
    {"model", bench_model_main, "the composite cost model fitted to a transport CSV: every strategy up to p = 65536"},
    {"compositor", bench_compositor_main, "the compositor-only API against pvr_composite + gather on the same images"},
    {"paper", bench_paper_main, "the binary-swap paper's Tables 2 and 3 (ML 128^3, phases per p, shm ranks)"},
    {NULL, NULL, NULL},
};

static void bench_usage(FILE *f)
{
    fprintf(f,
            "usage: pvr-bench COMMAND [options]\n"
            "       pvr-bench COMMAND --help\n"
            "       pvr-bench --version\n\n"
            "commands:\n");
    for (const bench_cmd *c = bench_cmds; c->name; c++) fprintf(f, "  %-12s %s\n", c->name, c->help);
    fprintf(f,
            "\nexamples:\n"
            "  pvr-bench transport\n"
            "  pvr-bench transport --backends shm,mpi --sizes 1K,1M,16M --csv transport.csv\n"
            "  pvr-bench render --volume builtin:ml:256 --threads 1,2\n"
            "  pvr-bench composite --backends shm --procs 2,4,8 --sizes 512x512 --empty 0,90 --plot docs/bench\n"
            "  pvr-bench skip --size 512 --procs 1,8\n"
            "  pvr-bench accuracy --csv acc.csv --plot accuracy.png\n"
            "  pvr-bench paper --procs 2,4,8,16 --md paper.md\n");
}

int main(int argc, char **argv)
{
#if defined(M_TRIM_THRESHOLD) && defined(M_MMAP_THRESHOLD)
    /* Keep freed memory in the process: frames allocate and free
     * image-sized buffers (transport receives, the tree gather), and with
     * glibc's defaults each frame page-faults them in anew (measured:
     * binary-swap + gather at p = 2, 512^2 went from 8.8 to 2.5 ms). */
    mallopt(M_MMAP_THRESHOLD, 256 << 20);
    mallopt(M_TRIM_THRESHOLD, 512 << 20);
#endif
    if (argc < 2) {
        bench_usage(stderr);
        return 2;
    }
    if (strcmp(argv[1], "--help") == 0 || strcmp(argv[1], "-h") == 0 || strcmp(argv[1], "help") == 0) {
        bench_usage(stdout);
        return 0;
    }
    if (strcmp(argv[1], "--version") == 0 || strcmp(argv[1], "-V") == 0) {
        printf("pvr-bench %s\n", PVR_VERSION);
        return 0;
    }
    for (const bench_cmd *c = bench_cmds; c->name; c++)
        if (strcmp(argv[1], c->name) == 0) return c->run(argc - 1, argv + 1);
    fprintf(stderr, "pvr-bench: unknown command '%s'\n\n", argv[1]);
    bench_usage(stderr);
    return 2;
}
