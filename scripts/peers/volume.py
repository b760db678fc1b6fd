#!/usr/bin/python3
"""Writes the voxels pvr samples for a volume spec to a raw file (plus a
NRRD header beside it), so a peer renderer reads the very same bytes.

The bytes come from pvr itself: libpvr.so's pvr_volume_open(SPEC), through
ctypes. For builtin:ml:N[:TYPE] and builtin:shells:N[:TYPE] the script also
recomputes the volume independently in numpy from the closed form and the
quantization include/pvr/volume.h documents, and reports whether the two
agree byte for byte (sha256 of each).

usage: volume.py --lib build/lib/libpvr.so --spec builtin:ml:256:uint8 --out FILE.raw
Prints one JSON object: dims, spacing, origin, type, bytes, sha256, numpy_sha256,
numpy_identical, numpy_voxels_differing.
"""
import argparse
import ctypes
import hashlib
import json
import math
import sys

NP_TYPES = {0: "uint8", 1: "int16", 2: "uint16", 3: "float32"}
NRRD_TYPES = {"uint8": "uint8", "int16": "int16", "uint16": "uint16", "float32": "float"}


def pvr_bytes(lib_path, spec):
    lib = ctypes.CDLL(lib_path)
    vp = ctypes.c_void_p
    lib.pvr_volume_open.argtypes = [ctypes.c_char_p, ctypes.POINTER(vp), ctypes.c_char_p]
    lib.pvr_volume_open.restype = ctypes.c_int
    for f in ("pvr_volume_dims",):
        getattr(lib, f).argtypes = [vp, ctypes.POINTER(ctypes.c_int)]
    for f in ("pvr_volume_spacing", "pvr_volume_origin"):
        getattr(lib, f).argtypes = [vp, ctypes.POINTER(ctypes.c_double)]
    lib.pvr_volume_type.argtypes = [vp]
    lib.pvr_volume_type.restype = ctypes.c_int
    lib.pvr_volume_cdata.argtypes = [vp]
    lib.pvr_volume_cdata.restype = vp
    lib.pvr_volume_bytes.argtypes = [vp]
    lib.pvr_volume_bytes.restype = ctypes.c_size_t
    lib.pvr_volume_destroy.argtypes = [vp]
    err = ctypes.create_string_buffer(1024)  # pvr_err is a char[PVR_ERR_MAX]; generous
    v = vp()
    st = lib.pvr_volume_open(spec.encode(), ctypes.byref(v), err)
    if st != 0:
        sys.exit("volume.py: pvr_volume_open(%s): %s" % (spec, err.value.decode(errors="replace")))
    dims = (ctypes.c_int * 3)()
    sp = (ctypes.c_double * 3)()
    org = (ctypes.c_double * 3)()
    lib.pvr_volume_dims(v, dims)
    lib.pvr_volume_spacing(v, sp)
    lib.pvr_volume_origin(v, org)
    t = NP_TYPES[lib.pvr_volume_type(v)]
    data = ctypes.string_at(lib.pvr_volume_cdata(v), lib.pvr_volume_bytes(v))
    lib.pvr_volume_destroy(v)
    return list(dims), list(sp), list(org), t, data


def numpy_bytes(spec, dims, t):
    """The closed forms of lib/builtin.c and the documented quantization."""
    import numpy as np
    parts = spec.split(":")
    if len(parts) < 3 or parts[0] != "builtin" or parts[1] not in ("ml", "shells"):
        return None
    n = dims[0]
    h = 2.0 / (n - 1)
    i = np.arange(n, dtype=np.float64)
    c = -1 + i * h
    z, y, x = np.meshgrid(c, c, c, indexing="ij")  # x fastest in memory
    if parts[1] == "ml":
        fm, alpha = 6.0, 0.25
        r = np.sqrt(x * x + y * y)
        rho = np.cos(2.0 * math.pi * fm * np.cos(math.pi * r / 2.0))
        f = (1.0 - np.sin(math.pi * z / 2.0) + alpha * (1.0 + rho)) / (2.0 * (1.0 + alpha))
    else:
        r = np.sqrt(x * x + y * y + z * z)
        f = np.where(r > 1.0, 0.0, 0.5 + 0.5 * np.cos(2.0 * math.pi * 4.0 * r))
    if t == "float32":
        return f.astype("<f4").tobytes()
    f = np.clip(f, 0.0, 1.0)
    if t == "uint8":
        q = np.round(f * 255.0).astype("u1")  # f >= 0: numpy's half-to-even only differs at exact .5
    elif t == "uint16":
        q = np.round(f * 65535.0).astype("<u2")
    else:
        q = (np.round(f * 65535.0) - 32768).astype("<i2")
    return q.tobytes()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--lib", required=True)
    ap.add_argument("--spec", required=True)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    dims, sp, org, t, data = pvr_bytes(a.lib, a.spec)
    with open(a.out, "wb") as fh:
        fh.write(data)
    nhdr = a.out.rsplit(".", 1)[0] + ".nhdr"
    with open(nhdr, "w") as fh:
        fh.write("NRRD0004\n# %s, written by scripts/peers/volume.py from libpvr\n" % a.spec)
        fh.write("type: %s\ndimension: 3\nsizes: %d %d %d\n" % (NRRD_TYPES[t], dims[0], dims[1], dims[2]))
        fh.write("space directions: (%.17g,0,0) (0,%.17g,0) (0,0,%.17g)\n" % tuple(sp))
        fh.write("space origin: (%.17g,%.17g,%.17g)\n" % tuple(org))
        fh.write("endian: little\nencoding: raw\ndata file: %s\n" % a.out.rsplit("/", 1)[-1])
    out = {"spec": a.spec, "file": a.out, "nhdr": nhdr, "dims": dims, "spacing": sp, "origin": org,
           "type": t, "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}
    ref = numpy_bytes(a.spec, dims, t)
    if ref is not None:
        import numpy as np
        out["numpy_sha256"] = hashlib.sha256(ref).hexdigest()
        out["numpy_identical"] = ref == data
        a8 = np.frombuffer(data, dtype="u1")
        b8 = np.frombuffer(ref, dtype="u1")
        w = {"uint8": 1, "int16": 2, "uint16": 2, "float32": 4}[t]
        out["numpy_voxels_differing"] = int(np.count_nonzero((a8 != b8).reshape(-1, w).any(axis=1)))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
