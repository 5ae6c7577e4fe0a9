#!/usr/bin/env bash
# arteria-mesh end to end. usage: mesh_e2e.sh MODE MESH PHANTOM PYTHON SOURCE_DIR WORK
#   cylinder: analytic volumes, exact interface, thickness, regions; meshio reads everything
#   phantom:  a truth surface of arteria-phantom (frame 2) meshes; meshio reads the outputs
#   segment:  a surface segmented by arteria-segment from the phantom's images, clipped
#   badinput: holes, self-intersections, non-manifold edges, a too-thick wall -> exit 2
set -u
mode=$1 mesh=$2 phantom=$3 py=$4 src=$5 work=$6
rm -rf "$work" && mkdir -p "$work"
fail() { echo "FAIL: $*"; exit 1; }

case $mode in
cylinder)
  "$py" "$src/tests/mesh_make_surface.py" cylinder "$work/cyl.stl" || fail "make surface"
  "$mesh" --surface "$work/cyl.stl" --out "$work/out" --regions 4 --quiet || fail "arteria-mesh exit $?"
  "$py" "$src/tests/oracles/mesh_volume_check.py" "$work/out" --radius 6 --length 24 --thickness 1 --regions 4 \
    || fail "oracle"
  # With one thread: the prepared surface is bit-identical; gmsh's tetrahedral optimiser
  # orders some work by pointer, so the fluid mesh may differ slightly between runs (see
  # docs/meshing.md) -- its volume and the wall must not.
  "$mesh" --surface "$work/cyl.stl" --out "$work/out1" --regions 4 --threads 1 --quiet || fail "arteria-mesh --threads 1"
  cmp -s "$work/out/surface.vtp" "$work/out1/surface.vtp" || fail "surface.vtp differs between thread counts"
  "$py" - "$work/out/summary.json" "$work/out1/summary.json" <<'PY' || fail "runs disagree"
import json, sys
a, b = (json.load(open(f)) for f in sys.argv[1:])
assert a["wall"]["tetrahedra"] == b["wall"]["tetrahedra"], "wall element counts differ"
assert abs(a["wall"]["volume_mm3"] - b["wall"]["volume_mm3"]) < 1e-9 * a["wall"]["volume_mm3"], "wall volumes differ"
assert abs(a["fluid"]["volume_mm3"] - b["fluid"]["volume_mm3"]) < 1e-9 * a["fluid"]["volume_mm3"], "fluid volumes differ"
PY
  echo "ok: --threads 1 gives the same surface, wall and volumes"
  # Inward-oriented input, thicker 3-layer wall, clipped ends: the same checks on 16 mm.
  "$py" "$src/tests/mesh_make_surface.py" reversed "$work/rev.vtk" || fail "make surface"
  "$mesh" --surface "$work/rev.vtk" --out "$work/clip" --regions 4 --layers 3 --wall-thickness 1.5 \
    --clip-inlet 4 --clip-outlet 20 --quiet || fail "arteria-mesh (clipped) exit $?"
  "$py" "$src/tests/oracles/mesh_volume_check.py" "$work/clip" --radius 6 --length 16 --thickness 1.5 \
    --regions 4 --axis-start 4 || fail "oracle (clipped)"
  ;;
phantom)
  "$phantom" --out "$work/ph" --quiet || fail "arteria-phantom exit $?"
  "$mesh" --surface "$work/ph/truth_surfaces.h5" --frame 2 --out "$work/out" --regions 5 --quiet \
    --size-min 1.5 --size-max 3 \
    || fail "arteria-mesh on the phantom surface exit $?"
  "$py" "$src/tests/oracles/mesh_volume_check.py" "$work/out" --generic \
    --surface-h5 "$work/ph/truth_surfaces.h5" --frame 2 || fail "oracle"
  "$mesh" --surface "$work/ph/truth_surfaces.h5" --frame 100000 --out "$work/bad" --quiet 2> "$work/err"
  [ $? -eq 2 ] && grep -q "frame" "$work/err" || fail "bad frame: $(cat "$work/err")"
  ;;
segment)
  # A real segmentation: arteria-segment on the phantom's cine series. In cylinder mode its
  # nodes move radially only, so its open ends stay planar and mesh as they are; clipped
  # ends must mesh too. (A non-planar rim is refused: vessel_surface_test.cpp.)
  segment=$(dirname "$mesh")/arteria-segment
  "$phantom" --out "$work/ph" --quiet || fail "arteria-phantom exit $?"
  "$segment" --series "$work/ph/cine.nii.gz" --cylinder 0,0,-42,0,0,42,9.25 --out "$work/seg" --quiet \
    || fail "arteria-segment exit $?"
  "$mesh" --surface "$work/seg/surfaces.h5" --frame 0 --out "$work/raw" --quiet --size-min 1.5 --size-max 3 \
    2> "$work/err" || fail "unclipped segmentation: $(cat "$work/err")"
  "$py" "$src/tests/oracles/mesh_volume_check.py" "$work/raw" --generic || fail "oracle (unclipped)"
  "$mesh" --surface "$work/seg/surfaces.h5" --frame 0 --out "$work/out" --quiet --size-min 1.5 --size-max 3 \
    --clip-inlet 5 --clip-outlet 50 || fail "arteria-mesh on the segmentation exit $?"
  "$py" "$src/tests/oracles/mesh_volume_check.py" "$work/out" --generic || fail "oracle"
  ;;
badinput)
  expect2() {  # name, expected text, surface, extra options
    local name=$1 text=$2 surf=$3; shift 3
    "$mesh" --surface "$surf" --out "$work/o_$name" --quiet "$@" 2> "$work/err_$name"
    local rc=$?
    [ $rc -eq 2 ] || fail "$name: exit $rc, expected 2: $(cat "$work/err_$name")"
    [ "$(wc -l < "$work/err_$name")" -eq 1 ] || fail "$name: expected one line: $(cat "$work/err_$name")"
    grep -qi "$text" "$work/err_$name" || fail "$name: '$(cat "$work/err_$name")' lacks '$text'"
    echo "ok: $name -> $(cat "$work/err_$name")"
  }
  for k in hole selfintersect nonmanifold bent; do
    "$py" "$src/tests/mesh_make_surface.py" $k "$work/$k.stl" || fail "make $k"
  done
  expect2 hole "hole in the surface.*near (" "$work/hole.stl"
  expect2 selfintersect "intersects itself: triangles [0-9]* and [0-9]* cross near (" "$work/selfintersect.stl"
  expect2 nonmanifold "non-manifold edge shared by 3 triangles at (6.000, 0.000, 12.250)" "$work/nonmanifold.stl"
  expect2 thick "thicker than the local radius of curvature (\(1\.[6-9]\|2\.0\)[0-9]* mm) at (4\.[0-9]*, " "$work/bent.stl" --wall-thickness 2.5
  expect2 missing "cannot\|No such\|not found\|exist" "$work/none.stl"
  expect2 option "option --size-max: must be >= --size-min" "$work/hole.stl" --size-min 2 --size-max 1
  expect2 clip "option --clip-outlet: arc length 50.00 mm is beyond the end" "$work/hole.stl" --clip-outlet 50
  ;;
*) fail "unknown mode $mode" ;;
esac
echo PASS
