/*
 * shared_image.c - one rank of a job that makes a shared image (the
 * transport window the compositors read in place) and stores into every
 * pixel of it, as the ray caster would.
 *
 *   shared_image WIDTHxHEIGHT
 *
 * Opens the transport from the environment (pvr-run's PVR_* variables,
 * backend from PVR_TRANSPORT), calls pvr_image_create_shared and writes
 * the whole image. On failure prints "shared_image[R]: STATUS: MESSAGE"
 * (the transport's own message) and exits 1; exits 0 when every store
 * landed; 2 on usage or open errors. Used by the hostile suite to show a
 * short /dev/shm gives an error naming it, never a SIGBUS.
 */
#define _GNU_SOURCE
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pvr/pvr.h"

int main(int argc, char **argv)
{
    const char *backend = getenv("PVR_TRANSPORT");
    pvr_transport *t = NULL;
    pvr_image *img = NULL;
    pvr_err err;
    pvr_status s;
    int w = 0, h = 0, rank, rc = 0;
    char tail;
    if (argc != 2 || sscanf(argv[1], "%dx%d%c", &w, &h, &tail) != 2 || w < 1 || h < 1) {
        fprintf(stderr, "usage: shared_image WIDTHxHEIGHT (under pvr-run)\n");
        return 2;
    }
    err.msg[0] = 0;
    if ((s = pvr_transport_open(backend ? backend : "shm", NULL, &t, &err)) != PVR_OK) {
        fprintf(stderr, "shared_image: open: %s: %s\n", pvr_status_name(s), err.msg);
        return 2;
    }
    rank = pvr_transport_rank(t);
    s = pvr_image_create_shared(t, w, h, &img);
    if (s != PVR_OK) {
        fprintf(stderr, "shared_image[%d]: %s: %s\n", rank, pvr_status_name(s), pvr_transport_errmsg(t));
        rc = 1;
    } else {
        float *px = pvr_image_pixels(img);
        size_t n = (size_t)w * (size_t)h * 4;
        for (size_t i = 0; i < n; i++) px[i] = 0.5f; /* every page touched */
        s = pvr_barrier(t);
        if (s != PVR_OK) {
            fprintf(stderr, "shared_image[%d]: barrier: %s: %s\n", rank, pvr_status_name(s), pvr_transport_errmsg(t));
            rc = 1;
        }
        pvr_image_destroy(img);
    }
    pvr_transport_close(t);
    return rc;
}
