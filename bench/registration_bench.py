"""Helpers of bench/registration.sh (run with /usr/bin/python3).

  make N BIAS DIR        synthetic pair: F = blobs+tube (x bias), R(x) = F-object(x + u(x)),
                         Rician noise; writes ref/flo/label NIfTI and the truth field (npy)
  dipy DIR OUT           dipy SyN with local CC; writes OUT/field.npy (LPS mm on R's grid)
  eval DIR FIELD         FIELD: ITK vector NIfTI (LPS) or .npy; prints one JSON line:
                         EPE mean/p95/max at object voxels, Dice of the warped label, %detJ<=0
"""
import json
import sys

import nibabel as nib
import numpy as np
from scipy import ndimage

LPS = np.diag([-1.0, -1.0, 1.0])


def grid(n):
    aff = np.eye(4)
    aff[:3, :3] = LPS  # 1 mm voxels whose index axes are the LPS axes
    aff[:3, 3] = LPS @ np.full(3, -(n - 1) / 2.0)  # centred on LPS (0, 0, 0)
    idx = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).astype(float)
    p = (idx @ aff[:3, :3].T + aff[:3, 3]) @ LPS.T
    return aff, p


def obj(p, size):
    r = 0.36 * size
    step = lambda s: 0.5 * (1 + np.tanh(s / 1.0))
    v = 0.3 * step(r - np.linalg.norm(p, axis=-1))
    for c, rr, a in [((0.35, 0.1, 0.0), 0.22, 0.7), ((-0.3, 0.25, 0.2), 0.18, 0.5),
                     ((0.0, -0.35, -0.15), 0.25, 0.6), ((-0.1, -0.05, 0.4), 0.15, 0.4)]:
        q = (p - np.array(c) * r) / np.array([1.0, 0.8, 1.2])
        v = v + a * step(rr * r - np.linalg.norm(q, axis=-1))
    # a tube (vessel) through the middle: lumen and a brighter wall
    rad = np.hypot(p[..., 0] + 0.1 * r, p[..., 1] - 0.05 * r)
    v = v + 0.3 * step(0.12 * r + 1.5 - rad) + 0.2 * step(0.12 * r - rad)
    return v


def field(p, size, amp=4.0):
    q = p * (np.pi / size)
    return amp * np.stack([np.sin(q[..., 0] + 0.3) * np.cos(q[..., 1]) * np.cos(0.5 * q[..., 2]),
                           0.8 * np.cos(q[..., 0] - 0.2) * np.sin(q[..., 1] + 0.4) * np.cos(0.7 * q[..., 2]),
                           0.6 * np.cos(0.6 * q[..., 0]) * np.cos(q[..., 1]) * np.sin(q[..., 2] + 0.2)], -1)


def make(n, bias, out):
    n = int(n)
    bias = float(bias)
    aff, p = grid(n)
    u = field(p, n)
    ref = obj(p + u, n)
    b = 1 + bias * np.sin(2.2 * p[..., 0] / (0.6 * n) + 0.5) * np.cos(1.7 * p[..., 1] / (0.6 * n) - 0.3) * \
        np.cos(1.3 * p[..., 2] / (0.6 * n) + 0.2)
    flo = obj(p, n) * b
    rng = np.random.default_rng(n)
    noise = lambda x: np.sqrt((x + rng.normal(0, 0.01, x.shape)) ** 2 + rng.normal(0, 0.01, x.shape) ** 2)
    nib.save(nib.Nifti1Image(noise(ref).astype(np.float32), aff), f"{out}/ref.nii.gz")
    nib.save(nib.Nifti1Image(noise(flo).astype(np.float32), aff), f"{out}/flo.nii.gz")
    nib.save(nib.Nifti1Image((obj(p, n) > 0.45).astype(np.float32), aff), f"{out}/flo_label.nii.gz")
    np.save(f"{out}/truth.npy", u)
    np.save(f"{out}/ref_label.npy", ref > 0.45)
    np.save(f"{out}/object.npy", ref > 0.2)


def run_dipy(d, out):
    from dipy.align.imwarp import SymmetricDiffeomorphicRegistration
    from dipy.align.metrics import CCMetric
    r, f = nib.load(f"{d}/ref.nii.gz"), nib.load(f"{d}/flo.nii.gz")
    sdr = SymmetricDiffeomorphicRegistration(CCMetric(3), [100, 50, 25])
    m = sdr.optimize(np.asarray(r.dataobj, float), np.asarray(f.dataobj, float), r.affine, f.affine)
    # The map's displacement, convention-free: warp the moving grid's world coordinates.
    n = f.shape
    idx = np.stack(np.meshgrid(*[np.arange(k) for k in n], indexing="ij"), -1).astype(float)
    world = (idx @ f.affine[:3, :3].T + f.affine[:3, 3]) @ LPS.T
    mapped = np.stack([m.transform(world[..., c], interpolation="linear") for c in range(3)], -1)
    ridx = np.stack(np.meshgrid(*[np.arange(k) for k in r.shape], indexing="ij"), -1).astype(float)
    rw = (ridx @ r.affine[:3, :3].T + r.affine[:3, 3]) @ LPS.T
    np.save(f"{out}/field.npy", mapped - rw)


def load_field(path):
    if path.endswith(".npy"):
        return np.load(path)
    if path.endswith(".mha"):
        return read_mha_vector(path)
    data = np.asarray(nib.load(path).dataobj, dtype=np.float64)
    return data.reshape(data.shape[:3] + (3,))


def read_mha_vector(path):
    raw = open(path, "rb").read()
    head_end = raw.index(b"ElementDataFile = LOCAL\n") + len(b"ElementDataFile = LOCAL\n")
    header = dict(l.split(" = ", 1) for l in raw[:head_end].decode().splitlines() if " = " in l)
    dims = [int(x) for x in header["DimSize"].split()]
    dtype = {"MET_FLOAT": np.float32, "MET_DOUBLE": np.float64}[header["ElementType"]]
    data = np.frombuffer(raw[head_end:], dtype=dtype).reshape(dims[::-1] + [3])
    return data.transpose(2, 1, 0, 3).astype(np.float64)


def evaluate(d, fpath):
    u = np.load(f"{d}/truth.npy")
    objm = np.load(f"{d}/object.npy")
    est = load_field(fpath)
    e = np.linalg.norm(est[objm] - u[objm], axis=-1)
    # Dice: F's label pulled back through the estimate (voxel axes = LPS axes here).
    lab = np.asarray(nib.load(f"{d}/flo_label.nii.gz").dataobj, float)
    n = lab.shape
    idx = np.stack(np.meshgrid(*[np.arange(k) for k in n], indexing="ij"), 0).astype(float)
    coords = idx + est.transpose(3, 0, 1, 2)
    warped = ndimage.map_coordinates(lab, coords, order=1, mode="constant") > 0.5
    ref_label = np.load(f"{d}/ref_label.npy")
    dice = 2 * (warped & ref_label).sum() / (warped.sum() + ref_label.sum())
    g = [np.gradient(est[..., c], axis=a) for c in range(3) for a in range(3)]
    jac = np.stack(g, -1).reshape(n + (3, 3)) + np.eye(3)
    det = np.linalg.det(jac)
    print(json.dumps({"mean": float(e.mean()), "p95": float(np.percentile(e, 95)), "max": float(e.max()),
                      "dice": float(dice), "folded_pct": float(100 * (det <= 0).mean())}))


if __name__ == "__main__":
    cmd = sys.argv[1]
    if cmd == "make":
        make(*sys.argv[2:5])
    elif cmd == "dipy":
        run_dipy(*sys.argv[2:4])
    elif cmd == "eval":
        evaluate(*sys.argv[2:4])
