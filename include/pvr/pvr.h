/*
 * pvr/pvr.h - everything a host application needs: includes every public
 * pvr header. See README.md for a tour and each header for its contract.
 */
#ifndef PVR_PVR_H
#define PVR_PVR_H

#include "status.h"
#include "volume.h"
#include "tf.h"
#include "camera.h"
#include "image.h"
#include "render.h"
#include "transport.h"
#include "loop.h"
#include "fault.h"
#include "decomp.h"
#include "composite.h"
#include "compositor.h"
#include "stats.h"
#include "frame.h"
#include "insitu.h"
#include "reference.h"

#ifdef __cplusplus
extern "C" {
#endif
/* Library version string ("0.1.0"). */
const char *pvr_version(void);
#ifdef __cplusplus
}
#endif
#endif
