/*
 * pvr/camera.h - pinhole (perspective) and orthographic cameras.
 *
 * A camera is a plain value (no allocation). World units are those of the
 * volume (origin + index * spacing). The image has width x height pixels;
 * pixel (x, y) has its centre at (x + 0.5, y + 0.5), y = 0 is the top row.
 *
 * Perspective: rays start at the eye and pass through the image plane, whose
 * vertical extent is given by fov_deg. Orthographic: rays are parallel to
 * the view direction; the view's height in world units equals that of the
 * perspective frustum at the focal distance, so toggling --ortho keeps the
 * framing; rays start on the plane through the eye.
 *
 * Errors: every fallible call has a form ending in _err (or taking a
 * pvr_err *) that says what was wrong: "eye equals focus (1, 2, 3)",
 * "up (0, 0, 1) is parallel to the view direction (0, 0, -1)", "fov 200
 * out of (0, 180)", "image 0x5: sides must be 1..65536", "zoom 0 must be
 * finite and > 0", "up is the zero vector". The forms without it are
 * kept as they were (same codes, no detail).
 *
 * Thread safety: cameras are values; ray generation is pure.
 */
#ifndef PVR_CAMERA_H
#define PVR_CAMERA_H

#include "status.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct pvr_camera {
    double eye[3];
    double focus[3];
    double up[3];
    double fov_deg;     /* vertical field of view, (0, 180) */
    int ortho;          /* 0 perspective, 1 orthographic */
    int width, height;  /* image size in pixels */
    /* Derived by pvr_camera_update (read-only for callers): */
    double fwd[3], right[3], upv[3]; /* orthonormal basis */
    double half_h, half_w;           /* image-plane half extents at distance 1
                                        (perspective) or in world units (ortho) */
} pvr_camera;

/* Look-at form. Fails with PVR_EINVAL when eye == focus, up is zero or
 * parallel to the view direction, a coordinate is not finite, fov is out
 * of (0,180), or a side is not in 1..65536. */
pvr_status pvr_camera_lookat(pvr_camera *cam, const double eye[3], const double focus[3],
                             const double up[3], double fov_deg, int ortho,
                             int width, int height);
/* The same, with the reason in err (may be NULL). */
pvr_status pvr_camera_lookat_err(pvr_camera *cam, const double eye[3], const double focus[3],
                                 const double up[3], double fov_deg, int ortho,
                                 int width, int height, pvr_err *err);

/*
 * Orbit form around the centre of the box [lo, hi] (world units): the eye
 * sits at distance d / zoom from the centre, where d makes the box's
 * bounding sphere just fit the view; azimuth turns about the up axis
 * (world -z, which puts the embedded head upright), elevation tilts toward
 * it. azimuth 0, elevation 0 looks along -y (the eye on the +y side, which
 * faces the embedded head). zoom must be > 0; zoom > d/r
 * puts the eye inside the volume.
 */
pvr_status pvr_camera_orbit(pvr_camera *cam, const double lo[3], const double hi[3],
                            double azimuth_deg, double elevation_deg, double zoom,
                            double fov_deg, int ortho, int width, int height);

/*
 * Orbit form about a chosen up axis (any non-zero vector; normalized).
 * Elevation tilts the eye toward up; azimuth turns it about up, starting
 * (azimuth 0, elevation 0) from the side of world +y projected onto the
 * plane normal to up (of +z when up is along y) and turning toward
 * up x that direction. So up = (0, 0, -1) is exactly pvr_camera_orbit
 * (eye on +y at azimuth 0, +x at azimuth 90), and up = (0, 1, 0) puts the
 * eye on +z at azimuth 0 and on +x at azimuth 90. The screen's up is the
 * up axis, except looking straight along it (elevation +-90), where it is
 * the azimuth-0 direction. The reason for a failure goes into err (may
 * be NULL).
 */
pvr_status pvr_camera_orbit_up(pvr_camera *cam, const double lo[3], const double hi[3],
                               double azimuth_deg, double elevation_deg, double zoom,
                               double fov_deg, int ortho, int width, int height,
                               const double up[3], pvr_err *err);

/* Recomputes the derived fields after editing eye/focus/up/fov/size. */
pvr_status pvr_camera_update(pvr_camera *cam);
/* The same, with the reason in err (may be NULL). */
pvr_status pvr_camera_update_err(pvr_camera *cam, pvr_err *err);

/* The ray through image point (px, py) in pixels (pixel centres at +0.5):
 * origin and unit direction. */
void pvr_camera_ray(const pvr_camera *cam, double px, double py, double org[3], double dir[3]);

/* Projects a world point to image coordinates (pixels). Returns 0 when the
 * point is behind the eye (perspective) so the projection is meaningless. */
int pvr_camera_project(const pvr_camera *cam, const double p[3], double *px, double *py);

#ifdef __cplusplus
}
#endif
#endif
