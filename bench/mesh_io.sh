#!/usr/bin/env bash
# Mesh IO: reading and writing a 980 000-triangle surface (.vtu, .stl, .ply; binary) and a
# 750 000-tetrahedron volume (.vtu, legacy .vtk) with arteria and with meshio, on the same
# files, same machine, same run; prints ratios (> 1 means arteria is faster).
#   bench/mesh_io.sh          BENCH_BUILD_DIR (default build), BENCH_TMP (default /tmp)
# Both write binary, uncompressed. Reads are timed on the file arteria wrote (best of 2);
# arteria's time includes validating the mesh, STL includes merging duplicate vertices
# (meshio merges nothing and so returns 3 points per triangle).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${BENCH_BUILD_DIR:-$root/build}
python=/usr/bin/python3
work=$(mktemp -d "${BENCH_TMP:-/tmp}/arteria-bench-meshio.XXXXXX")
trap 'rm -rf "$work"' EXIT

[[ -f "$build/CMakeCache.txt" ]] || cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build" --target mesh_io_bench >/dev/null
bench="$build/bin/mesh_io_bench"

cat >"$work/meshio_time.py" <<'EOF'
import sys, time, meshio
src, dst = sys.argv[1], sys.argv[2]
def timed(f):
    w, c = time.perf_counter(), time.process_time()
    r = f()
    return time.perf_counter() - w, time.process_time() - c, r
reads = [timed(lambda: meshio.read(src)) for _ in range(2)]
mesh = reads[0][2]
kw = {"compression": None} if dst.endswith(".vtu") else {}
w = timed(lambda: meshio.write(dst, mesh, binary=True, **kw))
print(min(r[0] for r in reads), min(r[1] for r in reads), w[0], w[1], sum(len(c.data) for c in mesh.cells))
EOF

echo "mesh_io: seconds as wall / CPU; ratio = meshio / arteria (CPU ratio in brackets)"
row() { awk -v l="$1" -v mw="$2" -v mc="$3" -v aw="$4" -v ac="$5" 'BEGIN {
  printf "  %-7s meshio %6.2f / %6.2f s   arteria %6.2f / %6.2f s   ratio %5.2f [%5.2f]\n", l, mw, mc, aw, ac, mw / aw, mc / ac }'; }
for item in surface:vtu surface:stl surface:ply volume:vtu volume:vtk; do
  kind=${item%%:*} ext=${item##*:}
  n=700
  [[ $kind == volume ]] && n=50
  file="$work/$kind.$ext"
  read -r art_write art_write_cpu cells <<<"$("$bench" "write-$kind" "$file" "$n")"
  read -r art_read art_read_cpu _ <<<"$("$bench" "read-$kind" "$file" 2)"
  read -r mio_read mio_read_cpu mio_write mio_write_cpu mio_cells <<<"$("$python" "$work/meshio_time.py" "$file" "$work/meshio.$ext")"
  if [[ $mio_cells != "$cells" ]]; then
    echo "mesh_io: meshio read $mio_cells cells from $file, arteria wrote $cells" >&2
    exit 1
  fi
  "$bench" "read-$kind" "$work/meshio.$ext" 1 >/dev/null  # arteria reads meshio's file too
  echo " $kind .$ext: $cells cells, $(($(stat -c %s "$file") / 1000000)) MB"
  row "read:" "$mio_read" "$mio_read_cpu" "$art_read" "$art_read_cpu"
  row "write:" "$mio_write" "$mio_write_cpu" "$art_write" "$art_write_cpu"
  rm -f "$file" "$work/meshio.$ext"
done
