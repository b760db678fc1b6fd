/*
 * insitui.h - internal interface between the context (lib/frame.c), the
 * k-d tree (lib/decomp.c) and the in-situ path (lib/insitu.c).
 */
#ifndef PVRI_INSITUI_H
#define PVRI_INSITUI_H

#include "pvr/frame.h"
#include "pvr/decomp.h"

typedef struct pvri_insitu pvri_insitu;
void pvri_insitu_free(pvri_insitu *s);

/* frame.c */
pvr_transport *pvri_ctx_transport(pvr_ctx *c);
pvri_insitu **pvri_ctx_insitu(pvr_ctx *c);
/* Takes d (NULL: keep the context's tree) and b (the new brick; the old
 * one is destroyed); the context is ready for frames when it has both. */
void pvri_ctx_install(pvr_ctx *c, const int gdims[3], const double spacing[3], const double origin[3],
                      const double range[2], pvr_decomp *d, pvr_brick *b);
void pvri_ctx_range(const pvr_ctx *c, double range[2]);

/* decomp.c: a tree built elsewhere (copied); an order of the caller's
 * instead of the tree's (fn must fill order with a permutation of the p
 * ranks). */
typedef void (*pvri_order_fn)(void *user, const pvr_camera *cam, int *order);
void pvri_decomp_set_order(pvr_decomp *d, pvri_order_fn fn, void *user);
/* insitu.c: with a host's order callback, checks this frame's order (the
 * same verdict on every rank for a deterministic callback). */
pvr_status pvri_insitu_check_order(pvri_insitu *s, const pvr_camera *cam, pvr_err *err);
/* decomp.c: a tree built elsewhere (copied). */
pvr_status pvri_decomp_from_nodes(int p, int nnodes, const pvr_decomp_node *nodes, const int (*box)[6],
                                  pvr_decomp **out);

/* decomp.c: axis-aligned boxes (lo xyz, hi xyz) split by separating planes
 * (see decomp.c); the front-to-back order of p such boxes for cam
 * (PVR_EINVAL when planes do not split them: order[0..*nbad-1] are the
 * ranks whose boxes interlock). */
int pvri_box_split(const double (*box)[6], int *ranks, int n, int *tmp, int *axis, double *plane);
pvr_status pvri_box_order(int p, const double (*box)[6], const pvr_camera *cam, int *order, int *nbad);

#endif
