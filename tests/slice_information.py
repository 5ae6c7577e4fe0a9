#!/usr/bin/env python3
"""How precisely one frame of a phantom series can place each slice's vessel ring: the
Cramer-Rao bound on the ring's mean radius from the image alone.

For a uniform change R of the ring's radius the Fisher information of one slice is
J = sum over its pixels of (dI/dR)^2 / sigma^2, and no unbiased estimator of R from that
frame has an sd below sigma / sqrt(sum (dI/dR)^2). dI/dR is taken from consecutive frames of
a noise-free phantom (frames whose ring radius changed by at least 0.03 mm; the median over
them), so the phantom must be rendered without noise, flow modulation or bias field (else
the frame difference holds intensity changes too), e.g.

  arteria-phantom --out P --preset seed --config C
  C: {"image": {"frames": 20, "frame_interval_s": 0.04, "snr": 0, "flow_contrast": 0,
                "bias_amplitude": 0}}
  tests/slice_information.py --phantom P --snr 20

The bound assumes the tissue levels known (with them unknown it is larger), so a
segmentation's frame-to-frame scatter of a ring's radius (`frame_scatter_mm` of
segment_accuracy.py, without the temporal rank step) cannot be below it. Prints one JSON
object: per slice its arc length, region and bound (mm).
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
    ap.add_argument("--snr", type=float, default=20.0, help="lumen / noise sigma of the case to bound")
    args = ap.parse_args()

    config = json.load(open(args.phantom + "/config.json"))["phantom"]["image"]
    for key in ("snr", "flow_contrast", "bias_amplitude"):
        if config[key] != 0:
            print(f"{args.phantom}/config.json: image.{key} is {config[key]}; render the phantom with "
                  f"snr, flow_contrast and bias_amplitude 0", file=sys.stderr)
            return 2
    sigma = config["lumen"] / args.snr
    truth, ring_s, centres, radii, _ = truth_rings(args.phantom)
    frames = np.asarray(nib.load(args.phantom + "/cine.nii.gz").dataobj, dtype=float)  # i, j, k, t
    if frames.ndim != 4 or frames.shape[2] < 1:
        print(f"{args.phantom}/cine.nii.gz: expected a 4D series", file=sys.stderr)
        return 2

    slices = []
    for k in range(frames.shape[2]):
        nearest, _, radius = slice_ring(truth, ring_s, centres, radii, k)  # mean radius per frame
        s_k = float(ring_s[nearest])
        sums = [(((frames[:, :, k, f + 1] - frames[:, :, k, f]) / (radius[f + 1] - radius[f])) ** 2).sum()
                for f in range(frames.shape[3] - 1) if abs(radius[f + 1] - radius[f]) >= 0.03]
        if not sums:
            continue
        region = [r for r in truth["regions"] if r["core_start_mm"] <= s_k <= r["core_end_mm"]]
        slices.append({"slice": k, "s_mm": round(s_k, 2),
                       "region": region[0]["index"] if region else None,
                       "strapped": bool(region[0]["strapped"]) if region else None,
                       "bound_mm": float(sigma / np.sqrt(np.median(sums)))})
    print(json.dumps({"sigma": sigma, "slices": slices}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
