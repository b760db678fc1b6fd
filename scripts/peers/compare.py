#!/usr/bin/python3
"""Compares pvr's and VTK's image of one scene: how well the cameras and the
transfer functions agree.

usage: compare.py PVR.png VTK.png SIDE_BY_SIDE.png [LABEL]
Prints one JSON object:
  coverage_iou      intersection over union of the pixels each renderer
                    covers (any channel > 4/255): the camera's framing;
  bbox_pvr/bbox_vtk the covered pixels' bounding boxes [x0, y0, x1, y1];
  centroid_shift_px the distance between the coverage masks' centroids;
  rmse, mean_pvr, mean_vtk  over all channels, 0..255 units;
  corr              Pearson correlation of the two luminance images.
Writes PVR | VTK | 4 x |PVR - VTK| side by side.
"""
import json
import sys

import numpy as np
import vtkmodules.all as vtk
from vtkmodules.util import numpy_support


def read_png(path):
    r = vtk.vtkPNGReader()
    r.SetFileName(path)
    r.Update()
    im = r.GetOutput()
    w, h, _ = im.GetDimensions()
    a = numpy_support.vtk_to_numpy(im.GetPointData().GetScalars()).reshape(h, w, -1)[::-1]  # row 0 = top
    return a[:, :, :3].astype(np.float64)


def write_png(path, a):
    h, w, c = a.shape
    im = vtk.vtkImageData()
    im.SetDimensions(w, h, 1)
    arr = numpy_support.numpy_to_vtk(np.ascontiguousarray(a[::-1]).reshape(-1, c), deep=1,
                                     array_type=vtk.VTK_UNSIGNED_CHAR)
    im.GetPointData().SetScalars(arr)
    wr = vtk.vtkPNGWriter()
    wr.SetFileName(path)
    wr.SetInputData(im)
    wr.Write()


def mask_stats(m):
    ys, xs = np.nonzero(m)
    if len(xs) == 0:
        return [0, 0, 0, 0], (0.0, 0.0)
    return [int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max())], (xs.mean(), ys.mean())


def main():
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    p, v = read_png(sys.argv[1]), read_png(sys.argv[2])
    if p.shape != v.shape:
        sys.exit("compare.py: sizes differ: %s vs %s" % (p.shape, v.shape))
    mp, mv = p.max(axis=2) > 4, v.max(axis=2) > 4
    union = np.count_nonzero(mp | mv)
    bp, cp = mask_stats(mp)
    bv, cv = mask_stats(mv)
    lp, lv = p.mean(axis=2).ravel(), v.mean(axis=2).ravel()
    corr = float(np.corrcoef(lp, lv)[0, 1]) if lp.std() > 0 and lv.std() > 0 else 0.0
    out = {"label": sys.argv[4] if len(sys.argv) > 4 else "",
           "coverage_iou": np.count_nonzero(mp & mv) / union if union else 1.0,
           "bbox_pvr": bp, "bbox_vtk": bv,
           "centroid_shift_px": float(np.hypot(cp[0] - cv[0], cp[1] - cv[1])),
           "rmse": float(np.sqrt(np.mean((p - v) ** 2))), "mean_pvr": float(p.mean()), "mean_vtk": float(v.mean()),
           "corr": corr}
    diff = np.clip(4 * np.abs(p - v), 0, 255)
    write_png(sys.argv[3], np.concatenate([p, v, diff], axis=1).astype(np.uint8))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
