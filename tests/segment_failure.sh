#!/bin/bash
# A registration that loses the overlap ends arteria-segment with exit code 1 and one line
# saying so, and no surfaces (nothing that looks like a result). The case: the default
# phantom with the intensity dimension off, where the template registration's first
# Gauss-Newton step slides the template ~150 mm along the tube (docs/segmentation.md).
#   segment_failure.sh BIN_DIR WORK_DIR
set -uo pipefail
bin=$1 work=$2
rm -rf "$work" && mkdir -p "$work"
"$bin/arteria-phantom" --out "$work/phantom" --quiet || exit 1
"$bin/arteria-segment" --series "$work/phantom/cine.nii.gz" --cylinder 0,0,-42,0,0,42,9.25 \
  --out "$work/seg" --quiet --no-intensity 2> "$work/stderr.txt"
rc=$?
fail() { echo "FAIL: $*"; cat "$work/stderr.txt"; exit 1; }
[ "$rc" -eq 1 ] || fail "exit code $rc, expected 1"
[ "$(grep -c . "$work/stderr.txt")" -eq 1 ] || fail "expected one line on stderr"
grep -q "failed: template registration: lost the overlap" "$work/stderr.txt" || fail "the line does not say the registration failed"
[ ! -e "$work/seg/surfaces.h5" ] || fail "surfaces.h5 written"
ls "$work/seg" | grep -q -E '\.(vtp|h5|xdmf)$' && fail "surfaces written"
echo "ok: $(cat "$work/stderr.txt")"
