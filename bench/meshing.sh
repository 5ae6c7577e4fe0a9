#!/bin/bash
# Benchmark of meshing/: a straight phantom-sized tube (R 9.25 mm, default options: edge
# 1 mm, fluid 1..2 mm, 2 wall layers of 1 mm) at about 50k and 300k tetrahedra in total.
# Peer, in the same run: gmsh alone tetrahedralising the same capped lumen at a uniform
# 1 mm (no wall, no regions, no checks). Prints a table with throughputs and ratios.
#
#   bench/meshing.sh [BUILD_DIR]      (default: build; needs the meshing_bench target built)
set -euo pipefail
BUILD=${1:-build}
BENCH="$BUILD/bench/meshing_bench"
[ -x "$BENCH" ] || { echo "meshing.sh: $BENCH not built (cmake --build $BUILD --target meshing_bench)" >&2; exit 2; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

echo "host: $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg)"
# About 1050 tetrahedra per mm of tube at the defaults (800 wall, 250 fluid).
for L in 48 285; do
  "$BENCH" "$L" "$tmp" > "$tmp/L$L.txt"
done
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"

/usr/bin/python3 - "$tmp"/L48.txt "$tmp"/L285.txt <<'PY'
import sys
print("\n| tube | tets (fluid + wall) | prepare | meshVessel | writeMsh | arteria tets/s | gmsh alone | gmsh tets/s | ratio |")
print("|---|---|---|---|---|---|---|---|---|")
for f in sys.argv[1:]:
    v = {k: float(x) for k, x in (l.split() for l in open(f))}
    tets = v["fluid_tets"] + v["wall_tets"]
    ours = tets / v["mesh_s"]
    peer = v["peer_tets"] / v["peer_s"]
    print(f"| L {v['length_mm']:.0f} mm | {tets:.0f} ({v['fluid_tets']:.0f} + {v['wall_tets']:.0f}) "
          f"| {v['prepare_s']:.2f} s | {v['mesh_s']:.2f} s | {v['write_msh_s']:.2f} s | {ours:.3g} "
          f"| {v['peer_tets']:.0f} tets in {v['peer_s']:.2f} s | {peer:.3g} | {ours / peer:.2f}x |")
print("\nratio = arteria tets/s (fluid + extruded wall, with regions, boundary tags and quality) "
      "/ gmsh-alone tets/s (fluid only, uniform size).")
PY
