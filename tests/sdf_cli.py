#!/usr/bin/python3
"""End-to-end tests of arteria-sdf against analytic distances, scipy and nibabel/meshio.

usage: sdf_cli.py BIN_DIR WORK_DIR
"""
import base64
import json
import math
import os
import re
import shutil
import struct
import subprocess
import sys

import meshio
import nibabel as nib
import numpy as np
from scipy import ndimage

BIN, WORK = sys.argv[1], sys.argv[2]
TOOL = os.path.join(BIN, "arteria-sdf")
shutil.rmtree(WORK, ignore_errors=True)
os.makedirs(WORK)
failures = []


def check(cond, what):
    if not cond:
        failures.append(what)
        print("FAIL:", what)


def run(*args):
    p = subprocess.run([TOOL, "--quiet", *args], capture_output=True, text=True)
    return p.returncode, p.stderr.strip()


def path(name):
    return os.path.join(WORK, name)


def write_ply(name, points, triangles):
    with open(path(name), "w") as f:
        f.write("ply\nformat ascii 1.0\nelement vertex %d\nproperty float64 x\nproperty float64 y\n"
                "property float64 z\nelement face %d\nproperty list uchar int vertex_indices\nend_header\n"
                % (len(points), len(triangles)))
        for p in points:
            f.write("%r %r %r\n" % tuple(p))
        for t in triangles:
            f.write("3 %d %d %d\n" % tuple(t))
    return path(name)


def vtp_float_arrays(filename):
    """Float64 DataArrays of a VTK XML file written in binary (base64, UInt64 header) format."""
    text = open(filename).read()
    check('header_type="UInt64"' in text, "vtp header type")
    arrays = {}
    for m in re.finditer(r'<DataArray type="Float64" Name="(\w+)"[^>]*format="binary">\s*(\S+)\s*</DataArray>', text):
        # The 8-byte header and the data are base64-encoded separately (12 characters + rest).
        n = struct.unpack("<Q", base64.b64decode(m.group(2)[:12]))[0]
        arrays[m.group(1)] = np.frombuffer(base64.b64decode(m.group(2)[12:])[:n], dtype="<f8")
    return arrays


def sphere(radius, rings, segments):
    pts = [(0.0, 0.0, radius)]
    for r in range(1, rings):
        th = math.pi * r / rings
        for s in range(segments):
            ph = 2 * math.pi * s / segments
            pts.append((radius * math.sin(th) * math.cos(ph), radius * math.sin(th) * math.sin(ph),
                        radius * math.cos(th)))
    pts.append((0.0, 0.0, -radius))
    south = len(pts) - 1
    at = lambda r, s: 1 + (r - 1) * segments + s % segments
    tris = [(0, at(1, s), at(1, s + 1)) for s in range(segments)]
    for r in range(1, rings - 1):
        for s in range(segments):
            tris += [(at(r, s), at(r + 1, s), at(r + 1, s + 1)), (at(r, s), at(r + 1, s + 1), at(r, s + 1))]
    tris += [(south, at(rings - 1, s + 1), at(rings - 1, s)) for s in range(segments)]
    return np.array(pts), np.array(tris)


def tube(radius, length, segments, rows, z0=0.0):
    pts = [(radius * math.cos(2 * math.pi * s / segments), radius * math.sin(2 * math.pi * s / segments),
            z0 + length * r / rows) for r in range(rows + 1) for s in range(segments)]
    at = lambda r, s: r * segments + s % segments
    tris = []
    for r in range(rows):
        for s in range(segments):
            tris += [(at(r, s), at(r, s + 1), at(r + 1, s + 1)), (at(r, s), at(r + 1, s + 1), at(r + 1, s))]
    return np.array(pts), np.array(tris)


# --- closed sphere: volume on an oblique anisotropic grid -------------------------------------
R, RINGS, SEG = 8.0, 48, 96
sag = R * (1 - math.cos(math.pi / RINGS) * math.cos(math.pi / SEG))
sp, st = sphere(R, RINGS, SEG)
centre = np.array([1.0, -2.0, 3.0])
write_ply("sphere.ply", sp + centre, st)
c, s = math.cos(0.3), math.sin(0.3)
rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.array([[1, 0, 0], [0, c, s], [0, -s, c]])
spacing = np.array([0.8, 0.9, 1.2])
shape = (26, 24, 20)
lps_origin = centre - rot @ (spacing * (np.array(shape) - 1) / 2)
lps_affine = np.eye(4)
lps_affine[:3, :3] = rot * spacing
lps_affine[:3, 3] = lps_origin
ras_affine = np.diag([-1, -1, 1, 1]) @ lps_affine
nib.save(nib.Nifti1Image(np.zeros(shape, np.float32), ras_affine), path("grid.nii.gz"))
rc, err = run("--mesh", path("sphere.ply"), "--like", path("grid.nii.gz"), "--out", path("vol"))
check(rc == 0, "volume run: " + err)
if rc == 0:
    img = nib.load(path("vol/sdf.nii.gz"))
    d = np.asarray(img.dataobj)
    ijk = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1).reshape(-1, 3)
    lps = (np.diag([-1, -1, 1]) @ (img.affine[:3, :3] @ ijk.T + img.affine[:3, 3:4])).T
    exact = np.linalg.norm(lps - centre, axis=1) - R
    err_max = np.abs(d.reshape(-1) - exact).max()
    check(err_max <= sag + 1e-4, "volume vs analytic sphere: max error %g > %g" % (err_max, sag))
    summary = json.load(open(path("vol/summary.json")))
    check(summary["sign_rule"] == "winding" and summary["surface"]["closed"], "summary sign rule: %s" % summary)
    check(os.path.exists(path("vol/config.json")) and os.path.exists(path("vol/log.txt")), "config/log")
rc, err = run("--mesh", path("sphere.ply"), "--like", path("grid.nii.gz"), "--band", "1.5", "--out", path("band"))
check(rc == 0, "band run: " + err)
if rc == 0:
    d = np.asarray(nib.load(path("band/sdf.nii.gz")).dataobj).reshape(-1)
    far = np.abs(exact) > 1.5 + sag
    check(np.all(np.abs(d[far]) == np.float32(1.5)), "band: far voxels are +-band")
    check(np.all(np.sign(d[far]) == np.sign(exact[far])), "band: far voxel signs")
    near = np.abs(exact) < 1.5 - sag
    check(np.abs(d[near] - exact[near]).max() <= sag + 1e-4, "band: near voxels exact")

# --- points against the sphere ------------------------------------------------------------
rng = np.random.default_rng(1)
pts = centre + rng.uniform(-12, 12, (500, 3))
with open(path("points.csv"), "w") as f:
    f.write("x,y,z\n" + "".join("%r,%r,%r\n" % tuple(p) for p in pts))
rc, err = run("--mesh", path("sphere.ply"), "--points", path("points.csv"), "--out", path("pts"))
check(rc == 0, "points run: " + err)
if rc == 0:
    rows = np.loadtxt(path("pts/distances.csv"), delimiter=",", skiprows=1)
    check(open(path("pts/distances.csv")).readline().strip() == "x,y,z,distance,cx,cy,cz", "csv header")
    check(np.allclose(rows[:, :3], pts), "points echoed")
    exact = np.linalg.norm(pts - centre, axis=1) - R
    check(np.abs(rows[:, 3] - exact).max() <= sag + 1e-9, "points vs analytic")
    check(np.allclose(np.linalg.norm(rows[:, :3] - rows[:, 4:7], axis=1), np.abs(rows[:, 3]), atol=1e-9),
          "closest points at the reported distance")

# --- mesh to mesh: open tubes, both orientations ------------------------------------------
bp, bt = tube(5.5, 40, 200, 40)
write_ply("b.ply", bp, bt)
write_ply("b_flipped.ply", bp, bt[:, [0, 2, 1]])
ap, at = tube(5.0, 30, 48, 15, z0=5.0)
meshio.write(path("a.vtk"), meshio.Mesh(ap, [("triangle", at)]), binary=False)
bsag = 5.5 * (1 - math.cos(math.pi / 200))
for name, expected in (("b.ply", -0.5), ("b_flipped.ply", 0.5)):
    out = path("m2m_" + name)
    rc, err = run("--mesh", path("a.vtk"), "--target", path(name), "--out", out)
    check(rc == 0, "mesh-to-mesh run: " + err)
    if rc == 0:
        arrays = vtp_float_arrays(os.path.join(out, "distance.vtp"))
        dist, area = arrays["distance"], arrays["area"]
        check(np.abs(dist - expected).max() <= bsag + 1e-9, "%s: distances %g..%g" % (name, dist.min(), dist.max()))
        perimeter = 2 * 48 * 5.0 * math.sin(math.pi / 48)
        check(abs(area.sum() - perimeter * 30) < 1e-6, "lumped areas sum to the surface area")
        summary = json.load(open(os.path.join(out, "summary.json")))
        check(summary["sign_rule"] == "pseudonormal" and not summary["surface"]["closed"], "open tube rule")

# --- labels against scipy ---------------------------------------------------------------------
lab = np.zeros((30, 25, 20), np.uint8)
z, y, x = np.meshgrid(np.arange(30), np.arange(25), np.arange(20), indexing="ij")
lab[((z - 14) / 9.0) ** 2 + ((y - 12) / 7.0) ** 2 + ((x - 9) / 5.0) ** 2 < 1] = 3
lab[2, 3, 4] = 1
sampling = (0.7, 1.1, 1.9)
nib.save(nib.Nifti1Image(lab, np.diag([-sampling[0], -sampling[1], sampling[2], 1])), path("labels.nii.gz"))
rc, err = run("--labels", path("labels.nii.gz"), "--out", path("edt"))
check(rc == 0, "labels run: " + err)
if rc == 0:
    d = np.asarray(nib.load(path("edt/sdf.nii.gz")).dataobj)
    ref = ndimage.distance_transform_edt(lab == 0, sampling=sampling) - ndimage.distance_transform_edt(lab != 0, sampling=sampling)
    check(np.abs(d - ref).max() <= 1e-5 * max(1, np.abs(ref).max()), "labels vs scipy: %g" % np.abs(d - ref).max())

# --- bad input: exit code 2 and one line ------------------------------------------------------
def expect_error(args, needle, what):
    rc, err = run(*args)
    check(rc == 2, "%s: exit %d (%s)" % (what, rc, err))
    check(needle in err and len(err.splitlines()) == 1, "%s: message %r" % (what, err))


fin = np.vstack([sp, [[20.0, 0.0, 0.0]]])
expect_error(["--mesh", write_ply("fin.ply", fin, np.vstack([st, [[st[0][0], st[0][1], len(fin) - 1]]])),
              "--points", path("points.csv"), "--out", path("e1")], "not manifold", "non-manifold")
bad = st.copy()
bad[10] = bad[10][[0, 2, 1]]
expect_error(["--mesh", write_ply("inconsistent.ply", sp, bad), "--points", path("points.csv"), "--out", path("e2")],
             "not consistently oriented", "inconsistent orientation")
rc, err = run("--mesh", path("inconsistent.ply"), "--points", path("points.csv"), "--out", path("e2b"))
check("winding" in err, "inconsistent orientation names the sign rule: " + err)
expect_error(["--mesh", write_ply("empty.ply", sp, np.zeros((0, 3), int)), "--points", path("points.csv"),
              "--out", path("e3")], "no triangles", "empty mesh")
nanpts = sp.copy()
nanpts[5, 1] = float("nan")
rc, err = run("--mesh", write_ply("nan.ply", nanpts, st), "--points", path("points.csv"), "--out", path("e4"))
check(rc == 2 and "nan.ply" in err, "NaN mesh coordinate: %d %s" % (rc, err))
with open(path("nan.csv"), "w") as f:
    f.write("x,y,z\n1,2,3\n1,nan,3\n")
rc, err = run("--mesh", path("sphere.ply"), "--points", path("nan.csv"), "--out", path("e5"))
check(rc == 2 and "nan.csv" in err, "NaN point: %d %s" % (rc, err))
expect_error(["--mesh", path("sphere.ply"), "--points", path("points.csv"), "--out", path("pts")], "not empty",
             "non-empty output directory")
expect_error(["--mesh", path("sphere.ply"), "--points", path("points.csv"), "--band", "2", "--out", path("e8")],
             "--band", "band without a volume")
rc, err = run("--mesh", path("sphere.ply"), "--out", path("e6"))
check(rc == 2, "no mode: %d %s" % (rc, err))
nib.save(nib.Nifti1Image(np.zeros((4, 4, 4), np.uint8), np.eye(4)), path("blank.nii.gz"))
expect_error(["--labels", path("blank.nii.gz"), "--out", path("e7")], "no inside", "blank label image")

print("%d failure(s)" % len(failures))
sys.exit(1 if failures else 0)
