/*
 * tests/mpi/test_comm.c - pvr on the host's communicator: a whole
 * distributed frame (pvr_ctx_distribute + pvr_ctx_frame, every strategy)
 * on a split communicator with reversed ranks, on a subgroup made by
 * MPI_Comm_create_group with the other ranks idle, and on two halves of
 * the world running independent jobs at once. Each image must equal the
 * one-process render within 1e-5 with early termination off, every MPI
 * tag the transport uses must fit 32767 (watched through the profiling
 * interface) and none may travel on the host's communicator. Each setup
 * runs twice: with MPI's own MPI_TAG_UB, and with MPI_COMM_WORLD claiming
 * the standard's minimum, 32767, where callers' tags above it must be
 * refused with a message naming the bound. The rank side is
 * tests/progs/comm_check.c.
 */
#include <criterion/criterion.h>
#include <stdio.h>
#include <string.h>
#include "pvr/pvr.h"
#include "support/launch.h"

#define COMM_BOUND_MS 120000

/* Runs comm_check on np ranks and expects `frames` comparison lines (one
 * per strategy and job), each within tolerance, and exit 0. */
static void run_comm(const char *mode, int np, const char *tag_ub, int frames)
{
    const char *args[8];
    pvrt_result r;
    const char *at;
    int n = 0, lines = 0;
    if (!pvr_transport_available("mpi")) cr_skip_test("mpi is not built in");
    if (!pvrt_have_mpirun()) cr_skip_test("mpirun is not in PATH");
    args[n++] = "--comm";
    args[n++] = mode;
    if (tag_ub) {
        args[n++] = "--tag-ub";
        args[n++] = tag_ub;
    }
    args[n] = NULL;
    cr_assert_eq(pvrt_run_job("mpi", np, "tests/progs/comm_check", args, COMM_BOUND_MS, &r), 0,
                 "could not start mpirun");
    cr_expect(!r.timed_out, "%s np %d (tag ub %s) timed out after %.0f ms:\n%s", mode, np,
              tag_ub ? tag_ub : "MPI's", r.elapsed_ms, r.out);
    cr_expect_eq(r.exit_code, 0, "%s np %d (tag ub %s) exited %d:\n%s", mode, np, tag_ub ? tag_ub : "MPI's",
                 r.exit_code, r.out);
    for (at = r.out; (at = strstr(at, " strategy ")) != NULL; at++) lines++;
    cr_expect_eq(lines, frames, "%s np %d: %d frames compared, want %d:\n%s", mode, np, lines, frames, r.out);
    pvrt_result_free(&r);
}

TestSuite(mpi_comm, .timeout = 300);

/* The control: MPI_COMM_WORLD as the host's communicator. Before, the
 * library's tags (2^30 + 1 ...) went to MPI unchanged. */
Test(mpi_comm, frame_on_world_keeps_library_tags_small)
{
    run_comm("world", 3, NULL, 3);
    run_comm("world", 3, "32767", 3);
}

/* MPI_Comm_split with keys P-1 .. 0: pvr's rank 0 is the last world rank.
 * Before: "mpi: send: tag 1073741825 does not fit MPI_TAG_UB 32767". */
Test(mpi_comm, frame_on_split_communicator_with_reversed_ranks)
{
    run_comm("reversed", 4, NULL, 3);
    run_comm("reversed", 5, "32767", 3);
}

/* World ranks P-1 .. 1 through MPI_Comm_create_group; world rank 0 idles. */
Test(mpi_comm, frame_on_create_group_subcommunicator_others_idle)
{
    run_comm("group", 4, NULL, 3);
    run_comm("group", 5, "32767", 3);
}

/* Even and odd world ranks, two jobs with different scenes at once. */
Test(mpi_comm, two_jobs_on_the_halves_of_a_split_at_once)
{
    run_comm("halves", 6, NULL, 6);
    run_comm("halves", 5, "32767", 6);
}
