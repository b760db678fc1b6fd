/*
 * threads.c - how many render threads a rank takes by default: its share
 * of the host's cores among the job's ranks on that host (the transport
 * says how many share it: pvr_transport_node_size), instead of every rank
 * starting one thread per core.
 */
#include <stdlib.h>
#ifdef _OPENMP
#include <omp.h>
#endif
#include "pvr/frame.h"

int pvr_threads_share(int cores, int node_size, int node_rank)
{
    int share;
    if (cores < 1) cores = 1;
    if (node_size < 1) node_size = 1;
    if (node_rank < 0 || node_rank >= node_size) node_rank = 0;
    share = cores / node_size + (node_rank < cores % node_size ? 1 : 0);
    return share < 1 ? 1 : share;
}

int pvr_threads_default(const pvr_transport *t)
{
#ifdef _OPENMP
    const char *omp = getenv("OMP_NUM_THREADS");
    /* the user's own count stands as it is */
    if (omp && *omp) return omp_get_max_threads();
    /* the CPUs this process may run on (libgomp counts the affinity mask) */
    return pvr_threads_share(omp_get_num_procs(), pvr_transport_node_size(t), pvr_transport_node_rank(t));
#else
    (void)t;
    return 1;
#endif
}
