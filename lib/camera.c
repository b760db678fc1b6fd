/*
 * camera.c - look-at and orbit cameras, ray generation, projection.
 */
#include <math.h>
#include <string.h>
#include "pvri.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

static double dot3(const double a[3], const double b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
static void cross3(const double a[3], const double b[3], double o[3])
{
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
}
static double norm3(double v[3])
{
    double n = sqrt(dot3(v, v));
    if (n > 0) { v[0] /= n; v[1] /= n; v[2] /= n; }
    return n;
}

static int finite3(const double v[3]) { return isfinite(v[0]) && isfinite(v[1]) && isfinite(v[2]); }

pvr_status pvr_camera_update_err(pvr_camera *c, pvr_err *err)
{
    double f[3], r[3], u[3], dist;
    if (!c) return pvr_err_set(err, PVR_EINVAL, "camera: NULL camera");
    if (!finite3(c->eye))
        return pvr_err_set(err, PVR_EINVAL, "eye (%g, %g, %g) is not finite", c->eye[0], c->eye[1], c->eye[2]);
    if (!finite3(c->focus))
        return pvr_err_set(err, PVR_EINVAL, "focus (%g, %g, %g) is not finite", c->focus[0], c->focus[1],
                           c->focus[2]);
    if (!finite3(c->up))
        return pvr_err_set(err, PVR_EINVAL, "up (%g, %g, %g) is not finite", c->up[0], c->up[1], c->up[2]);
    if (!(c->fov_deg > 0 && c->fov_deg < 180))
        return pvr_err_set(err, PVR_EINVAL, "fov %g out of (0, 180)", c->fov_deg);
    if (c->width < 1 || c->height < 1 || c->width > 65536 || c->height > 65536)
        return pvr_err_set(err, PVR_EINVAL, "image %dx%d: sides must be 1..65536", c->width, c->height);
    f[0] = c->focus[0] - c->eye[0];
    f[1] = c->focus[1] - c->eye[1];
    f[2] = c->focus[2] - c->eye[2];
    dist = norm3(f);
    if (!(dist > 0))
        return pvr_err_set(err, PVR_EINVAL, "eye equals focus (%g, %g, %g)", c->eye[0], c->eye[1], c->eye[2]);
    if (!isfinite(dist))
        return pvr_err_set(err, PVR_EINVAL, "eye and focus are too far apart (distance overflows)");
    memcpy(u, c->up, sizeof u);
    if (!(norm3(u) > 0)) return pvr_err_set(err, PVR_EINVAL, "up is the zero vector");
    cross3(f, u, r);
    if (!(norm3(r) > 1e-9)) /* up parallel to the view */
        return pvr_err_set(err, PVR_EINVAL, "up (%g, %g, %g) is parallel to the view direction (%g, %g, %g)",
                           c->up[0], c->up[1], c->up[2], f[0], f[1], f[2]);
    cross3(r, f, u);
    norm3(u);
    memcpy(c->fwd, f, sizeof f);
    memcpy(c->right, r, sizeof r);
    memcpy(c->upv, u, sizeof u);
    c->half_h = tan(c->fov_deg * M_PI / 360.0);
    if (c->ortho) c->half_h *= dist; /* same framing at the focal plane */
    c->half_w = c->half_h * (double)c->width / (double)c->height;
    return PVR_OK;
}

pvr_status pvr_camera_update(pvr_camera *c) { return pvr_camera_update_err(c, NULL); }

pvr_status pvr_camera_lookat_err(pvr_camera *c, const double eye[3], const double focus[3], const double up[3],
                                 double fov_deg, int ortho, int width, int height, pvr_err *err)
{
    if (!c) return pvr_err_set(err, PVR_EINVAL, "camera: NULL camera");
    if (!eye || !focus || !up)
        return pvr_err_set(err, PVR_EINVAL, "camera: NULL %s", !eye ? "eye" : !focus ? "focus" : "up");
    memset(c, 0, sizeof *c);
    memcpy(c->eye, eye, sizeof c->eye);
    memcpy(c->focus, focus, sizeof c->focus);
    memcpy(c->up, up, sizeof c->up);
    c->fov_deg = fov_deg;
    c->ortho = ortho ? 1 : 0;
    c->width = width;
    c->height = height;
    return pvr_camera_update_err(c, err);
}

pvr_status pvr_camera_lookat(pvr_camera *c, const double eye[3], const double focus[3], const double up[3],
                             double fov_deg, int ortho, int width, int height)
{
    return pvr_camera_lookat_err(c, eye, focus, up, fov_deg, ortho, width, height, NULL);
}

/*
 * The orbit's frame for an up axis: u (unit up), f0 (the eye's direction
 * at azimuth 0, elevation 0: world +y projected onto the plane normal to
 * up, or +z when up is along y) and s0 = u x f0 (azimuth 90). For up = -z
 * this is f0 = +y, s0 = +x exactly: the classic pvr_camera_orbit.
 */
static pvr_status orbit_frame(const double up[3], double u[3], double f0[3], double s0[3], pvr_err *err)
{
    static const double ey[3] = {0, 1, 0}, ez[3] = {0, 0, 1};
    const double *ref = ey;
    double k;
    int a;
    if (!finite3(up)) return pvr_err_set(err, PVR_EINVAL, "up (%g, %g, %g) is not finite", up[0], up[1], up[2]);
    memcpy(u, up, 3 * sizeof *u);
    if (!(norm3(u) > 0)) return pvr_err_set(err, PVR_EINVAL, "up is the zero vector");
    if (fabs(u[1]) > 1 - 1e-9) ref = ez;
    k = dot3(ref, u);
    for (a = 0; a < 3; a++) f0[a] = ref[a] - k * u[a];
    norm3(f0);
    cross3(u, f0, s0);
    return PVR_OK;
}

pvr_status pvr_camera_orbit_up(pvr_camera *c, const double lo[3], const double hi[3], double az, double el,
                               double zoom, double fov_deg, int ortho, int width, int height, const double up[3],
                               pvr_err *err)
{
    double ctr[3], eye[3], lup[3], u[3], f0[3], s0[3], rad = 0, d, dir[3], half, ce, aspect;
    pvr_status s;
    int a;
    if (!c) return pvr_err_set(err, PVR_EINVAL, "camera: NULL camera");
    if (!lo || !hi || !up)
        return pvr_err_set(err, PVR_EINVAL, "camera: NULL %s", !lo ? "box low corner" : !hi ? "box high corner" : "up");
    if (!(zoom > 0) || !isfinite(zoom)) return pvr_err_set(err, PVR_EINVAL, "zoom %g must be finite and > 0", zoom);
    if (!isfinite(az)) return pvr_err_set(err, PVR_EINVAL, "azimuth %g is not finite", az);
    if (!isfinite(el)) return pvr_err_set(err, PVR_EINVAL, "elevation %g is not finite", el);
    if (!(fov_deg > 0 && fov_deg < 180)) return pvr_err_set(err, PVR_EINVAL, "fov %g out of (0, 180)", fov_deg);
    if (width < 1 || height < 1 || width > 65536 || height > 65536)
        return pvr_err_set(err, PVR_EINVAL, "image %dx%d: sides must be 1..65536", width, height);
    if ((s = orbit_frame(up, u, f0, s0, err))) return s;
    for (a = 0; a < 3; a++) {
        ctr[a] = 0.5 * (lo[a] + hi[a]);
        rad += 0.25 * (hi[a] - lo[a]) * (hi[a] - lo[a]);
    }
    rad = sqrt(rad);
    if (!(rad > 0) || !isfinite(rad) || !finite3(ctr))
        return pvr_err_set(err, PVR_EINVAL, "the box (%g, %g, %g)-(%g, %g, %g) is %s", lo[0], lo[1], lo[2], hi[0],
                           hi[1], hi[2], rad > 0 ? "not finite" : "empty");
    /* Fit the bounding sphere in the narrower of the two view angles. */
    half = fov_deg * M_PI / 360.0;
    aspect = (double)width / (double)height;
    if (aspect < 1) half = atan(tan(half) * aspect);
    d = rad / sin(half) / zoom;
    az *= M_PI / 180.0;
    el *= M_PI / 180.0;
    /* Azimuth turns about up from f0 toward s0; elevation tilts toward up. */
    ce = cos(el);
    for (a = 0; a < 3; a++) {
        dir[a] = ce * sin(az) * s0[a] + ce * cos(az) * f0[a] + sin(el) * u[a];
        eye[a] = ctr[a] + d * dir[a];
    }
    /* Looking straight along the up axis: f0 is up on screen. */
    memcpy(lup, fabs(ce) < 1e-9 ? f0 : u, sizeof lup);
    return pvr_camera_lookat_err(c, eye, ctr, lup, fov_deg, ortho, width, height, err);
}

pvr_status pvr_camera_orbit(pvr_camera *c, const double lo[3], const double hi[3], double az, double el,
                            double zoom, double fov_deg, int ortho, int width, int height)
{
    static const double up[3] = {0, 0, -1};
    return pvr_camera_orbit_up(c, lo, hi, az, el, zoom, fov_deg, ortho, width, height, up, NULL);
}

void pvr_camera_ray(const pvr_camera *c, double px, double py, double org[3], double dir[3])
{
    double sx, sy;
    int a;
    if (!c || !org || !dir) return;
    sx = (2.0 * px / c->width - 1.0) * c->half_w;
    sy = (1.0 - 2.0 * py / c->height) * c->half_h;
    if (c->ortho) {
        for (a = 0; a < 3; a++) {
            org[a] = c->eye[a] + sx * c->right[a] + sy * c->upv[a];
            dir[a] = c->fwd[a];
        }
    } else {
        double n;
        for (a = 0; a < 3; a++) {
            org[a] = c->eye[a];
            dir[a] = c->fwd[a] + sx * c->right[a] + sy * c->upv[a];
        }
        n = sqrt(dot3(dir, dir));
        for (a = 0; a < 3; a++) dir[a] /= n;
    }
}

int pvr_camera_project(const pvr_camera *c, const double p[3], double *px, double *py)
{
    double v[3], z, sx, sy;
    int a;
    if (!c || !p || !px || !py) return 0;
    for (a = 0; a < 3; a++) v[a] = p[a] - c->eye[a];
    z = dot3(v, c->fwd);
    sx = dot3(v, c->right);
    sy = dot3(v, c->upv);
    if (!c->ortho) {
        if (!(z > 1e-12)) return 0;
        sx /= z;
        sy /= z;
    }
    *px = (sx / c->half_w + 1.0) * 0.5 * c->width;
    *py = (1.0 - sy / c->half_h) * 0.5 * c->height;
    return 1;
}
