#!/usr/bin/python3
"""Scores arteria-segment's surfaces against arteria-phantom's ground truth.

Independent of the C++ code: reads the files with h5py, json, nibabel and ElementTree only.
For every segmented vertex: its arc length s along the truth centreline (ring centres of
truth_surfaces.h5) and its distance r to that centreline; the truth radius r_true(s, t) is
interpolated linearly between the truth rings of the same frame. Prints the figures as
JSON and fails (exit 1) when a bound given on the command line is not met.
"""
import argparse
import json
import os
import sys

import h5py
from xml.etree import ElementTree
import nibabel
import numpy as np


def truth_rings(phantom_dir):
    truth = json.load(open(os.path.join(phantom_dir, "truth.json")))
    with h5py.File(os.path.join(phantom_dir, "truth_surfaces.h5"), "r") as f:
        points = f["points"][...]
        time = f["time"][...]
    around = truth["surfaces"]["nodes_around"]
    ring_s = np.asarray(truth["surfaces"]["ring_s_mm"])
    frames = points.shape[0]
    rings = points.reshape(frames, len(ring_s), around, 3)
    centres = rings.mean(axis=2)  # nodes evenly spaced in angle: the centreline point
    radii = np.linalg.norm(rings - centres[:, :, None, :], axis=3).mean(axis=2)
    return truth, ring_s, centres, radii, time


def slice_ring(truth, ring_s, centres, radii, k):
    """The truth rings that slice k of the series holds (within half its thickness of the
    ring nearest the slice's centre): (index of that ring, mask of the rings, their mean
    radius per frame)."""
    image = truth["image"]
    centre = (np.asarray(image["origin_lps_mm"])
              + np.asarray(image["direction_columns"]).T[:, 2] * image["spacing_mm"][2] * k)
    nearest = int(np.argmin(np.linalg.norm(centres[0] - centre, axis=1)))
    inside = np.abs(ring_s - ring_s[nearest]) <= 0.5 * image["slice_thickness_mm"]
    return nearest, inside, radii[:, inside].mean(axis=1)


def tube_coordinates(points, centre_line, ring_s):
    """Arc length and distance of each point to the polyline through centre_line."""
    a, b = centre_line[:-1], centre_line[1:]
    seg = b - a
    seg_len2 = (seg ** 2).sum(axis=1)
    rel = points[:, None, :] - a[None, :, :]
    u = np.clip((rel * seg[None]).sum(axis=2) / seg_len2[None], 0.0, 1.0)
    foot = a[None] + u[..., None] * seg[None]
    dist = np.linalg.norm(points[:, None, :] - foot, axis=2)
    best = dist.argmin(axis=1)
    idx = np.arange(len(points))
    s = ring_s[best] + u[idx, best] * (ring_s[best + 1] - ring_s[best])
    # Outside the modelled length the tube continues straight: extend the end segments.
    for end, k in ((0, 0), (-1, -2)):
        t = seg[k] / np.sqrt(seg_len2[k])
        along = ((points - centre_line[end]) @ t)
        mask = (along < 0) if end == 0 else (along > 0)
        mask &= best == (0 if end == 0 else len(seg) - 1)
        if mask.any():
            s[mask] = ring_s[end] + along[mask]
            off = points[mask] - centre_line[end] - along[mask, None] * t
            dist[idx[mask], best[mask]] = np.linalg.norm(off, axis=1)
    return s, dist[idx, best]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--phantom", required=True)
    ap.add_argument("--seg", required=True)
    ap.add_argument("--max-mean-error", type=float)
    ap.add_argument("--max-amplitude-error", type=float, help="relative, per region")
    ap.add_argument("--max-strapped-amplitude-error", type=float,
                    help="relative, for the strapped regions instead of --max-amplitude-error")
    ap.add_argument("--max-in-slice-amplitude-error", type=float,
                    help="relative, per region, over the vertices within the slices (with --in-slices)")
    ap.add_argument("--max-frame-ratio", type=float, help="worst frame mean / overall mean")
    ap.add_argument("--in-slices", action="store_true",
                    help="also score only vertices within half a slice thickness of a slice centre")
    args = ap.parse_args()

    truth, ring_s, centres, radii, truth_time = truth_rings(args.phantom)
    with h5py.File(os.path.join(args.seg, "surfaces.h5"), "r") as f:
        points = f["points"][...]
        triangles = f["triangles"][...]
        time = f["time"][...]
    problems = []
    frames, nodes = points.shape[:2]
    if frames != len(truth_time) or not np.allclose(time, truth_time, atol=1e-6):
        problems.append(f"surface times {time[:3]}... differ from the cine's {truth_time[:3]}...")
    if triangles.min() < 0 or triangles.max() >= nodes:
        problems.append("triangle indices out of range")
    if not os.path.exists(os.path.join(args.seg, "surfaces.xdmf")):
        problems.append("surfaces.xdmf missing")
    # One .vtp per frame with the same node and triangle counts (meshio 1.x here reads no
    # PolyData, so the VTK XML header is checked with ElementTree).
    for f_index in range(frames):
        piece = ElementTree.parse(os.path.join(args.seg, f"surface_{f_index:03d}.vtp")).find(".//Piece")
        if int(piece.get("NumberOfPoints")) != nodes or int(piece.get("NumberOfPolys")) != len(triangles):
            problems.append(f"surface_{f_index:03d}.vtp does not match surfaces.h5")
    # The reference image lies on the cine's grid (nibabel: RAS affines compared as stored).
    cine = nibabel.load(os.path.join(args.phantom, "cine.nii.gz"))
    ref = nibabel.load(os.path.join(args.seg, "reference.nii.gz"))
    if ref.shape[:3] != cine.shape[:3] or not np.allclose(ref.affine, cine.affine, atol=1e-4):
        problems.append("reference.nii.gz is not on the cine's grid")
    overlays = os.listdir(os.path.join(args.seg, "overlay"))
    if len([o for o in overlays if o.endswith(".png")]) < frames:
        problems.append(f"only {len(overlays)} overlay PNGs for {frames} frames")
    # The temporal rank step's report: each kept mode's smoothed degrees of freedom lie
    # between a line's 2 and the frame count (or none, with the smoothing off).
    rank = json.load(open(os.path.join(args.seg, "summary.json"))).get("temporal_rank", {})
    dof = rank.get("mode_dof", [])
    if rank.get("applied") and dof and (len(dof) != rank["rank"] or not all(2 - 1e-6 <= d <= frames + 1e-6 for d in dof)):
        problems.append(f"temporal_rank.mode_dof {dof} does not fit rank {rank['rank']} of {frames} frames")
    if json.load(open(os.path.join(args.seg, "config.json"))).get("temporal_smoothing") is False and dof:
        problems.append("temporal smoothing is off in config.json but summary.json reports smoothed modes")

    errors = np.zeros((frames, nodes))
    s_all = np.zeros((frames, nodes))
    r_all = np.zeros((frames, nodes))
    r_true = np.zeros((frames, nodes))
    for f_index in range(frames):
        s, r = tube_coordinates(points[f_index], centres[f_index], ring_s)
        rt = np.interp(s, ring_s, radii[f_index])
        s_all[f_index], r_all[f_index], r_true[f_index] = s, r, rt
        errors[f_index] = np.abs(r - rt)
    mean_error = float(errors.mean())
    frame_means = errors.mean(axis=1)
    signed_bias = float((r_all - r_true).mean())

    # Pulsation amplitude per region, over the vertices in the region's core (where E is
    # the region's own), truth sampled at the same vertices.
    s_ref = s_all.mean(axis=0)

    def amplitudes(select):
        """Per region with vertices in its core among `select`: the region, its vertex count,
        and the segmented and true mean radius over those vertices, frame by frame."""
        out = []
        for reg in truth["regions"]:
            mask = (s_ref >= reg["core_start_mm"]) & (s_ref <= reg["core_end_mm"]) & select
            if mask.sum() == 0:
                continue
            out.append((reg, int(mask.sum()), r_all[:, mask].mean(axis=1),
                        r_true[:, mask].mean(axis=1)))
        return out

    def frame_statistics(seg, true):
        """How the region's per-frame error splits: the least-squares slope of the error on
        the true radius (a gain: +0.05 = the pulsation read 5% large) and the sd of what is
        left (frame-to-frame scatter, mm). max - min over the frames turns scatter into an
        amplitude error too, the larger the more frames."""
        dt, e = true - true.mean(), (seg - true) - (seg - true).mean()
        gain = float((e * dt).sum() / (dt * dt).sum()) if (dt * dt).sum() > 0 else 0.0
        return {"gain": gain, "frame_scatter_mm": float((e - gain * dt).std())}

    regions = [{"index": reg["index"], "strapped": bool(reg["strapped"]), "vertices": n,
                "amplitude_mm": float(np.ptp(seg)), "truth_amplitude_mm": float(np.ptp(true)),
                "relative_error": float(abs(np.ptp(seg) - np.ptp(true)) / np.ptp(true)),
                **frame_statistics(seg, true)}
               for reg, n, seg, true in amplitudes(np.ones(nodes, bool))]
    report = {"frames": frames, "nodes": nodes, "mean_abs_radial_error_mm": mean_error,
              "mean_signed_radial_error_mm": signed_bias,
              "p95_abs_radial_error_mm": float(np.percentile(errors, 95)),
              "worst_frame_mean_mm": float(frame_means.max()),
              "worst_frame_ratio": float(frame_means.max() / mean_error) if mean_error > 0 else 0.0,
              "frame_means_mm": [round(float(x), 4) for x in frame_means],
              "regions": regions}
    if args.in_slices:
        img = truth["image"]
        origin, direction = np.asarray(img["origin_lps_mm"]), np.asarray(img["direction_columns"]).T
        dk = direction[:, 2]
        k = ((points.reshape(-1, 3) - origin) @ dk) / img["spacing_mm"][2]
        near = np.abs(k - np.round(k)) * img["spacing_mm"][2] <= 0.5 * img["slice_thickness_mm"]
        report["in_slice_vertices"] = int(near.sum())
        report["in_slice_mean_abs_radial_error_mm"] = float(errors.reshape(-1)[near].mean())
        # Pulsation amplitude per region over the vertices within a slice in every frame
        # (what the images see; the rest follow by interpolation between the slices).
        seen = near.reshape(frames, nodes).all(axis=0)
        report["in_slice_regions"] = [
            {"index": reg["index"], "vertices": n,
             "relative_error": float((np.ptp(seg) - np.ptp(true)) / np.ptp(true)),
             **frame_statistics(seg, true)}
            for reg, n, seg, true in amplitudes(seen)]
        # Per slice, its ring (the vertices within it in every frame): how its mean radius
        # errs from frame to frame (against tests/slice_information.py's bound).
        slice_of = np.round(k.reshape(frames, nodes)[0]).astype(int)
        report["slices"] = []
        for index in np.unique(slice_of[seen]):
            ring = seen & (slice_of == index)
            seg, true = r_all[:, ring].mean(axis=1), r_true[:, ring].mean(axis=1)
            report["slices"].append({"slice": int(index), "vertices": int(ring.sum()),
                                     "s_mm": round(float(s_ref[ring].mean()), 2),
                                     **frame_statistics(seg, true)})
    print(json.dumps(report, indent=1))

    if args.max_mean_error is not None and mean_error > args.max_mean_error:
        problems.append(f"mean |r - r_true| {mean_error:.4f} mm > {args.max_mean_error} mm")
    if args.max_frame_ratio is not None and frame_means.max() > args.max_frame_ratio * mean_error:
        problems.append(f"worst frame {frame_means.max():.4f} mm > {args.max_frame_ratio} x mean")
    if args.max_amplitude_error is not None:
        for reg in regions:
            bound = args.max_amplitude_error
            if reg["strapped"] and args.max_strapped_amplitude_error is not None:
                bound = args.max_strapped_amplitude_error
            if reg["relative_error"] > bound:
                problems.append(f"region {reg['index']}: amplitude {reg['amplitude_mm']:.4f} mm vs "
                                f"truth {reg['truth_amplitude_mm']:.4f} mm")
    if args.max_in_slice_amplitude_error is not None:
        if not args.in_slices or not report["in_slice_regions"]:
            problems.append("--max-in-slice-amplitude-error needs --in-slices and vertices within the slices")
        for reg in report.get("in_slice_regions", []):
            if abs(reg["relative_error"]) > args.max_in_slice_amplitude_error:
                problems.append(f"region {reg['index']}: in-slice amplitude off by {100 * reg['relative_error']:+.1f}%")
    if not regions:
        problems.append("no region has segmented vertices")
    for p in problems:
        print("FAIL:", p, file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
