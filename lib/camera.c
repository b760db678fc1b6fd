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

pvr_status pvr_camera_update(pvr_camera *c)
{
    double f[3], r[3], u[3], dist;
    int a;
    if (!c) return PVR_EINVAL;
    for (a = 0; a < 3; a++)
        if (!isfinite(c->eye[a]) || !isfinite(c->focus[a]) || !isfinite(c->up[a])) return PVR_EINVAL;
    if (!(c->fov_deg > 0 && c->fov_deg < 180)) return PVR_EINVAL;
    if (c->width < 1 || c->height < 1 || c->width > 65536 || c->height > 65536) return PVR_EINVAL;
    for (a = 0; a < 3; a++) f[a] = c->focus[a] - c->eye[a];
    dist = norm3(f);
    if (!(dist > 0)) return PVR_EINVAL;
    memcpy(u, c->up, sizeof u);
    if (!(norm3(u) > 0)) return PVR_EINVAL;
    cross3(f, u, r);
    if (!(norm3(r) > 1e-9)) return PVR_EINVAL; /* up parallel to the view */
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

pvr_status pvr_camera_lookat(pvr_camera *c, const double eye[3], const double focus[3], const double up[3],
                             double fov_deg, int ortho, int width, int height)
{
    if (!c || !eye || !focus || !up) return PVR_EINVAL;
    memset(c, 0, sizeof *c);
    memcpy(c->eye, eye, sizeof c->eye);
    memcpy(c->focus, focus, sizeof c->focus);
    memcpy(c->up, up, sizeof c->up);
    c->fov_deg = fov_deg;
    c->ortho = ortho ? 1 : 0;
    c->width = width;
    c->height = height;
    return pvr_camera_update(c);
}

pvr_status pvr_camera_orbit(pvr_camera *c, const double lo[3], const double hi[3], double az, double el,
                            double zoom, double fov_deg, int ortho, int width, int height)
{
    double ctr[3], eye[3], up[3] = {0, 0, -1}, rad = 0, d, dir[3], half;
    double aspect;
    int a;
    if (!c || !lo || !hi) return PVR_EINVAL;
    if (!(zoom > 0) || !isfinite(zoom) || !isfinite(az) || !isfinite(el) || !(fov_deg > 0 && fov_deg < 180) ||
        width < 1 || height < 1)
        return PVR_EINVAL;
    for (a = 0; a < 3; a++) {
        ctr[a] = 0.5 * (lo[a] + hi[a]);
        rad += 0.25 * (hi[a] - lo[a]) * (hi[a] - lo[a]);
    }
    rad = sqrt(rad);
    if (!(rad > 0)) return PVR_EINVAL;
    /* Fit the bounding sphere in the narrower of the two view angles. */
    half = fov_deg * M_PI / 360.0;
    aspect = (double)width / (double)height;
    if (aspect < 1) half = atan(tan(half) * aspect);
    d = rad / sin(half) / zoom;
    az *= M_PI / 180.0;
    el *= M_PI / 180.0;
    /* Elevation toward "up" (world -z); azimuth 0 puts the eye on the +y side. */
    dir[0] = cos(el) * sin(az);
    dir[1] = cos(el) * cos(az);
    dir[2] = -sin(el);
    for (a = 0; a < 3; a++) eye[a] = ctr[a] + d * dir[a];
    if (fabs(cos(el)) < 1e-9) { /* looking straight down the up axis */
        up[0] = 0; up[1] = 1; up[2] = 0;
    }
    return pvr_camera_lookat(c, eye, ctr, up, fov_deg, ortho, width, height);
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
