#!/usr/bin/python3
"""arteria-segment --static S --seed x,y,z end to end, and its bad input.

accuracy PHANTOM_CONFIG_JSON [--min-dice D] [--max-mesh-error MM] [-- ORACLE_ARGS...]:
arteria-phantom makes a cine series with truth; its frame 0, written as a 3D image with
nibabel, is the static image; the seed is the tube's centre (0,0,0). Scored: the grown label
by its Dice against the truth lumen of frame 0 at the voxel centres, static_mesh.vtp by its
mean radial error against frame 0's truth, and the segmentation by tests/segment_accuracy.py.
bad: a seed outside the image, a seed in the air, a 4D static image, a static image with NaN:
exit code 2, one line, nothing written."""
import json
import os
import shutil
import subprocess
import sys

import h5py
import nibabel
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "oracles"))
from refusals import refusal_failures  # noqa: E402

bin_dir, src, work, mode = sys.argv[1:5]
rest = sys.argv[5:]
tool = os.path.join(bin_dir, "arteria-segment")
shutil.rmtree(work, ignore_errors=True)
os.makedirs(work)


def run(args, **kw):
    print("+", " ".join(args), flush=True)
    return subprocess.run(args, **kw)


def truth_lumen(phantom, shape, affine):
    """Voxel centres inside the truth lumen of frame 0 (distance to the ring-centre polyline
    below the interpolated ring radius; beyond the modelled length the tube is straight)."""
    truth = json.load(open(os.path.join(phantom, "truth.json")))
    with h5py.File(os.path.join(phantom, "truth_surfaces.h5"), "r") as f:
        points = f["points"][0]
    around = truth["surfaces"]["nodes_around"]
    ring_s = np.asarray(truth["surfaces"]["ring_s_mm"])
    rings = points.reshape(len(ring_s), around, 3)
    centres, radii = rings.mean(axis=1), np.linalg.norm(rings - rings.mean(axis=1)[:, None], axis=2).mean(axis=1)
    ijk = np.stack(np.meshgrid(*[np.arange(n) for n in shape[:3]], indexing="ij"), -1).reshape(-1, 3)
    ras = ijk @ affine[:3, :3].T + affine[:3, 3]
    lps = ras * np.array([-1, -1, 1])
    sys.path.insert(0, os.path.join(src, "tests"))
    from segment_accuracy import tube_coordinates
    s, r = tube_coordinates(lps, centres, ring_s)
    return (r < np.interp(s, ring_s, radii)).reshape(shape[:3])


if mode == "accuracy":
    config, bounds, oracle = rest[0], {}, []
    i = 1
    while i < len(rest):
        if rest[i] == "--":
            oracle = rest[i + 1:]
            break
        bounds[rest[i]] = float(rest[i + 1])
        i += 2
    with open(os.path.join(work, "phantom.json"), "w") as f:
        f.write(config)
    phantom = os.path.join(work, "phantom")
    run([os.path.join(bin_dir, "arteria-phantom"), "--out", phantom, "--preset", "small",
         "--config", os.path.join(work, "phantom.json"), "--quiet"], check=True)
    cine = nibabel.load(os.path.join(phantom, "cine.nii.gz"))
    static = os.path.join(work, "static.nii.gz")
    nibabel.save(nibabel.Nifti1Image(np.asarray(cine.dataobj)[..., 0].astype(np.float32), cine.affine), static)
    seg = os.path.join(work, "seg")
    run([tool, "--series", os.path.join(phantom, "cine.nii.gz"), "--static", static, "--seed", "0,0,0",
         "--out", seg, "--quiet"], check=True)
    label = nibabel.load(os.path.join(seg, "static_label.nii.gz"))
    if label.shape[:3] != cine.shape[:3] or not np.allclose(label.affine, cine.affine, atol=1e-4):
        sys.exit("FAIL: static_label.nii.gz is not on the static image's grid")
    grown = np.asarray(label.dataobj) > 0
    truth = truth_lumen(phantom, cine.shape, cine.affine)
    dice = 2 * (grown & truth).sum() / (grown.sum() + truth.sum())
    print(json.dumps({"static_label_dice": float(dice), "static_label_voxels": int(grown.sum()),
                      "truth_voxels": int(truth.sum())}))
    # The static mesh itself against the truth of frame 0 (the static image's), before the
    # cine pipeline moves and refines it. VTK XML binary: base64 of a UInt64 byte count, then
    # the Float64 points.
    from xml.etree import ElementTree
    import base64
    points_xml = ElementTree.parse(os.path.join(seg, "static_mesh.vtp")).find(".//Points/DataArray")
    raw = points_xml.text.strip()
    if points_xml.get("format") == "binary":
        pts = np.frombuffer(base64.b64decode(raw[12:]), np.float64).reshape(-1, 3)
    else:
        pts = np.asarray(raw.split(), float).reshape(-1, 3)
    from segment_accuracy import truth_rings, tube_coordinates
    _, ring_s, centres, radii, _ = truth_rings(phantom)
    s_mesh, r_mesh = tube_coordinates(pts, centres[0], ring_s)
    err = r_mesh - np.interp(s_mesh, ring_s, radii[0])
    print(json.dumps({"static_mesh_nodes": len(pts), "static_mesh_mean_abs_radial_error_mm": float(np.abs(err).mean()),
                      "static_mesh_mean_signed_radial_error_mm": float(err.mean())}))
    max_mesh = bounds.get("--max-mesh-error", 0.3)
    if np.abs(err).mean() > max_mesh:
        sys.exit(f"FAIL: static mesh mean |r - r_true| {np.abs(err).mean():.4f} mm > {max_mesh} mm")
    summary = json.load(open(os.path.join(seg, "summary.json")))
    print(json.dumps({"static": summary.get("static")}))
    min_dice = bounds.get("--min-dice", 0.95)
    if dice < min_dice:
        sys.exit(f"FAIL: static label Dice {dice:.4f} < {min_dice}")
    if not os.path.exists(os.path.join(seg, "static_mesh.vtp")):
        sys.exit("FAIL: static_mesh.vtp missing")
    sys.exit(run([sys.executable, os.path.join(src, "tests", "segment_accuracy.py"), "--phantom", phantom,
                  "--seg", seg, *oracle]).returncode)

# Bad input: a bright tube along z in a dark bath, air in the corners.
affine = np.diag([-1.5, -1.5, 3.0, 1.0])
affine[:3, 3] = [17.25, 17.25, -10.5]  # LPS x, y in ±17.25, z in ±10.5 mm
vol = np.full((24, 24, 8, 3), 0.2, np.float32)
yy, xx = np.mgrid[0:24, 0:24]
vol[(xx - 11.5) ** 2 + (yy - 11.5) ** 2 < 36] = 1.0
vol[(xx - 11.5) ** 2 + (yy - 11.5) ** 2 > 120] = 0.0
series = os.path.join(work, "series.nii.gz")
nibabel.save(nibabel.Nifti1Image(vol, affine), series)
static = os.path.join(work, "static.nii.gz")
nibabel.save(nibabel.Nifti1Image(vol[..., 0], affine), static)
nan = vol[..., 0].copy()
nan[3, 3, 3] = np.nan
static_nan = os.path.join(work, "static_nan.nii.gz")
nibabel.save(nibabel.Nifti1Image(nan, affine), static_nan)
cases = {
    "seed outside the image": ["--static", static, "--seed", "0,0,40"],
    "seed in the air": ["--static", static, "--seed", "16,16,0"],
    "4D static image": ["--static", series, "--seed", "0,0,0"],
    "NaN in the static image": ["--static", static_nan, "--seed", "0,0,0"],
    "bad seed text": ["--static", static, "--seed", "0,0"],
    "static without seed": ["--static", static],
    "static with cylinder": ["--static", static, "--seed", "0,0,0", "--cylinder", "0,0,-6,0,0,6,6"],
}
failures = []
# Good input first: the same files do segment (so the cases below fail for their reason).
good = os.path.join(work, "out_good")
ok = run([tool, "--series", series, "--static", static, "--seed", "0,0,0", "--out", good, "--quiet"],
         capture_output=True, text=True)
if ok.returncode != 0 or not os.path.exists(os.path.join(good, "static_mesh.vtp")):
    failures.append(f"good input: exit {ok.returncode}: {ok.stderr.strip()}")
failures += refusal_failures(tool, {name: ["--series", series, *args] for name, args in cases.items()},
                             work)
for f in failures:
    print("FAIL:", f, file=sys.stderr)
sys.exit(1 if failures else 0)
