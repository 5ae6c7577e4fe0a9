#!/bin/bash
# Benchmark of distance/ beside its peers, in one run: point queries near 50k- and
# 500k-triangle surfaces (own BVH vs CGAL's AABB tree), 256^3 distance volumes full and
# narrow band +-5 mm (vs OpenVDB's meshToLevelSet at the same band, both timed from the
# triangles: our field's build is included; best of two, alternating), exact EDT of a 256^3
# label image (vs scipy.ndimage.distance_transform_edt). Prints a table with ratios.
#
#   bench/sdf.sh [BUILD_DIR]      (default: build; needs the sdf_bench target built)
set -euo pipefail
BUILD=${1:-build}
BENCH="$BUILD/bench/sdf_bench"
[ -x "$BENCH" ] || { echo "sdf.sh: $BENCH not built (cmake --build $BUILD --target sdf_bench)" >&2; exit 2; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

echo "host: $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg)"
"$BENCH" "$tmp/labels.raw" > "$tmp/ours.txt"
voxel=$(awk '$1 == "voxel_mm" {print $2}' "$tmp/ours.txt")

/usr/bin/python3 - "$tmp/labels.raw" "$voxel" >> "$tmp/ours.txt" <<'EOF'
import sys, time
import numpy as np
from scipy import ndimage
labels = np.fromfile(sys.argv[1], dtype=np.uint8).reshape(256, 256, 256) != 0
s = (float(sys.argv[2]),) * 3
t0 = time.perf_counter()
ndimage.distance_transform_edt(~labels, sampling=s)
t1 = time.perf_counter()
ndimage.distance_transform_edt(~labels, sampling=s) - ndimage.distance_transform_edt(labels, sampling=s)
t2 = time.perf_counter()
print("scipy_edt_unsigned_s", t1 - t0)
print("scipy_edt_signed_s", t2 - t1)
EOF
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"

/usr/bin/python3 - "$tmp/ours.txt" <<'EOF'
import sys
v = {}
for line in open(sys.argv[1]):
    k, x = line.split()
    v[k] = float(x)
def row(what, ours, peer, peer_name, unit, higher_better):
    if peer is None:
        print(f"| {what} | {ours:.4g} {unit} | | |")
        return
    ratio = ours / peer if higher_better else peer / ours
    print(f"| {what} | {ours:.4g} {unit} | {peer_name}: {peer:.4g} {unit} | {ratio:.2f}x |")
print(f"\nsurfaces: torus {v['triangles_50k']:.0f} and {v['triangles_500k']:.0f} triangles, "
      f"open tube 50000; 1e6 points within +-2 mm; volume grid 256^3, voxel {v['voxel_mm']:.3f} mm\n")
print("| measure | arteria | peer | speed-up |")
print("|---|---|---|---|")
q = lambda k: v[k] / 1e6
row("queries/s 50k, pseudonormal sign", q("qps_50k_pseudonormal"), q("qps_50k_cgal_unsigned"), "CGAL AABB (unsigned)", "M/s", True)
row("queries/s 50k, winding-number sign", q("qps_50k_winding"), q("qps_50k_cgal_unsigned"), "CGAL AABB (unsigned)", "M/s", True)
row("queries/s 50k, unsigned", q("qps_50k_unsigned"), q("qps_50k_cgal_unsigned"), "CGAL AABB (unsigned)", "M/s", True)
row("queries/s open tube 50k, pseudonormal", q("qps_tube50k_pseudonormal"), None, "", "M/s", True)
row("queries/s 500k, pseudonormal sign", q("qps_500k_pseudonormal"), q("qps_500k_cgal_unsigned"), "CGAL AABB (unsigned)", "M/s", True)
row("queries/s 500k, winding-number sign", q("qps_500k_winding"), q("qps_500k_cgal_unsigned"), "CGAL AABB (unsigned)", "M/s", True)
row("queries/s 500k, unsigned", q("qps_500k_unsigned"), q("qps_500k_cgal_unsigned"), "CGAL AABB (unsigned)", "M/s", True)
row("BVH build 50k / 500k", v["build_50k_s"], None, "", f"s / {v['build_500k_s']:.3g} s", False)
row("volume 256^3 band +-5 mm (winding), mesh to volume", v["volume_band_s"], v["openvdb_band_s"], "OpenVDB meshToLevelSet", "s", False)
row("volume 256^3 band +-5 mm (pseudonormal), mesh to volume", v["volume_band_pseudonormal_s"], v["openvdb_band_s"], "OpenVDB meshToLevelSet", "s", False)
row("  of which building the field (winding)", v["volume_band_build_s"], None, "", "s", False)
row("volume 256^3 band +-5 mm, open tube, mesh to volume", v["volume_band_tube_s"], None, "", "s", False)
row("volume 256^3 full (winding)", v["volume_full_s"], None, "", "s", False)
row("EDT 256^3 unsigned", v["edt_unsigned_s"], v["scipy_edt_unsigned_s"], "scipy", "s", False)
row("EDT 256^3 signed (two transforms)", v["edt_signed_s"], v["scipy_edt_signed_s"], "scipy", "s", False)
print(f"\nOpenVDB band vs exact: max error {v['openvdb_max_error_mm']:.3g} mm, mean {v['openvdb_mean_error_mm']:.3g} mm, "
      f"{v['openvdb_sign_flips']:.0f} sign flips over its active voxels with |d| < 5 mm - 1 voxel "
      f"({v['openvdb_active_voxels']:.0f} active; arteria: {v['volume_band_exact_voxels']:.0f} exact voxels)")
EOF
