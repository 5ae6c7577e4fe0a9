#!/bin/bash
# tests/slice_information.py: the Cramér–Rao bound of each slice of the seed protocol's
# noise-free phantom (13 slices). Checks: one bound per slice; a bare slice's within
# 0.02–0.035 mm (measured 0.026); the strapped slices' (a wider dark band, seen better
# through pixels wider than the wall) and the collar's below every bare slice's (measured
# 0.021 and 0.018); a noisy phantom refused with exit 2 and one line naming its config.
# And tests/ring_fit_reference.py's exact model on the same frames.
#   slice_information_check.sh BIN_DIR PYTHON SOURCE_DIR WORK_DIR
set -uo pipefail
bin=$1 python=$2 src=$3 work=$4
rm -rf "$work" && mkdir -p "$work"
fail() { echo "FAIL: $*"; exit 1; }
echo '{"image": {"frames": 8, "frame_interval_s": 0.04, "snr": 0, "flow_contrast": 0, "bias_amplitude": 0}}' > "$work/clean.json"
"$bin/arteria-phantom" --out "$work/clean" --preset seed --config "$work/clean.json" --quiet || fail "phantom"
"$python" "$src/tests/slice_information.py" --phantom "$work/clean" --snr 20 > "$work/bounds.json" || fail "exit $?"
"$python" - "$work/bounds.json" <<'PY' || exit 1
import json, sys
j = json.load(open(sys.argv[1]))
slices = j["slices"]
assert len(slices) == 13, f"{len(slices)} slices"
bare = [s["bound_mm"] for s in slices if s["strapped"] is False]
other = [s["bound_mm"] for s in slices if s["strapped"] is not False]
assert bare and all(0.02 <= b <= 0.035 for b in bare), f"bare bounds {bare}"
assert other and max(other) < min(bare), f"strapped/collar {other} vs bare {bare}"
print("ok: bare", round(min(bare), 4), "-", round(max(bare), 4), "mm; strapped/collar", round(min(other), 4), "-", round(max(other), 4), "mm")
PY
# tests/ring_fit_reference.py on the same noise-free frames: its exact model must recover a
# bare ring's radius (measured: mean +0.0015 mm, sd 0.004 mm over the 8 frames).
"$python" "$src/tests/ring_fit_reference.py" --phantom "$work/clean" --slice 3 > "$work/ring.json" || fail "ring fit exit $?"
"$python" - "$work/ring.json" <<'PY' || exit 1
import json, sys
j = json.load(open(sys.argv[1]))
assert abs(j["error_mean_mm"]) < 0.005 and j["error_sd_mm"] < 0.008, j
print("ok: ring fit on noise-free frames", round(j["error_mean_mm"], 4), round(j["error_sd_mm"], 4), "mm")
PY
echo '{"image": {"frames": 2}}' > "$work/noisy.json"
"$bin/arteria-phantom" --out "$work/noisy" --preset seed --config "$work/noisy.json" --quiet || fail "phantom"
"$python" "$src/tests/slice_information.py" --phantom "$work/noisy" 2> "$work/stderr.txt" > /dev/null
rc=$?
[ "$rc" -eq 2 ] || fail "noisy phantom: exit $rc, expected 2"
[ "$(grep -c . "$work/stderr.txt")" -eq 1 ] && grep -q "noisy/config.json: image.snr" "$work/stderr.txt" || fail "stderr: $(cat "$work/stderr.txt")"
echo "ok: $(cat "$work/stderr.txt")"
