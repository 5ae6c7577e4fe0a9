#!/bin/bash
# Segmentation benchmark on 2 threads: wall time per frame and accuracy of arteria-segment on
#   A) a 16-frame 56x56x32 series (1.5 mm in-plane, 3 mm slices), target <= 1 s per frame;
#   B) the seed's 13-slice protocol with 60 frames 10 ms apart;
# and, on A, the peer elastix 5.0.1 (B-spline, SSD, bending energy) + transformix doing
# step 3 (reference -> every frame, mesh carried by transformix) from the same reference
# image and reference mesh. Prints one table; ratios are against the peer in this run.
#   bench/segmentation.sh BIN_DIR WORK_DIR
set -euo pipefail
bin=${1:?BIN_DIR} work=${2:?WORK_DIR}
here=$(cd "$(dirname "$0")" && pwd)
py=/usr/bin/python3
rm -rf "$work"; mkdir -p "$work"

run_case() {  # name preset config cylinder [segment args...]
  local name=$1 preset=$2 config=$3 cylinder=$4
  shift 4
  echo "$config" > "$work/$name.json"
  "$bin/arteria-phantom" --out "$work/$name/phantom" --preset "$preset" --config "$work/$name.json" --quiet
  /usr/bin/time -f "%e %M" -o "$work/$name/time.txt" \
    "$bin/arteria-segment" --series "$work/$name/phantom/cine.nii.gz" --cylinder "$cylinder" \
    --out "$work/$name/seg" --threads 2 --quiet "$@"
  "$py" "$here/../tests/segment_accuracy.py" --phantom "$work/$name/phantom" --seg "$work/$name/seg" \
    > "$work/$name/accuracy.json" || true
}

run_case A small '{"image": {"size": [56, 56, 32], "frames": 16}}' 0,0,-42,0,0,42,9.25
run_case B seed '{"image": {"frames": 60, "frame_interval_s": 0.01}}' 0,0,-110,0,0,110,9.25 \
  --grid-start 20 --grid-final 10 --template-grid-start 20 --template-grid-final 10

# Peer on A: elastix registers every frame (moving) to the reference (fixed); transformix
# carries the reference mesh nodes, which is the direction of CONVENTIONS.md.
peer=$work/A/elastix; mkdir -p "$peer"
cat > "$peer/bspline.txt" <<'P'
(FixedInternalImagePixelType "float")
(MovingInternalImagePixelType "float")
(Registration "MultiMetricMultiResolutionRegistration")
(Metric "AdvancedMeanSquares" "TransformBendingEnergyPenalty")
(Metric0Weight 1.0)
(Metric1Weight 0.01)
(Transform "BSplineTransform")
(FinalGridSpacingInVoxels 4)
(NumberOfResolutions 2)
(Optimizer "AdaptiveStochasticGradientDescent")
(MaximumNumberOfIterations 200)
(ImageSampler "RandomCoordinate")
(NumberOfSpatialSamples 4000)
(NewSamplesEveryIteration "true")
(Interpolator "BSplineInterpolator")
(ResampleInterpolator "FinalBSplineInterpolator")
(FixedImagePyramid "FixedSmoothingImagePyramid")
(MovingImagePyramid "MovingSmoothingImagePyramid")
(Resampler "DefaultResampler")
(WriteResultImage "false")
(HowToCombineTransforms "Compose")
P
"$py" - "$work/A" <<'PY'
import sys, nibabel, numpy as np
d = sys.argv[1]
nodes = np.loadtxt(f"{d}/seg/reference_nodes.csv", delimiter=",", skiprows=1)
# transformix reads "point" coordinates in physical (LPS) space, as arteria writes them.
np.savetxt(f"{d}/elastix/points.txt", nodes, header=f"point\n{len(nodes)}", comments="")
cine = nibabel.load(f"{d}/phantom/cine.nii.gz")
for f in range(cine.shape[3]):
    nibabel.save(nibabel.Nifti1Image(np.asarray(cine.dataobj[..., f], np.float32), cine.affine),
                 f"{d}/elastix/frame{f:03d}.nii.gz")
PY
frames=$(ls "$peer"/frame*.nii.gz | wc -l)
start=$(date +%s.%N)
for f in $(seq 0 $((frames - 1))); do
  ff=$(printf %03d "$f"); mkdir -p "$peer/r$ff"
  elastix -f "$work/A/seg/reference.nii.gz" -m "$peer/frame$ff.nii.gz" -p "$peer/bspline.txt" \
    -out "$peer/r$ff" -threads 2 > /dev/null
  transformix -def "$peer/points.txt" -tp "$peer/r$ff/TransformParameters.0.txt" \
    -out "$peer/r$ff" > /dev/null
done
end=$(date +%s.%N)
"$py" - "$work" "$frames" "$start" "$end" "$here/../tests" <<'PY'
import json, sys, os, re
import numpy as np
work, frames, t0, t1, tests = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]), sys.argv[5]
sys.path.insert(0, tests)
import segment_accuracy as sa
def ours(name):
    s = json.load(open(f"{work}/{name}/seg/summary.json"))
    wall, mem = open(f"{work}/{name}/time.txt").read().split()
    try:
        acc = json.load(open(f"{work}/{name}/accuracy.json"))
    except Exception:
        acc = {}
    t = s["timings_s"]
    return dict(frames=len(s["frames"]), wall=float(wall), per_frame=float(wall) / len(s["frames"]),
                step3=t["frames"] / len(s["frames"]), mem=int(mem) / 1024,
                err=acc.get("mean_abs_radial_error_mm", float("nan")))
A, B = ours("A"), ours("B")
# Peer accuracy on A: transformix output points, scored like ours.
truth, ring_s, centres, radii, _ = sa.truth_rings(f"{work}/A/phantom")
errs = []
for f in range(frames):
    txt = open(f"{work}/A/elastix/r{f:03d}/outputpoints.txt").read()
    pts = np.array([[float(v) for v in m.split()] for m in re.findall(r"OutputPoint = \[ ([^\]]*)\]", txt)])
    s, r = sa.tube_coordinates(pts, centres[f], ring_s)
    errs.append(np.abs(r - np.interp(s, ring_s, radii[f])).mean())
peer_step3 = (t1 - t0) / frames
print(f"{'case':34s} {'frames':>6s} {'s/frame':>8s} {'step3 s/frame':>13s} {'MiB':>6s} {'mean|dr| mm':>11s}")
print(f"{'A 56x56x32 arteria-segment':34s} {A['frames']:6d} {A['per_frame']:8.2f} {A['step3']:13.2f} {A['mem']:6.0f} {A['err']:11.4f}")
print(f"{'A 56x56x32 elastix step 3 (peer)':34s} {frames:6d} {'':8s} {peer_step3:13.2f} {'':6s} {float(np.mean(errs)):11.4f}")
print(f"{'B 13 slices arteria-segment':34s} {B['frames']:6d} {B['per_frame']:8.2f} {B['step3']:13.2f} {B['mem']:6.0f} {B['err']:11.4f}")
print(f"step-3 time ratio arteria/elastix on A: {A['step3'] / peer_step3:.2f}; target <= 1 s per frame on A: "
      f"{'met' if A['per_frame'] <= 1.0 else 'NOT met'} ({A['per_frame']:.2f} s)")
PY
