#!/usr/bin/env bash
# NIfTI series IO: reading and writing a 256x256x128x20 int16 .nii.gz (335 MB of voxels)
# with arteria and with nibabel on the same file, same machine, same run; prints ratios
# (> 1 means arteria is faster).
#   bench/image_io.sh                 BENCH_BUILD_DIR (default build), BENCH_TMP (default /tmp)
# nibabel reads with nib.load(f).get_fdata() (float64) and writes with nib.save (its gzip
# level is 1); arteria reads into float32 and writes int16 at zlib level 6 and 1 (its default).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${BENCH_BUILD_DIR:-$root/build}
python=/usr/bin/python3
work=$(mktemp -d "${BENCH_TMP:-/tmp}/arteria-bench-imageio.XXXXXX")
trap 'rm -rf "$work"' EXIT

[[ -f "$build/CMakeCache.txt" ]] || cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build" --target image_io_bench >/dev/null
bench="$build/bin/image_io_bench"

# The shared input: a smooth synthetic cine volume with noise, written by nibabel.
nib_out=$("$python" - "$work" <<'EOF'
import sys, time
import numpy as np, nibabel as nib
work = sys.argv[1]
rng = np.random.default_rng(7)
x, y, z = np.meshgrid(np.linspace(-1, 1, 256), np.linspace(-1, 1, 256), np.linspace(-1, 1, 128), indexing="ij")
base = 800 * np.exp(-(x**2 + y**2) / 0.2) + 300 * (z > 0)
data = np.empty((256, 256, 128, 20), np.int16)
for t in range(20):
    r = 0.3 + 0.05 * np.sin(2 * np.pi * t / 20)
    frame = base + 600 * ((x**2 + y**2) < r**2) + rng.normal(0, 20, base.shape)
    data[..., t] = np.clip(frame, -32768, 32767).astype(np.int16)
affine = np.diag([1.2, 1.2, 2.0, 1.0]); affine[:3, 3] = [-150, -150, -120]
img = nib.Nifti1Image(data, affine, dtype=np.int16)
img.header.set_xyzt_units("mm", "sec"); img.header["pixdim"][4] = 0.04
def timed(f):
    w, c = time.perf_counter(), time.process_time()
    f()
    return time.perf_counter() - w, time.process_time() - c
write_wall, write_cpu = timed(lambda: nib.save(img, f"{work}/input.nii.gz"))
reads = [timed(lambda: nib.load(f"{work}/input.nii.gz").get_fdata()) for _ in range(2)]
print(f"{min(r[0] for r in reads):.4f} {min(r[1] for r in reads):.4f} {write_wall:.4f} {write_cpu:.4f}")
EOF
)
read -r nib_read nib_read_cpu nib_write nib_write_cpu <<<"$nib_out"
read -r _ art_read art_read_cpu _ <<<"$("$bench" read "$work/input.nii.gz" 2)"
read -r _ art_write6 art_write6_cpu <<<"$("$bench" write "$work/input.nii.gz" "$work/arteria6.nii.gz" 6)"
read -r _ art_write1 art_write1_cpu <<<"$("$bench" write "$work/input.nii.gz" "$work/arteria1.nii.gz" 1)"
# nibabel must read what arteria wrote, with the same voxels.
"$python" - "$work" <<'EOF'
import sys, numpy as np, nibabel as nib
w = sys.argv[1]
a = np.asanyarray(nib.load(f"{w}/input.nii.gz").dataobj)
for f in ("arteria6.nii.gz", "arteria1.nii.gz"):
    assert np.array_equal(a, np.asanyarray(nib.load(f"{w}/{f}").dataobj)), f
EOF
mb() { echo "$(( $(stat -c %s "$1") / 1000000 )) MB"; }
echo "image_io: 256x256x128x20 int16 .nii.gz ($(mb "$work/input.nii.gz") nibabel level 1, $(mb "$work/arteria6.nii.gz") arteria level 6, $(mb "$work/arteria1.nii.gz") arteria level 1)"
echo "  seconds as wall / CPU; ratio = nibabel / arteria (CPU ratio in brackets)"
row() { awk -v l="$1" -v nw="$2" -v nc="$3" -v aw="$4" -v ac="$5" -v what="$6" 'BEGIN {
  printf "  %-6s nibabel %6.2f / %6.2f s   arteria %6.2f / %6.2f s %-22s ratio %.2f [%.2f]\n", l, nw, nc, aw, ac, what, nw / aw, nc / ac }'; }
row read: "$nib_read" "$nib_read_cpu" "$art_read" "$art_read_cpu" "(float32)"
row write: "$nib_write" "$nib_write_cpu" "$art_write6" "$art_write6_cpu" "(level 6)"
row write: "$nib_write" "$nib_write_cpu" "$art_write1" "$art_write1_cpu" "(level 1, default, as nibabel)"
