#!/usr/bin/python3
"""Renders a raw volume with VTK's vtkFixedPointVolumeRayCastMapper the way
pvr-render renders it, and times the renders.

The scene is set up to match pvr-render's defaults and the options given:
  - the volume: a headerless raw file (x fastest) with pvr's geometry
    (origin + index * spacing), so world coordinates are the same;
  - the transfer function: the ParaView JSON file pvr-render reads with
    --tf (RGBPoints and Points in data units, linear; midpoint/sharpness
    ignored as pvr ignores them), RGB colour space;
  - opacity per unit distance = the smallest spacing, pvr's reference step
    (include/pvr/tf.h: "the opacity of one reference step");
  - sample distance = smallest spacing / rate (pvr --rate), no automatic
    adjustment, one ray per pixel (image sample distance 1);
  - shading: Phong with pvr_render_params_default's ambient 0.2, diffuse
    0.7, specular 0.3, specular power 32, under a white headlight (pvr's
    default light), two-sided, with a white ambient colour;
  - the camera: pvr_camera_orbit of lib/camera.c recomputed below (eye on
    a sphere around the bounding box centre, distance fitting the bounding
    sphere in the narrower view angle, view-up world -z, vertical view
    angle = pvr's --fov);
  - threads: vtkMultiThreader's global maximum and the mapper's count.

Timing: one warm-up Render() (VTK computes and encodes its gradients
there), then --repeat timed renWin.Render() calls. Prints one JSON object:
render_s (each timed render), median_s, best_s, warmup_s, vmhwm_kb (peak RSS
of this process from /proc), sha256 of the voxels handed to VTK, camera.

Run it under an X server; an offscreen window is used (xvfb-run -a works).
"""
import argparse
import hashlib
import json
import math
import sys
import time

import numpy as np
import vtkmodules.all as vtk
from vtkmodules.util import numpy_support

DEFAULTS = {"ambient": 0.2, "diffuse": 0.7, "specular": 0.3, "shininess": 32.0}  # include/pvr/render.h
VTK_TYPES = {"uint8": ("u1", vtk.VTK_UNSIGNED_CHAR), "int16": ("<i2", vtk.VTK_SHORT),
             "uint16": ("<u2", vtk.VTK_UNSIGNED_SHORT), "float32": ("<f4", vtk.VTK_FLOAT)}


def triple(s, cast=float):
    v = [cast(x) for x in s.split(",")]
    return v * 3 if len(v) == 1 else v


def orbit_camera(lo, hi, az, el, zoom, fov_deg, width, height):
    """lib/camera.c pvr_camera_orbit: eye, focus, up."""
    ctr = [0.5 * (lo[a] + hi[a]) for a in range(3)]
    rad = math.sqrt(sum(0.25 * (hi[a] - lo[a]) ** 2 for a in range(3)))
    half = fov_deg * math.pi / 360.0
    aspect = width / height
    if aspect < 1:
        half = math.atan(math.tan(half) * aspect)
    d = rad / math.sin(half) / zoom
    az, el = math.radians(az), math.radians(el)
    direction = [math.cos(el) * math.sin(az), math.cos(el) * math.cos(az), -math.sin(el)]
    eye = [ctr[a] + d * direction[a] for a in range(3)]
    up = [0.0, 0.0, -1.0]
    if abs(math.cos(el)) < 1e-9:
        up = [0.0, 1.0, 0.0]
    return eye, ctr, up


def read_tf(path):
    with open(path) as fh:
        js = json.load(fh)
    if isinstance(js, list):
        js = next(o for o in js if isinstance(o, dict) and "RGBPoints" in o)
    rgb = js["RGBPoints"]
    pts = js.get("Points")
    ctf = vtk.vtkColorTransferFunction()
    ctf.SetColorSpaceToRGB()
    for i in range(0, len(rgb), 4):
        ctf.AddRGBPoint(rgb[i], rgb[i + 1], rgb[i + 2], rgb[i + 3])
    otf = vtk.vtkPiecewiseFunction()
    if pts:
        for i in range(0, len(pts), 4):
            otf.AddPoint(pts[i], pts[i + 1])  # linear segments, as pvr reads them
    else:  # pvr's default without "Points": a ramp 0..1 over the colour points
        xs = rgb[0::4]
        otf.AddPoint(min(xs), 0.0)
        otf.AddPoint(max(xs), 1.0)
    return ctf, otf


def main():
    ap = argparse.ArgumentParser(description="VTK FixedPoint peer of pvr-render")
    ap.add_argument("--raw", required=True, help="raw voxels, x fastest, little-endian")
    ap.add_argument("--dims", required=True, help="X,Y,Z")
    ap.add_argument("--type", default="uint8", choices=sorted(VTK_TYPES))
    ap.add_argument("--spacing", default="1")
    ap.add_argument("--origin", default="0")
    ap.add_argument("--tf", required=True, help="ParaView JSON (the file given to pvr-render --tf)")
    ap.add_argument("--size", default="512x512")
    ap.add_argument("--rate", type=float, default=1.0)
    ap.add_argument("--shading", default="phong", choices=["phong", "none"])
    ap.add_argument("--azimuth", type=float, default=0.0)
    ap.add_argument("--elevation", type=float, default=0.0)
    ap.add_argument("--zoom", type=float, default=1.0)
    ap.add_argument("--fov", type=float, default=30.0)
    ap.add_argument("--threads", type=int, default=0, help="0: VTK's default (all cores)")
    ap.add_argument("--repeat", type=int, default=3, help="timed renders after the warm-up")
    ap.add_argument("--png", help="write the last image here")
    a = ap.parse_args()

    dims = triple(a.dims, int)
    sp = triple(a.spacing)
    org = triple(a.origin)
    w, h = (int(x) for x in a.size.lower().split("x"))
    npt, vtype = VTK_TYPES[a.type]
    raw = np.fromfile(a.raw, dtype=npt)
    if raw.size != dims[0] * dims[1] * dims[2]:
        sys.exit("vtk_render.py: %s holds %d voxels, want %d" % (a.raw, raw.size, dims[0] * dims[1] * dims[2]))

    if a.threads > 0:
        vtk.vtkMultiThreader.SetGlobalMaximumNumberOfThreads(a.threads)
        vtk.vtkMultiThreader.SetGlobalDefaultNumberOfThreads(a.threads)

    img = vtk.vtkImageData()
    img.SetDimensions(*dims)
    img.SetSpacing(*sp)
    img.SetOrigin(*org)
    arr = numpy_support.numpy_to_vtk(raw, deep=1, array_type=vtype)
    arr.SetName("scalars")
    img.GetPointData().SetScalars(arr)
    # the bytes VTK holds, read back out of its array
    held = numpy_support.vtk_to_numpy(img.GetPointData().GetScalars())
    sha = hashlib.sha256(np.ascontiguousarray(held).tobytes()).hexdigest()
    del raw

    ctf, otf = read_tf(a.tf)
    ref_step = min(sp)
    prop = vtk.vtkVolumeProperty()
    prop.SetColor(ctf)
    prop.SetScalarOpacity(otf)
    prop.SetScalarOpacityUnitDistance(ref_step)
    prop.SetInterpolationTypeToLinear()
    if a.shading == "phong":
        prop.ShadeOn()
        prop.SetAmbient(DEFAULTS["ambient"])
        prop.SetDiffuse(DEFAULTS["diffuse"])
        prop.SetSpecular(DEFAULTS["specular"])
        prop.SetSpecularPower(DEFAULTS["shininess"])
    else:
        prop.ShadeOff()

    mapper = vtk.vtkFixedPointVolumeRayCastMapper()
    mapper.SetInputData(img)
    mapper.SetBlendModeToComposite()
    mapper.SetAutoAdjustSampleDistances(0)
    mapper.SetLockSampleDistanceToInputSpacing(0)
    mapper.SetSampleDistance(ref_step / a.rate)
    mapper.SetInteractiveSampleDistance(ref_step / a.rate)
    mapper.SetImageSampleDistance(1.0)
    mapper.SetMinimumImageSampleDistance(1.0)
    mapper.SetMaximumImageSampleDistance(1.0)
    mapper.SetIntermixIntersectingGeometry(0)
    if a.threads > 0:
        mapper.SetNumberOfThreads(a.threads)

    vol = vtk.vtkVolume()
    vol.SetMapper(mapper)
    vol.SetProperty(prop)

    ren = vtk.vtkRenderer()
    ren.SetBackground(0, 0, 0)
    ren.AddVolume(vol)
    # pvr's light: a white headlight whose ambient term is ka * white. VTK's
    # shading tables take the ambient term as ka * the light's ambient
    # colour, which is black for a default vtkLight (and for the light the
    # renderer would create): set it white, or VTK has no ambient at all.
    light = vtk.vtkLight()
    light.SetLightTypeToHeadlight()
    light.SetAmbientColor(1, 1, 1)
    light.SetDiffuseColor(1, 1, 1)
    light.SetSpecularColor(1, 1, 1)
    light.SetIntensity(1.0)
    ren.AutomaticLightCreationOff()
    ren.AddLight(light)
    ren.TwoSidedLightingOn()  # pvr's diffuse term is two-sided
    win = vtk.vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.SetSize(w, h)
    win.SetMultiSamples(0)
    win.AddRenderer(ren)

    lo = org
    hi = [org[i] + (dims[i] - 1) * sp[i] for i in range(3)]
    eye, focus, up = orbit_camera(lo, hi, a.azimuth, a.elevation, a.zoom, a.fov, w, h)
    cam = ren.GetActiveCamera()
    cam.SetPosition(*eye)
    cam.SetFocalPoint(*focus)
    cam.SetViewUp(*up)
    cam.SetViewAngle(a.fov)  # vertical, as pvr's --fov
    ren.ResetCameraClippingRange()

    t0 = time.perf_counter()
    win.Render()
    warm = time.perf_counter() - t0
    times = []
    for _ in range(a.repeat):
        t0 = time.perf_counter()
        win.Render()
        times.append(time.perf_counter() - t0)

    if a.png:
        grab = vtk.vtkWindowToImageFilter()
        grab.SetInput(win)
        grab.SetInputBufferTypeToRGB()
        grab.ReadFrontBufferOff()
        grab.Update()
        wr = vtk.vtkPNGWriter()
        wr.SetFileName(a.png)
        wr.SetInputConnection(grab.GetOutputPort())
        wr.Write()

    hwm = 0
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                hwm = int(line.split()[1])
    st = sorted(times) or [None]
    print(json.dumps({
        "vtk": vtk.vtkVersion.GetVTKVersion(), "threads": mapper.GetNumberOfThreads(),
        "sample_distance": mapper.GetSampleDistance(), "render_s": times,
        "median_s": st[len(st) // 2] if len(st) % 2 or not times else 0.5 * (st[len(st) // 2 - 1] + st[len(st) // 2]),
        "best_s": st[0], "warmup_s": warm, "vmhwm_kb": hwm, "sha256": sha,
        "camera": {"position": list(cam.GetPosition()), "focal_point": list(cam.GetFocalPoint()),
                   "view_up": list(cam.GetViewUp()), "view_angle": cam.GetViewAngle()}}))


if __name__ == "__main__":
    main()
