#!/usr/bin/env python3
"""A reference for how precisely one slice of a phantom series places its vessel ring when
the tissue levels are unknown: a joint fit of the ring's radius R and the lumen, wall and
outer levels (L, W, B) to every pixel near the ring, frame by frame, with the exact
box-averaged forward model — the ring's centre and the wall's thickness taken from the
phantom's truth. Not a segmentation method (it is told the centre and the wall), a
yardstick: its frame-to-frame scatter of R − R_true is what an estimator that must find the
levels from the same pixels can reach, against tests/slice_information.py's bound with the
levels known.

  tests/ring_fit_reference.py --phantom P --slice k [--wall-mm 1.0]

For each frame and each trial R (0.005 mm steps within ±0.6 mm of the truth) the levels are
a linear least-squares fit; the R of least residual, refined by a parabola, is the estimate.
The pixel model is a 16 × 16 sub-sample average of the piecewise-constant cross-section
(lumen r < R, wall R ≤ r < R + h, outer beyond), in-plane only (the tube runs along the slice
normal). Prints one JSON object: mean and sd over the frames of R − R_true (mm), and its gain (slope
on R_true).
Needs nibabel, h5py, numpy (Debian's /usr/bin/python3).
"""
import argparse
import json
import sys

import nibabel as nib
import numpy as np

from segment_accuracy import slice_ring, truth_rings


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--phantom", required=True, help="arteria-phantom output directory")
    ap.add_argument("--slice", type=int, required=True, help="slice index k of the series")
    ap.add_argument("--wall-mm", type=float, default=1.0, help="dark band width h (mm): wall (+ strap)")
    args = ap.parse_args()

    truth, ring_s, centres, radii, _ = truth_rings(args.phantom)
    image = truth["image"]
    spacing = image["spacing_mm"]
    origin = np.asarray(image["origin_lps_mm"])
    axes = np.asarray(image["direction_columns"]).T
    frames = np.asarray(nib.load(args.phantom + "/cine.nii.gz").dataobj, dtype=float)  # i, j, k, t
    if frames.ndim != 4 or not 0 <= args.slice < frames.shape[2]:
        print(f"{args.phantom}/cine.nii.gz: no slice {args.slice} in a series of shape {frames.shape}",
              file=sys.stderr)
        return 2
    k = args.slice
    nearest, _, r_true = slice_ring(truth, ring_s, centres, radii, k)

    # Pixel centres relative to the ring's centre, in the slice's in-plane axes.
    i, j = np.meshgrid(np.arange(frames.shape[0]), np.arange(frames.shape[1]), indexing="ij")
    centre = centres[0][nearest]
    p = (origin + i[..., None] * spacing[0] * axes[:, 0] + j[..., None] * spacing[1] * axes[:, 1]
         + k * spacing[2] * axes[:, 2] - centre)
    x, y = p @ axes[:, 0], p @ axes[:, 1]
    near = np.abs(np.hypot(x, y) - r_true.mean()) < 5.0
    n = 16
    ox = ((np.arange(n) + 0.5) / n - 0.5) * spacing[0]
    oy = ((np.arange(n) + 0.5) / n - 0.5) * spacing[1]
    sub_r = np.hypot(x[near][:, None, None] + ox[None, :, None],
                     y[near][:, None, None] + oy[None, None, :]).reshape(near.sum(), -1)
    h = args.wall_mm

    errors = []
    for f in range(frames.shape[3]):
        values = frames[:, :, k, f][near]
        trials = np.arange(r_true[f] - 0.6, r_true[f] + 0.6 + 1e-9, 0.005)
        rss = []
        for R in trials:
            columns = np.stack([(sub_r < R).mean(1), ((sub_r >= R) & (sub_r < R + h)).mean(1),
                                (sub_r >= R + h).mean(1)], 1)
            levels, *_ = np.linalg.lstsq(columns, values, rcond=None)
            rss.append(((columns @ levels - values) ** 2).sum())
        rss = np.asarray(rss)
        b = int(np.argmin(rss))
        R = trials[b]
        if 0 < b < len(rss) - 1 and rss[b - 1] - 2 * rss[b] + rss[b + 1] > 0:
            R += 0.5 * 0.005 * (rss[b - 1] - rss[b + 1]) / (rss[b - 1] - 2 * rss[b] + rss[b + 1])
        errors.append(R - r_true[f])
    errors = np.asarray(errors)
    print(json.dumps({"slice": k, "s_mm": round(float(ring_s[nearest]), 2), "wall_mm": h,
                      "frames": int(frames.shape[3]), "pixels": int(near.sum()),
                      "error_mean_mm": float(errors.mean()), "error_sd_mm": float(errors.std()),
                      # the slope of the error on the true radius over the frames: a pulsation
                      # amplitude read from these radii is (1 + gain) times the truth's
                      "gain": float(np.polyfit(r_true, errors, 1)[0]) if np.ptp(r_true) > 0 else 0.0}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
