#!/usr/bin/env bash
# Builds the libFuzzer targets (core/*_fuzz.cpp, clang with AddressSanitizer) in a separate
# build directory and runs each for a bounded time, starting from a seed corpus.
#   scripts/fuzz.sh                 every target, FUZZ_SECONDS (default 60) each
#   scripts/fuzz.sh nifti_image     only the named targets
#   FUZZ_BUILD_DIR=dir              build elsewhere (default: build-fuzz)
# Crashing inputs are kept in $FUZZ_BUILD_DIR/artifacts; the script exits 1 if any target
# found one.
#
# Adding a target: write core/<name>_fuzz.cpp (fuzz/CMakeLists.txt builds it as
# fuzz-<name>), add <name> to `targets` and a seeds_<name> function that fills a directory.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${FUZZ_BUILD_DIR:-$root/build-fuzz}
seconds=${FUZZ_SECONDS:-60}
python=/usr/bin/python3

targets=(nifti_image metaimage mesh_vtk_xml mesh_vtk_legacy mesh_stl mesh_ply mesh_points_csv)

seeds_nifti_image() {  # nibabel-written files: every dtype, qform/sform mixes, 4D, vectors, gz
  "$python" "$root/tests/oracles/nifti_oracle.py" make "$1" >/dev/null
  rm -f "$1"/*.f64 "$1"/manifest.json
}

seeds_metaimage() {  # small .mha files: raw and zlib, scalar and vector, 2D, 3D and 4D
  "$python" - "$1" <<'EOF'
import sys, zlib, struct
out = sys.argv[1]
def mha(name, ndims, dims, etype, fmt, channels=1, compress=False, msb=False):
    n = channels
    for d in dims: n *= d
    data = struct.pack((">" if msb else "<") + fmt * n, *range(n))
    body = zlib.compress(data, 6) if compress else data
    eye = " ".join("1" if i == j else "0" for i in range(ndims) for j in range(ndims))
    h = [f"ObjectType = Image", f"NDims = {ndims}", "BinaryData = True",
         f"BinaryDataByteOrderMSB = {msb}", f"CompressedData = {compress}"]
    if compress: h.append(f"CompressedDataSize = {len(body)}")
    h += [f"TransformMatrix = {eye}", "Offset = " + " ".join(["1.5"] * ndims),
          "ElementSpacing = " + " ".join(["0.5"] * ndims), "DimSize = " + " ".join(map(str, dims))]
    if channels > 1: h.append(f"ElementNumberOfChannels = {channels}")
    h += [f"ElementType = {etype}", "ElementDataFile = LOCAL"]
    open(f"{out}/{name}", "wb").write(("\n".join(h) + "\n").encode() + body)
mha("short3d.mha", 3, [4, 3, 2], "MET_SHORT", "h")
mha("float3d_z.mha", 3, [4, 3, 2], "MET_FLOAT", "f", compress=True)
mha("vector_z.mha", 3, [3, 2, 2], "MET_FLOAT", "f", channels=3, compress=True)
mha("uchar2d.mha", 2, [5, 4], "MET_UCHAR", "B")
mha("series4d.mha", 4, [3, 2, 2, 3], "MET_USHORT", "H", msb=True)
mha("double3d.mha", 3, [2, 2, 2], "MET_DOUBLE", "d")
EOF
}

# Mesh readers: seeds written by meshio and hand-encoded by tests/oracles/mesh_oracle.py.
mesh_seeds() {  # DIR JOB... (oracle batch lines, {} stands for DIR)
  local dir=$1
  shift
  printf '%s\n' "$@" | sed "s#{}#$dir#g" >"$dir/jobs.txt"
  "$python" "$root/tests/oracles/mesh_oracle.py" batch "$dir/jobs.txt" >/dev/null 2>&1
  rm -f "$dir"/*.json "$dir/jobs.txt"
}
seeds_mesh_vtk_xml() {
  mesh_seeds "$1" "vtkxml {}/a.vtp {}/a.json vtp binary 0 UInt64 LittleEndian" \
    "vtkxml {}/b.vtu {}/b.json vtu raw 1 UInt32 LittleEndian" \
    "vtkxml {}/c.vtp {}/c.json vtp base64 1 UInt64 BigEndian" \
    "vtkxml {}/d.vtu {}/d.json vtu ascii 0 UInt32 LittleEndian" "write {}/e.vtu zlib {}/e.json"
}
seeds_mesh_vtk_legacy() {
  mesh_seeds "$1" "write {}/a-tri.vtk vtk42-ascii {}/a.json" "write {}/b-tet.vtk vtk42-binary {}/b.json" \
    "write {}/c-tri.vtk vtk51-binary {}/c.json" "write {}/d-tet.vtk vtk51-ascii {}/d.json"
}
seeds_mesh_stl() { mesh_seeds "$1" "write {}/a.stl ascii {}/a.json" "write {}/b.stl binary {}/b.json"; }
seeds_mesh_ply() { mesh_seeds "$1" "write {}/a.ply ascii {}/a.json" "write {}/b.ply binary {}/b.json"; }
seeds_mesh_points_csv() {
  printf 'x,y,z\n1,2,3\n-0.5,1e-3,4.25\n' >"$1/a.csv"
  printf 'id,"z",x,y,label\r\n1,3,1,2,a\r\n\r\n# note\n2,6.5,4,5,b\n' >"$1/b.csv"
}

selected=("$@")
((${#selected[@]})) || selected=("${targets[@]}")

if [[ ! -f "$build/CMakeCache.txt" ]]; then
  cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ \
    -DCMAKE_C_FLAGS="-fsanitize=address,fuzzer-no-link" \
    -DCMAKE_CXX_FLAGS="-fsanitize=address,fuzzer-no-link" \
    -DARTERIA_FUZZ=ON -DARTERIA_BUILD_TESTS=OFF -DARTERIA_BUILD_BENCH=OFF -DARTERIA_WITH_MPI=OFF >/dev/null
fi
cmake --build "$build" -j "$(nproc 2>/dev/null || echo 2)" --target "${selected[@]/#/fuzz-}"

mkdir -p "$build/artifacts"
failed=()
for t in "${selected[@]}"; do
  corpus="$build/corpus/$t"
  if [[ ! -d "$corpus" ]]; then
    mkdir -p "$corpus"
    "seeds_$t" "$corpus"
  fi
  echo "fuzz: $t for ${seconds}s ($(ls "$corpus" | wc -l) inputs in corpus)"
  if ! "$build/bin/fuzz-$t" "$corpus" -max_total_time="$seconds" -max_len=16384 -timeout=20 \
      -rss_limit_mb=2048 -print_final_stats=1 -artifact_prefix="$build/artifacts/$t-" \
      >"$build/$t.log" 2>&1; then
    failed+=("$t")
    grep -E "ERROR|SUMMARY|Test unit written" "$build/$t.log" | head -20 || true
  fi
  grep -E "^stat::(number_of_executed_units|peak_rss_mb)|^#[0-9]+.*DONE" "$build/$t.log" | tr '\n' ' ' || true
  echo
done
if ((${#failed[@]})); then
  echo "fuzz: FAILED: ${failed[*]} (inputs in $build/artifacts, logs in $build/*.log)"
  exit 1
fi
echo "fuzz: all ${#selected[@]} targets ran ${seconds}s without a finding"
