#!/usr/bin/python3
"""Independent checks of an arteria-phantom output directory, from the files alone
(nibabel, h5py, numpy, scipy) and the formulas written in docs/phantom.md.

  phantom_check.py truth   DIR   E per region from truth radius + pressure law (0.1 %),
                                 pressure.csv against the law, NIfTI geometry vs truth.json
  phantom_check.py image   DIR   lumen radius from the image by a sub-voxel edge fit per
                                 slice vs the truth surfaces; noise SNR and bias amplitude
  phantom_check.py rings   DIR   the same edge fit along each truth ring's plane, for bent
                                 tubes and oblique grids
  phantom_check.py pvtest  DIR PVDIR   arteria-pvtest's E at 47 mmHg vs the simulated E (2 %)

Prints the figures measured and exits 1 on failure.
"""
import csv
import json
import math
import sys

import h5py
import nibabel as nib
import numpy as np
from scipy import ndimage, optimize, special

MPA_PER_MMHG = 133.322387415e-6
failures = []


def check(ok, message):
    print(("ok   " if ok else "FAIL ") + message)
    if not ok:
        failures.append(message)


def load(d):
    with open(f"{d}/truth.json") as f:
        return json.load(f)


def pressure(o, s, t):
    """docs/phantom.md: p(s,t), s clamped to [0, L]."""
    w, L = o["waveform"], o["tube"]["length_mm"]
    s = np.clip(s, 0, L)
    f = s / L
    dia = w["diastolic_inlet_mmHg"] + f * (w["diastolic_outlet_mmHg"] - w["diastolic_inlet_mmHg"])
    sys_ = w["systolic_inlet_mmHg"] + f * (w["systolic_outlet_mmHg"] - w["systolic_inlet_mmHg"])
    tau = np.mod(t - w["onset_s"] - s / (w["wave_speed_m_per_s"] * 1000.0), w["period_s"])
    tp, T = w["time_to_peak_s"], w["period_s"]
    shape = np.where(tau < tp, 0.5 * (1 - np.cos(np.pi * tau / tp)),
                     0.5 * (1 + np.cos(np.pi * (tau - tp) / (T - tp))))
    return dia + (sys_ - dia) * shape


def reference_radius(o, truth, s):
    r0 = o["tube"]["inner_diameter_mm"] / 2
    c = o["collar"]
    d = np.clip(s, 0, o["tube"]["length_mm"]) - truth["collar_centre_mm"]
    bump = np.where(np.abs(d) < c["length_mm"] / 2, 0.5 * (1 + np.cos(2 * np.pi * d / c["length_mm"])), 0)
    return r0 * (1 - c["narrowing"] * bump)


def ring_radii(d, truth):
    with h5py.File(f"{d}/truth_surfaces.h5", "r") as f:
        pts = f["points"][...]
        times = f["time"][...]
        tri = f["triangles"][...]
    na = truth["surfaces"]["nodes_around"]
    rings = truth["surfaces"]["rings"]
    assert pts.shape[1] == na * rings, pts.shape
    pts = pts.reshape(len(times), rings, na, 3)
    centre = pts.mean(axis=2)
    radius = np.linalg.norm(pts - centre[:, :, None, :], axis=3).mean(axis=2)
    return times, np.array(truth["surfaces"]["ring_s_mm"]), centre, radius, tri


def grid_points(truth):
    g = truth["image"]
    size = g["size"]
    D = np.array(g["direction_columns"]).T
    A = D * np.array(g["spacing_mm"])
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in size], indexing="ij"), axis=-1)
    return np.array(g["origin_lps_mm"]) + idx @ A.T  # [i, j, k, 3] LPS


def check_truth(d):
    truth = load(d)
    o = truth["options"]
    times, s, centre, radius, tri = ring_radii(d, truth)
    check(np.allclose(times, truth["image"]["frame_times_s"]), "surface times equal the frame times")
    nu, h, pref = o["tube"]["poisson"], o["tube"]["wall_mm"], o["tube"]["reference_pressure_mmHg"]
    rref = reference_radius(o, truth, s)
    worst = 0.0
    for region in truth["regions"]:
        core = (s >= region["core_start_mm"]) & (s <= region["core_end_mm"])
        estimates = []
        for f, t in enumerate(times):
            p = pressure(o, s[core], t)
            keep = np.abs(p - pref) > 1.0
            R, R0 = radius[f, core][keep], rref[core][keep]
            e = (1 - nu / 2) * (p[keep] - pref) * MPA_PER_MMHG * R * R0 / (h * (R - R0))
            estimates.append(e)
        e = np.concatenate(estimates)
        rel = np.max(np.abs(e / region["E_MPa"] - 1))
        worst = max(worst, rel)
        print(f"     region {region['index']}: E = {region['E_MPa']} MPa, recovered "
              f"{e.mean():.6f} MPa from {e.size} ring samples, max rel err {rel:.2e}")
    check(worst < 1e-3, f"E per region from truth radius and pressure within 0.1 % (worst {worst:.2e})")

    # pressure.csv follows the same law at the declared probe positions.
    with open(f"{d}/pressure.csv") as f:
        rows = list(csv.reader(f))
    header = rows[0]
    probe_s = [float(c.split("@s=")[1][:-2]) for c in header[1:]]
    check(np.allclose(probe_s, [p["s_mm"] for p in truth["probes"]], atol=1e-3),
          "pressure.csv header positions match truth.json probes")
    data = np.array(rows[1:], dtype=float)
    expected = np.stack([pressure(o, np.full(len(data), ps), data[:, 0]) for ps in probe_s], axis=1)
    err = np.max(np.abs(data[:, 1:] - expected))
    check(err < 1e-6, f"pressure.csv equals the waveform law (max err {err:.1e} mmHg)")
    dia, sys_ = data[:, 1:].min(), data[:, 1:].max()
    print(f"     pressures {dia:.2f}..{sys_:.2f} mmHg over {data[-1, 0]:.3f} s")

    # NIfTI geometry: nibabel's RAS affine converted to LPS equals the truth grid.
    img = nib.load(f"{d}/cine.nii.gz")
    aff = np.diag([-1, -1, 1, 1]) @ img.affine
    g = truth["image"]
    A = np.array(g["direction_columns"]).T * np.array(g["spacing_mm"])
    check(np.allclose(aff[:3, :3], A, atol=1e-5) and np.allclose(aff[:3, 3], g["origin_lps_mm"], atol=1e-4),
          "cine.nii.gz affine (LPS) equals the truth grid")
    check(list(img.shape) == g["size"] + [len(times)], f"cine shape {img.shape}")
    zooms = img.header.get_zooms()
    dt = times[1] - times[0] if len(times) > 1 else 0
    units = img.header.get_xyzt_units()
    scale = {"sec": 1.0, "msec": 1e-3, "usec": 1e-6}.get(units[1], float("nan"))
    check(len(times) < 2 or abs(zooms[3] * scale - dt) < 1e-6,
          f"frame interval {zooms[3]} {units[1]} equals {dt} s")
    # Surfaces: outward normals (away from the ring centre).
    with h5py.File(f"{d}/truth_surfaces.h5", "r") as f:
        p0 = f["points"][0]
    n = np.cross(p0[tri[:, 1]] - p0[tri[:, 0]], p0[tri[:, 2]] - p0[tri[:, 0]])
    na = truth["surfaces"]["nodes_around"]
    ring_of = tri[:, 0] // na
    outward = np.einsum("ij,ij->i", n, p0[tri].mean(axis=1) - centre[0][ring_of])
    check(np.all(outward > 0), "truth surface normals point outwards")


def edge_fit(profile_r, profile, band, r_guess):
    """Dark band [R, R + band] between lumen and bath, blurred by a Gaussian."""
    def model(q):
        L, w, b, R, sig = q
        return (b + (L - w) * special.ndtr((R - profile_r) / sig)
                + (w - b) * special.ndtr((R + band - profile_r) / sig))
    q0 = [profile[0], profile.min(), profile[-1], r_guess, 0.6]
    res = optimize.least_squares(lambda q: model(q) - profile, q0,
                                 bounds=([-np.inf, -np.inf, -np.inf, 1, 0.05], [np.inf] * 3 + [40, 5]))
    return res.x[3]


def check_image(d):
    truth = load(d)
    o = truth["options"]
    g = truth["image"]
    img = nib.load(f"{d}/cine.nii.gz")
    data = np.asarray(img.dataobj, dtype=np.float64)
    times, s, centre, radius, _ = ring_radii(d, truth)
    D = np.array(g["direction_columns"]).T
    sp = np.array(g["spacing_mm"])
    origin = np.array(g["origin_lps_mm"])
    check(np.allclose(D, np.eye(3)) and o["tube"]["curvature_radius_mm"] == 0,
          "image check needs a straight tube on an axial, non-oblique grid")
    thickness = g["slice_thickness_mm"]
    L = o["tube"]["length_mm"]
    h = o["tube"]["wall_mm"]
    errors = []
    angles = np.linspace(0, 2 * np.pi, 72, endpoint=False)
    for k in range(g["size"][2]):
        z = origin[2] + k * sp[2]
        s_k = z + L / 2
        slab = (s >= s_k - thickness / 2) & (s <= s_k + thickness / 2)
        if not slab.any() or s_k - thickness / 2 < 0 or s_k + thickness / 2 > L:
            continue
        collar = abs(s_k - truth["collar_centre_mm"]) < o["collar"]["length_mm"] / 2 + thickness / 2
        strap = [r for r in truth["regions"] if r["strapped"]]
        layer = o["collar"]["thickness_mm"] if collar else (
            o["strap"]["thickness_mm"] if strap and s_k >= strap[0]["start_mm"] - thickness / 2 else 0)
        if collar or (layer and s_k < strap[0]["start_mm"] + thickness / 2):
            continue  # the dark band changes across the slab; the one-band model does not hold
        for f in range(len(times)):
            R_true = radius[f, slab].mean()
            c = centre[f, slab].mean(axis=0)
            r = np.arange(0.5, R_true + h + layer + 7, 0.1)
            xs = (c[0] + np.outer(np.cos(angles), r) - origin[0]) / sp[0]
            ys = (c[1] + np.outer(np.sin(angles), r) - origin[1]) / sp[1]
            prof = ndimage.map_coordinates(data[:, :, k, f], [xs.ravel(), ys.ravel()], order=1).reshape(xs.shape)
            prof = prof.mean(axis=0)
            sel = r > R_true - 6
            R_fit = edge_fit(r[sel], prof[sel], h + layer, r[np.argmin(prof)] - h / 2)
            errors.append(R_fit - R_true)
    errors = np.array(errors)
    voxel = min(sp[0], sp[1])
    print(f"     edge fit on {errors.size} slice-frames: mean {errors.mean():+.3f} mm, "
          f"rms {np.sqrt(np.mean(errors ** 2)):.3f} mm, max |err| {np.abs(errors).max():.3f} mm "
          f"(voxel {voxel} mm)")
    check(errors.size > 0 and abs(errors.mean()) < 0.1 * voxel and np.abs(errors).max() < 0.3 * voxel,
          "image lumen radius matches the truth (mean < 0.1 voxel, max < 0.3 voxel)")

    # Noise and bias, from voxel positions of the truth grid.
    P = grid_points(truth)
    rxy = np.hypot(P[..., 0], P[..., 1])
    rb = o["image"]["bath_radius_mm"]
    half_diag = 0.5 * np.hypot(sp[0], sp[1])  # slices are perpendicular to the straight axis
    air = rxy > rb + 2 * half_diag
    m = data[air]
    sigma = math.sqrt(np.mean(m ** 2) / 2)
    snr = o["image"]["lumen"] / sigma
    check(abs(snr / o["image"]["snr"] - 1) < 0.03,
          f"SNR from background {snr:.2f} (requested {o['image']['snr']}, {m.size} air samples)")
    rayleigh = np.mean(m) / sigma
    check(abs(rayleigh / math.sqrt(math.pi / 2) - 1) < 0.02,
          f"background mean/sigma {rayleigh:.4f} (Rayleigh: {math.sqrt(math.pi / 2):.4f})")
    outer_max = radius.max() + h + max(o["collar"]["thickness_mm"], o["strap"]["thickness_mm"])
    bath = (rxy > outer_max + 2 * half_diag) & (rxy < rb - 2 * half_diag)
    X = P[bath]
    Y = data[bath]  # voxels x frames
    Xc = X - np.array(g["bias"]["centre_lps_mm"])
    A = np.column_stack([np.ones(len(X)), Xc])
    coef, *_ = np.linalg.lstsq(A, Y.mean(axis=1), rcond=None)
    gradient = coef[1:] / coef[0]
    corners = grid_points(truth).reshape(-1, 3) - np.array(g["bias"]["centre_lps_mm"])
    amplitude = np.abs(corners @ gradient).max()
    direction = gradient / np.linalg.norm(gradient)
    cos = direction @ np.array(g["bias"]["direction"])
    check(abs(amplitude / o["image"]["bias_amplitude"] - 1) < 0.05 and cos > 0.99,
          f"bias amplitude {amplitude:.4f} (requested {o['image']['bias_amplitude']}), direction cosine {cos:.5f}, "
          f"bath level {coef[0]:.4f}")


def check_image_rings(d):
    """Any grid and centreline: rays in each truth ring's cross-section plane, sampled
    trilinearly in the volume through the NIfTI affine, fitted like check_image."""
    truth = load(d)
    o = truth["options"]
    img = nib.load(f"{d}/cine.nii.gz")
    data = np.asarray(img.dataobj, dtype=np.float64)
    lps_to_index = np.linalg.inv(np.diag([-1, -1, 1, 1]) @ img.affine)
    times, s, centre, radius, _ = ring_radii(d, truth)
    with h5py.File(f"{d}/truth_surfaces.h5", "r") as f:
        pts = f["points"][...]
    na = truth["surfaces"]["nodes_around"]
    pts = pts.reshape(len(times), len(s), na, 3)
    h = o["tube"]["wall_mm"]
    collar_half = o["collar"]["length_mm"] / 2
    strap = [r for r in truth["regions"] if r["strapped"]]
    sp = truth["image"]["spacing_mm"]
    margin = 0.5 * math.sqrt(sp[0] ** 2 + sp[1] ** 2 + truth["image"]["slice_thickness_mm"] ** 2)
    angles = np.linspace(0, 2 * np.pi, 72, endpoint=False)
    errors = []
    for i in range(0, len(s), 4):
        if abs(s[i] - truth["collar_centre_mm"]) < collar_half + 2 * margin:
            continue
        if s[i] < 2 * margin or s[i] > s[-1] - 2 * margin:
            continue
        if strap and abs(s[i] - strap[0]["start_mm"]) < 2 * margin:
            continue
        layer = o["strap"]["thickness_mm"] if strap and s[i] > strap[0]["start_mm"] else 0
        for f in range(len(times)):
            c = centre[f, i]
            e1 = pts[f, i, 0] - c
            e1 /= np.linalg.norm(e1)
            e2 = pts[f, i, na // 4] - c
            e2 -= e1 * (e1 @ e2)
            e2 /= np.linalg.norm(e2)
            r = np.arange(radius[f, i] - 6, radius[f, i] + h + layer + 7, 0.1)
            x = (c[None, None, :] + r[None, :, None] * (np.cos(angles)[:, None, None] * e1
                                                        + np.sin(angles)[:, None, None] * e2))
            idx = x.reshape(-1, 3) @ lps_to_index[:3, :3].T + lps_to_index[:3, 3]
            if np.any(idx < 0) or np.any(idx > np.array(data.shape[:3]) - 1):
                continue  # the ring's neighbourhood leaves the field of view
            prof = ndimage.map_coordinates(data[..., f], idx.T, order=1).reshape(len(angles), len(r)).mean(axis=0)
            errors.append(edge_fit(r, prof, h + layer, r[np.argmin(prof)] - h / 2) - radius[f, i])
    errors = np.array(errors)
    voxel = min(sp[0], sp[1])
    print(f"     ring edge fit on {errors.size} ring-frames: mean {errors.mean():+.3f} mm, "
          f"rms {np.sqrt(np.mean(errors ** 2)):.3f} mm, max |err| {np.abs(errors).max():.3f} mm (voxel {voxel} mm)")
    check(errors.size > 0 and abs(errors.mean()) < 0.1 * voxel and np.abs(errors).max() < 0.3 * voxel,
          "image lumen radius along the truth rings matches (mean < 0.1 voxel, max < 0.3 voxel)")


def check_pvtest(d, pvdir):
    truth = load(d)
    with open(f"{pvdir}/summary.json") as f:
        summary = json.load(f)
    e, e_true = summary["E_at_MPa"], truth["pv_test"]["E_MPa"]
    rel = abs(e / e_true - 1)
    check(rel < 0.02, f"arteria-pvtest E(47 mmHg) = {e:.5f} MPa vs simulated {e_true} MPa ({100 * rel:.2f} %)")
    # Independent fit of the same samples with numpy.
    with open(f"{d}/pv_test.csv") as f:
        rows = list(csv.DictReader(f))
    p = np.array([float(r["pressure_mmHg"]) for r in rows])
    v = np.array([float(r["volume_mL"]) for r in rows])
    poly = np.polynomial.Polynomial.fit(p, v, 4)
    V, dV = poly(47.0) * 1e3, poly.deriv()(47.0) * 1e3 / MPA_PER_MMHG
    L, hh, nu = truth["pv_test"]["length_mm"], truth["pv_test"]["thickness_mm"], truth["pv_test"]["poisson"]
    e_np = (2 - nu) * V ** 1.5 / (math.sqrt(math.pi * L) * dV * hh)
    check(abs(e_np / e - 1) < 1e-6, f"numpy's 4th-order fit gives the same E ({e_np:.6f} MPa)")
    check(len(rows) == 27, f"{len(rows)} pressure-volume samples")


if __name__ == "__main__":
    mode = sys.argv[1]
    if mode == "truth":
        check_truth(sys.argv[2])
    elif mode == "image":
        check_image(sys.argv[2])
    elif mode == "rings":
        check_image_rings(sys.argv[2])
    elif mode == "pvtest":
        check_pvtest(sys.argv[2], sys.argv[3])
    else:
        sys.exit(f"unknown mode {mode}")
    sys.exit(1 if failures else 0)
