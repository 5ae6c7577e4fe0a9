#!/bin/bash
# End-to-end: arteria-phantom makes a cine series with ground truth, arteria-segment
# segments it, tests/segment_accuracy.py scores it against the truth.
#   segment_e2e.sh BIN_DIR PYTHON SOURCE_DIR WORK_DIR PRESET PHANTOM_CONFIG_JSON CYLINDER \
#                  [SEGMENT_ARGS...] [-- ORACLE_ARGS...]
set -euo pipefail
bin=$1 python=$2 src=$3 work=$4 preset=$5 config=$6 cylinder=$7
shift 7
segment_args=()
while [ $# -gt 0 ] && [ "$1" != "--" ]; do segment_args+=("$1"); shift; done
[ "${1:-}" = "--" ] && shift
rm -rf "$work"
mkdir -p "$work"
echo "$config" > "$work/phantom.json"
"$bin/arteria-phantom" --out "$work/phantom" --preset "$preset" \
  --config "$work/phantom.json" --quiet
"$bin/arteria-segment" --series "$work/phantom/cine.nii.gz" --cylinder "$cylinder" \
  --out "$work/seg" --quiet "${segment_args[@]}"
"$python" "$src/tests/segment_accuracy.py" --phantom "$work/phantom" --seg "$work/seg" "$@"
