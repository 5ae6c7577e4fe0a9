#!/bin/bash
# Images to stiffness, the product end to end (issue 7's "end to end from images"): the
# default phantom -> arteria-segment -> arteria-estimate with the wall model, E per region
# against the phantom's truth.
#   pipeline_e2e.sh BIN_DIR PYTHON SOURCE_DIR WORK_DIR MAX_RELATIVE_ERROR
set -euo pipefail
bin=$1 python=$2 src=$3 work=$4 max_error=$5
rm -rf "$work"
mkdir -p "$work"
"$bin/arteria-phantom" --out "$work/phantom" --quiet
"$bin/arteria-segment" --series "$work/phantom/cine.nii.gz" --cylinder 0,0,-42,0,0,42,9.25 \
  --out "$work/segment" --quiet
"$python" "$src/scripts/phantom_regions.py" regions "$work/phantom/truth.json" \
  "$work/segment/surfaces.h5" "$work/regions.csv"
"$bin/arteria-estimate" --surfaces "$work/segment/surfaces.h5" --pressure "$work/phantom/pressure.csv" \
  --region-file "$work/regions.csv" --model wall --out "$work/estimate" --quiet
"$python" "$src/scripts/phantom_regions.py" compare "$work/phantom/truth.json" \
  "$work/estimate/summary.json" --max-error "$max_error"
