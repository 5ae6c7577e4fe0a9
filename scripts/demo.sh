#!/usr/bin/env bash
# The main job, end to end on data the project generates: a synthetic cine MR phantom of a
# silicone tube with known stiffness → registration-based segmentation into one surface per
# frame → ROUKF estimation of the stiffness of each wall region, compared with the truth
# (and with the phantom's simulated pressure-volume test, the seed's reference method).
#   scripts/demo.sh [OUT_DIR]        (default: out/demo; replaced if it exists)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
"$root/scripts/setup.sh"
bin=${ARTERIA_BUILD_DIR:-$root/build}/bin
out=${1:-$root/out/demo}
py=/usr/bin/python3
rm -rf "$out"
mkdir -p "$out"

echo "== 1/4 phantom: synthetic cine MR with ground truth"
"$bin/arteria-phantom" --out "$out/phantom"

echo "== 2/4 pressure-volume reference test (seed eq. 9)"
read -r pv_length pv_h pv_nu < <($py -c "import json,sys; p=json.load(open(sys.argv[1]))['pv_test']; print(p['length_mm'], p['thickness_mm'], p['poisson'])" "$out/phantom/truth.json")
"$bin/arteria-pvtest" --data "$out/phantom/pv_test.csv" --length "$pv_length" --thickness "$pv_h" \
  --poisson "$pv_nu" --out "$out/pvtest"

echo "== 3/4 segmentation: template cylinder registered through every frame"
"$bin/arteria-segment" --series "$out/phantom/cine.nii.gz" --cylinder 0,0,-42,0,0,42,9.25 \
  --out "$out/segment"

echo "== 4/4 estimation: ROUKF over the wall model, one region file from the phantom's regions"
# Wall regions as the phantom defines them (axial extents along its straight axis).
$py "$root/scripts/phantom_regions.py" regions "$out/phantom/truth.json" "$out/segment/surfaces.h5" \
  "$out/regions.csv"
"$bin/arteria-estimate" --surfaces "$out/segment/surfaces.h5" --pressure "$out/phantom/pressure.csv" \
  --region-file "$out/regions.csv" --model wall --out "$out/estimate"

echo
$py "$root/scripts/phantom_regions.py" compare "$out/phantom/truth.json" "$out/estimate/summary.json" \
  --pv-summary "$out/pvtest/summary.json"
echo
echo "plots: $out/estimate/estimation.png (E per region against time)"
echo "       $out/segment/overlay/*.png (surfaces on the images, every frame)"
echo "       $out/pvtest/pv_fit.png, $out/pvtest/pv_modulus.png (pressure-volume reference)"
