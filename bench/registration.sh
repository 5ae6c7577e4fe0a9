#!/usr/bin/env bash
# Registration accuracy and speed: arteria-register against elastix 5.0.1 (B-spline +
# bending energy, SSD and MI), plastimatch (B-spline MSE) and dipy SyN (local CC) on the
# same synthetic pairs (blobs + vessel, known smooth field up to ~5 mm, Rician noise), 64³
# and 128³, with and without a ±30% smooth multiplicative bias. One table: endpoint error at
# object voxels (mm), Dice of the warped label, % det J ≤ 0, wall time, peak memory.
#
# usage: bench/registration.sh BUILD_DIR [WORK_DIR] [SIZES] [PEERS]
#   SIZES default "64 128"; PEERS default "elastix-ssd elastix-mi plastimatch dipy"; also
#   arteria-offset (arteria-register --intensity-model offset)
# The machine may be shared: times are wall clock of one run each, measured in the same
# session, so compare ratios rather than absolute seconds.
set -euo pipefail
build=${1:?usage: registration.sh BUILD_DIR [WORK_DIR] [SIZES] [PEERS]}
work=${2:-/tmp/arteria-bench-registration}
sizes=${3:-"64 128"}
peers=${4:-"elastix-ssd elastix-mi plastimatch dipy"}
here=$(cd "$(dirname "$0")" && pwd)
py=/usr/bin/python3
reg=$build/bin/arteria-register
mkdir -p "$work"

# /usr/bin/time -v of a command: prints "wall-seconds MiB user-seconds".
timed() {
  local log=$1
  shift
  /usr/bin/time -v "$@" >"$log" 2>&1 || { echo "failed: $* (see $log)" >&2; return 1; }
  awk '/Elapsed \(wall clock\)/ {n=split($NF, t, ":"); s = (n == 3) ? t[1]*3600 + t[2]*60 + t[3] : t[1]*60 + t[2]}
       /Maximum resident set size/ {m = $NF / 1024}
       /User time \(seconds\)/ {u = $NF}
       END {printf "%.2f %.0f %.2f\n", s, m, u}' "$log"
}

elastix_params() {  # $1 metric, $2 file
  cat >"$2" <<EOF
(FixedInternalImagePixelType "float")
(MovingInternalImagePixelType "float")
(Registration "MultiMetricMultiResolutionRegistration")
(Metric "$1" "TransformBendingEnergyPenalty")
(Metric0Weight 1.0)
(Metric1Weight 0.05)
(Transform "BSplineTransform")
(FinalGridSpacingInVoxels 6.0)
(NumberOfResolutions 3)
(Optimizer "AdaptiveStochasticGradientDescent")
(MaximumNumberOfIterations 300)
(ImageSampler "RandomCoordinate")
(NumberOfSpatialSamples 4000)
(NewSamplesEveryIteration "true")
(Interpolator "BSplineInterpolator")
(ResampleInterpolator "FinalBSplineInterpolator")
(Resampler "DefaultResampler")
(FixedImagePyramid "FixedSmoothingImagePyramid")
(MovingImagePyramid "MovingSmoothingImagePyramid")
(NumberOfHistogramBins 32)
(WriteResultImage "false")
(ResultImageFormat "nii")
(AutomaticTransformInitialization "false")
EOF
}

row() {  # name size bias seconds mib metrics-json user-seconds
  $py -c "import json,sys; m=json.loads(sys.argv[6]); print(f'| {sys.argv[1]:<14} | {sys.argv[2]:>4}³ | {sys.argv[3]:>4} | {m[\"mean\"]:.3f} | {m[\"p95\"]:.3f} | {m[\"max\"]:.3f} | {m[\"dice\"]:.4f} | {m[\"folded_pct\"]:.3f} | {float(sys.argv[4]):7.2f} | {float(sys.argv[7]):7.2f} | {float(sys.argv[5]):6.0f} |')" "$@"
}

echo "| method         | size | bias | EPE mean mm | p95 | max | Dice | % detJ<=0 | wall s | user s | peak MiB |"
echo "|---|---|---|---|---|---|---|---|---|---|---|"
for n in $sizes; do
  for bias in 0 0.3; do
    d=$work/pair_${n}_${bias}
    mkdir -p "$d"
    [ -f "$d/truth.npy" ] || $py "$here/registration_bench.py" make "$n" "$bias" "$d"
    rm -rf "$d/arteria"
    read -r s m u < <(timed "$d/arteria.log" "$reg" --ref "$d/ref.nii.gz" --flo "$d/flo.nii.gz" --out "$d/arteria" --quiet)
    row arteria "$n" "$bias" "$s" "$m" "$($py "$here/registration_bench.py" eval "$d" "$d/arteria/displacement.nii.gz")" "$u"
    for peer in $peers; do
      out=$d/$peer
      rm -rf "$out" && mkdir -p "$out"
      case $peer in
        none) continue ;;
        arteria-offset)  # the additive intensity offset instead of the default gain
          read -r s m u < <(timed "$out/run.log" "$reg" --ref "$d/ref.nii.gz" --flo "$d/flo.nii.gz" --out "$out/run" --quiet --intensity-model offset) || continue
          field=$out/run/displacement.nii.gz
          ;;
        elastix-ssd | elastix-mi)
          metric=AdvancedMeanSquares
          [ $peer = elastix-mi ] && metric=AdvancedMattesMutualInformation
          elastix_params $metric "$out/params.txt"
          read -r s m u < <(timed "$out/run.log" elastix -f "$d/ref.nii.gz" -m "$d/flo.nii.gz" -p "$out/params.txt" -out "$out" -threads 2) || continue
          transformix -def all -tp "$out/TransformParameters.0.txt" -out "$out" >"$out/transformix.log" 2>&1
          field=$out/deformationField.nii
          ;;
        plastimatch)
          cat >"$out/cmd.txt" <<EOF
[GLOBAL]
fixed=$d/ref.nii.gz
moving=$d/flo.nii.gz
vf_out=$out/vf.mha
[STAGE]
xform=bspline
impl=plastimatch
metric=mse
max_its=50
grid_spac=24 24 24
res=4 4 4
[STAGE]
max_its=50
grid_spac=12 12 12
res=2 2 2
[STAGE]
max_its=50
grid_spac=6 6 6
res=1 1 1
EOF
          read -r s m u < <(timed "$out/run.log" plastimatch register "$out/cmd.txt") || continue
          field=$out/vf.mha
          ;;
        dipy)
          read -r s m u < <(timed "$out/run.log" $py "$here/registration_bench.py" dipy "$d" "$out") || continue
          field=$out/field.npy
          ;;
      esac
      row "$peer" "$n" "$bias" "$s" "$m" "$($py "$here/registration_bench.py" eval "$d" "$field")" "$u"
    done
  done
done
