"""End-to-end tests of arteria-register against independent oracles (nibabel reads every
output; the truth fields are analytic or applied with scipy).

usage: register_e2e.py MODE ARTERIA_REGISTER WORKDIR
  synthetic  oblique anisotropic blob pair with a known smooth field: accuracy, --points
             agree with the dense field, `apply` reproduces warped.nii.gz and points.csv
  real       nibabel's anatomical.nii (real T1) pulled back through a known field, with a
             smooth multiplicative bias on F: accuracy with the gain (default) and offset
             intensity models and with --no-intensity
  badinput   different dimension, empty mask, NaN voxels, unreadable file: exit 2, one
             line, no result files in DIR
  failure    a pair whose registration loses the overlap: exit 1, one line, only the log
"""
import csv
import json
import os
import shutil
import subprocess
import sys

import nibabel as nib
import numpy as np
from scipy import ndimage

LPS = np.diag([-1.0, -1.0, 1.0])


def fail(msg):
    print("FAIL:", msg)
    sys.exit(1)


def check(cond, msg):
    if not cond:
        fail(msg)
    print("ok:", msg)


def lps_affine(direction, spacing, origin_lps):
    """NIfTI (RAS) affine of an LPS geometry."""
    a = np.eye(4)
    a[:3, :3] = LPS @ direction @ np.diag(spacing)
    a[:3, 3] = LPS @ origin_lps
    return a


def voxel_lps(affine, shape):
    """LPS mm of every voxel centre, shape (*shape, 3)."""
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1).astype(float)
    ras = idx @ affine[:3, :3].T + affine[:3, 3]
    return ras @ LPS.T


def smooth_field(p, centre, extent, amp):
    q = (p - centre) * (np.pi / extent)
    return amp * np.stack([np.sin(q[..., 0] + 0.3) * np.cos(q[..., 1]) * np.cos(0.5 * q[..., 2]),
                           0.8 * np.cos(q[..., 0] - 0.2) * np.sin(q[..., 1] + 0.4) * np.cos(0.7 * q[..., 2]),
                           0.6 * np.cos(0.6 * q[..., 0]) * np.cos(q[..., 1]) * np.sin(q[..., 2] + 0.2)], -1)


def blobs(p, centre, radius):
    d = p - centre
    step = lambda s: 0.5 * (1 + np.tanh(s / 1.0))
    v = 0.3 * step(radius - np.linalg.norm(d, axis=-1))
    for c, r, a in [((0.35, 0.1, 0.0), 0.22, 0.7), ((-0.3, 0.25, 0.2), 0.18, 0.5),
                    ((0.0, -0.35, -0.15), 0.25, 0.6), ((-0.1, -0.05, 0.4), 0.15, 0.4)]:
        q = (d - np.array(c) * radius) / np.array([1.0, 0.8, 1.2])
        v = v + a * step(r * radius - np.linalg.norm(q, axis=-1))
    return v


def run(args, expect=0):
    r = subprocess.run(args, capture_output=True, text=True)
    if r.returncode != expect:
        fail(f"{' '.join(map(str, args))} exited {r.returncode} (expected {expect}):\n{r.stderr}")
    return r


def read_points(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return np.array([[float(r["x"]), float(r["y"]), float(r["z"])] for r in rows])


def write_points(path, pts):
    with open(path, "w") as f:
        f.write("x,y,z\n")
        for p in pts:
            f.write(f"{p[0]:.9g},{p[1]:.9g},{p[2]:.9g}\n")


def read_field(path):
    img = nib.load(path)
    data = np.asarray(img.dataobj, dtype=np.float64)
    check(data.ndim == 5 and data.shape[3] == 1 and data.shape[4] == 3,
          f"displacement is 5-D (X,Y,Z,1,3): {data.shape}")
    check(img.header.get_intent()[0] == "vector", "displacement intent is VECTOR")
    return data[:, :, :, 0, :], img.affine


def field_at(field, affine, pts):
    """Trilinear interpolation of the LPS field at LPS points (scipy, order 1)."""
    ras = pts @ LPS.T
    idx = (np.linalg.inv(affine) @ np.c_[ras, np.ones(len(ras))].T)[:3]
    return np.stack([ndimage.map_coordinates(field[..., c], idx, order=1, mode="nearest")
                     for c in range(3)], -1)


def synthetic(exe, work):
    shape = (40, 36, 30)
    spacing = np.array([1.5, 1.4, 1.8])
    c, s = np.cos(0.3), np.sin(0.3)
    direction = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]) @ np.array(
        [[1, 0, 0], [0, np.cos(0.2), -np.sin(0.2)], [0, np.sin(0.2), np.cos(0.2)]])
    centre = np.array([12.0, -30.0, 40.0])
    origin = centre - direction @ (spacing * (np.array(shape) - 1) / 2)
    aff = lps_affine(direction, spacing, origin)
    p = voxel_lps(aff, shape)
    u = smooth_field(p, centre, 55.0, 3.0)
    ref = blobs(p + u, centre, 22.0)
    flo = blobs(p, centre, 22.0)
    nib.save(nib.Nifti1Image(ref.astype(np.float32), aff), f"{work}/ref.nii.gz")
    nib.save(nib.Nifti1Image(flo.astype(np.float32), aff), f"{work}/flo.nii.gz")
    obj = ref > 0.2
    pts = p[obj][::37]
    write_points(f"{work}/pts.csv", pts)
    out = f"{work}/out"
    run([exe, "--ref", f"{work}/ref.nii.gz", "--flo", f"{work}/flo.nii.gz", "--out", out,
         "--points", f"{work}/pts.csv", "--quiet"])
    for name in ["displacement.nii.gz", "warped.nii.gz", "intensity_offset.nii.gz",
                 "intensity_gain.nii.gz", "points.csv", "log.txt", "config.json", "summary.json"]:
        check(os.path.exists(f"{out}/{name}"), f"{name} written")
    check(not [f for f in os.listdir(out) if f.startswith(".partial")], "no temporary files left")
    summary = json.load(open(f"{out}/summary.json"))
    check(len(summary["levels"]) >= 2 and "peak_memory_mib" in summary, "summary has levels and memory")
    check(summary.get("overlap_lost") is False, "a good pair keeps its overlap (overlap_lost false)")
    field, faff = read_field(f"{out}/displacement.nii.gz")
    check(np.allclose(faff, aff, atol=1e-4), "displacement on the reference grid")
    err = np.linalg.norm(field[obj] - u[obj], axis=-1)
    print(f"synthetic: EPE mean {err.mean():.3f} p95 {np.percentile(err, 95):.3f} max {err.max():.3f} mm"
          f" (truth mean {np.linalg.norm(u[obj], axis=-1).mean():.2f} mm)")
    check(err.mean() < 0.4, f"mean endpoint error {err.mean():.3f} < 0.4 mm")
    # --points agrees with the dense field interpolated by scipy.
    mapped = read_points(f"{out}/points.csv")
    dense = pts + field_at(field, aff, pts)
    check(np.abs(mapped - dense).max() < 2e-3, f"points.csv = dense field ({np.abs(mapped - dense).max():.2e} mm)")
    # Points land where the truth sends them (R's space -> F's space).
    check(np.linalg.norm(mapped - (pts + u[obj][::37]), axis=-1).mean() < 0.4, "points mapped into F's space")
    # apply reproduces warped.nii.gz and points.csv.
    run([exe, "apply", "--displacement", f"{out}/displacement.nii.gz", "--image", f"{work}/flo.nii.gz",
         "--out", f"{work}/apply_img", "--quiet"])
    a = np.asarray(nib.load(f"{work}/apply_img/warped.nii.gz").dataobj)
    b = np.asarray(nib.load(f"{out}/warped.nii.gz").dataobj)
    check(np.array_equal(a, b), "apply --image reproduces warped.nii.gz")
    run([exe, "apply", "--displacement", f"{out}/displacement.nii.gz", "--points", f"{work}/pts.csv",
         "--out", f"{work}/apply_pts", "--quiet"])
    check(np.abs(read_points(f"{work}/apply_pts/points.csv") - mapped).max() < 2e-3,
          "apply --points reproduces points.csv")
    # warped F matches R better than F does.
    check(np.abs(b - ref)[obj].mean() < 0.3 * np.abs(flo - ref)[obj].mean(), "warped F matches R")


def real(exe, work):
    src = "/usr/lib/python3/dist-packages/nibabel/tests/data/anatomical.nii"
    img = nib.load(src)
    flo = np.asarray(img.dataobj, dtype=np.float64)
    aff = img.affine
    p = voxel_lps(aff, flo.shape)
    centre = p.reshape(-1, 3).mean(0)
    u = smooth_field(p, centre, 60.0, 4.0)
    # R(x) = F(x + u(x)): sample F (cubic spline) at the displaced points.
    q = p + u
    idx = np.tensordot(np.linalg.inv(aff)[:3, :3], (q @ LPS.T).transpose(3, 0, 1, 2), 1) + \
        np.linalg.inv(aff)[:3, 3][:, None, None, None]
    ref = ndimage.map_coordinates(flo, idx, order=3, mode="nearest")
    bias = 1 + 0.3 * np.sin(2.2 * (p[..., 0] - centre[0]) / 40 + 0.5) * np.cos(
        1.7 * (p[..., 1] - centre[1]) / 40 - 0.3)
    nib.save(nib.Nifti1Image(ref.astype(np.float32), aff), f"{work}/ref.nii.gz")
    nib.save(nib.Nifti1Image((flo * bias).astype(np.float32), aff), f"{work}/flo.nii.gz")
    obj = ndimage.binary_erosion(ref > 0.3 * ref.max(), iterations=1)
    errs = {}
    for name, extra in [("intensity", []), ("offset", ["--intensity-model", "offset"]),
                        ("no-intensity", ["--no-intensity"])]:
        out = f"{work}/{name}"
        run([exe, "--ref", f"{work}/ref.nii.gz", "--flo", f"{work}/flo.nii.gz", "--out", out, "--quiet"] + extra)
        field, _ = read_field(f"{out}/displacement.nii.gz")
        e = np.linalg.norm(field[obj] - u[obj], axis=-1)
        errs[name] = e.mean()
        print(f"real T1 ({name}): EPE mean {e.mean():.3f} p95 {np.percentile(e, 95):.3f} max {e.max():.3f} mm")
    for name in ["intensity", "offset"]:
        check(errs[name] < 1.0, f"real T1 with bias ({name}): mean EPE {errs[name]:.3f} < 1.0 mm")
        check(errs[name] < 0.5 * errs["no-intensity"], f"intensity dimension ({name}) helps with the bias")


def badinput(exe, work):
    aff = np.eye(4)
    good = np.random.default_rng(0).random((16, 16, 16)).astype(np.float32)
    nib.save(nib.Nifti1Image(good, aff), f"{work}/good.nii.gz")
    nib.save(nib.Nifti1Image(good[:, :, 0], aff), f"{work}/flat2d.nii.gz")
    nan = good.copy()
    nan[3, 4, 5] = np.nan
    nib.save(nib.Nifti1Image(nan, aff), f"{work}/nan.nii.gz")
    nib.save(nib.Nifti1Image(np.zeros_like(good), aff), f"{work}/emptymask.nii.gz")
    with open(f"{work}/broken.nii.gz", "wb") as f:
        f.write(b"\x1f\x8b not really gzip")
    cases = {
        "dimension": ["--ref", "good.nii.gz", "--flo", "flat2d.nii.gz"],
        "nan": ["--ref", "good.nii.gz", "--flo", "nan.nii.gz"],
        "emptymask": ["--ref", "good.nii.gz", "--flo", "good.nii.gz", "--ref-mask", "emptymask.nii.gz"],
        "unreadable": ["--ref", "broken.nii.gz", "--flo", "good.nii.gz"],
    }
    for name, args in cases.items():
        out = f"{work}/out_{name}"
        args = [a if not a.endswith(".nii.gz") else f"{work}/{a}" for a in args]
        r = run([exe] + args + ["--out", out, "--quiet"], expect=2)
        lines = [l for l in r.stderr.splitlines() if l.strip()]
        check(len(lines) == 1 and "error" in lines[0], f"{name}: one error line: {lines}")
        results = [f for f in os.listdir(out)] if os.path.exists(out) else []
        check(not [f for f in results if f.endswith((".nii.gz", ".csv", ".json"))],
              f"{name}: nothing written in DIR ({results})")


def failure(exe, work):
    """A straight tube through the whole image (nothing in the images pins the motion along
    its axis) that dilates and changes contrast. Without the field penalty (--field-penalty
    0) the field slides ~46 mm along the axis at the second level and loses the overlap
    (docs/registration.md): exit 1, one line, nothing but the log in DIR. With the default
    penalty it registers: the axis barely moves and the wall moves outwards."""
    aff = lps_affine(np.eye(3), [1.5, 1.5, 1.5], [0, 0, 0])
    x, y, _ = np.mgrid[0:32, 0:32, 0:32]
    r = np.hypot(x - 16, y - 16)
    nib.save(nib.Nifti1Image(((r < 6) * 1.0 + 0.2).astype(np.float32), aff), f"{work}/ref.nii.gz")
    nib.save(nib.Nifti1Image(((r < 7) * 0.5 + 0.1).astype(np.float32), aff), f"{work}/flo.nii.gz")
    out = f"{work}/out"
    r = run([exe, "--ref", f"{work}/ref.nii.gz", "--flo", f"{work}/flo.nii.gz", "--out", out, "--quiet",
             "--field-penalty", "0"], expect=1)
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    check(len(lines) == 1 and "failed: registration: lost the overlap" in lines[0], f"one failure line: {lines}")
    check(sorted(os.listdir(out)) == ["log.txt"], f"nothing but the log in DIR ({os.listdir(out)})")

    held = f"{work}/held"
    run([exe, "--ref", f"{work}/ref.nii.gz", "--flo", f"{work}/flo.nii.gz", "--out", held, "--quiet"])
    u, _ = read_field(f"{held}/displacement.nii.gz")  # LPS mm; LPS x, y run along i, j here
    axial = np.abs(u[..., 2]).max()
    check(axial < 0.5, f"the field slides {axial:.2f} mm along the axis (penalty held it to < 0.5 mm)")
    # The wall dilates from 6 to 7 voxels (9 to 10.5 mm): at the reference's wall the field
    # (reference point -> floating point) points outwards by about 1.5 mm.
    i, j = np.mgrid[0:32, 0:32]
    rr = np.hypot(i - 16, j - 16)
    ring = np.abs(rr - 6) < 0.75
    radial = ((u[..., 0] * ((i - 16) / np.maximum(rr, 1))[..., None]
               + u[..., 1] * ((j - 16) / np.maximum(rr, 1))[..., None])[ring][:, 8:24])
    check(0.75 < np.median(radial) < 2.25, f"the wall moves outwards by {np.median(radial):.2f} mm (median; 1.5 expected)")


def main():
    mode, exe, work = sys.argv[1], sys.argv[2], sys.argv[3]
    shutil.rmtree(work, ignore_errors=True)
    os.makedirs(work)
    {"synthetic": synthetic, "real": real, "badinput": badinput, "failure": failure}[mode](exe, work)
    print("PASS", mode)


if __name__ == "__main__":
    main()
