#!/bin/bash
# End-to-end tests of arteria-phantom and arteria-pvtest.
#   phantom_e2e.sh MODE PHANTOM PVTEST PYTHON ORACLE WORKDIR
# MODE: default | determinism | seed | curved | badinput
set -u
mode=$1 phantom=$2 pvtest=$3 python=$4 oracle=$5 work=$6
rm -rf "$work" && mkdir -p "$work" && cd "$work" || exit 1
fail=0
ok() { echo "ok   $*"; }
bad() { echo "FAIL $*"; fail=1; }

# expect_exit CODE PATTERN CMD...: exit code and a stderr line matching PATTERN.
expect_exit() {
  local code=$1 pattern=$2; shift 2
  "$@" >out.txt 2>err.txt
  local rc=$?
  if [[ $rc -eq $code ]] && grep -q -- "$pattern" err.txt && [[ $(wc -l <err.txt) -eq 1 ]]; then
    ok "exit $rc: $(cat err.txt)"
  else
    bad "expected exit $code and '$pattern' from: $* (got $rc: $(cat err.txt))"
  fi
}

pv() {  # pv DIR OUT: arteria-pvtest on DIR/pv_test.csv with the truth's L, h, nu
  local L h nu
  read -r L h nu < <("$python" -c "import json;t=json.load(open('$1/truth.json'))['pv_test'];print(t['length_mm'],t['thickness_mm'],t['poisson'])")
  "$pvtest" --data "$1/pv_test.csv" --length "$L" --thickness "$h" --poisson "$nu" --at 47mmHg --out "$2" --quiet \
    || bad "arteria-pvtest failed on $1"
}

case $mode in
default)
  "$phantom" --out d --quiet || bad "arteria-phantom failed"
  "$python" "$oracle" truth d || fail=1
  "$python" "$oracle" image d || fail=1
  pv d pv
  "$python" "$oracle" pvtest d pv || fail=1
  for f in pv_modulus.csv pv_fit.png pv_modulus.png summary.json config.json log.txt; do
    [[ -s pv/$f ]] && ok "pvtest wrote $f" || bad "pvtest did not write $f"
  done
  head -1 pv/pv_modulus.csv | grep -q '^pressure_mmHg,volume_fit_mL,dVdp_mL_per_mmHg,E_MPa$' \
    && ok "pv_modulus.csv header" || bad "pv_modulus.csv header"
  ;;
determinism)
  files="cine.nii.gz truth_surfaces.h5 truth_surfaces.xdmf pressure.csv probes.csv truth.json pv_test.csv"
  "$phantom" --out a --seed 3 --threads 1 --quiet || bad "run a"
  "$phantom" --out b --seed 3 --threads 2 --quiet || bad "run b"
  "$phantom" --out c --seed 4 --quiet || bad "run c"
  for f in $files; do
    cmp -s a/$f b/$f && ok "same seed, 1 vs 2 threads: $f byte-identical" || bad "$f differs between identical runs"
  done
  cmp -s a/truth_surfaces.h5 b/truth_surfaces.h5 ||
    echo "     (HDF5 records object modification times unless the dataset creation property list has H5Pset_obj_track_times(dcpl, false): core/hdf5.cpp)"
  cmp -s a/cine.nii.gz c/cine.nii.gz && bad "a different seed gave the same image" || ok "another seed, another image"
  cmp -s a/pv_test.csv c/pv_test.csv && bad "a different seed gave the same pv_test.csv" || ok "another seed, other pv samples"
  # config.json of a run reproduces it.
  "$phantom" --out r --seed 3 --config a/config.json --quiet || bad "rerun from config.json"
  for f in $files; do
    cmp -s a/$f r/$f && ok "rerun from config.json: $f identical" || bad "rerun from config.json: $f differs"
  done
  ;;
seed)
  "$phantom" --out s --preset seed --quiet || bad "seed preset failed"
  "$python" "$oracle" truth s || fail=1
  "$python" "$oracle" image s || fail=1
  "$python" -c "
import nibabel as nib, json, sys
i = nib.load('s/cine.nii.gz'); z = i.header.get_zooms()
t = json.load(open('s/truth.json'))
ok = i.shape == (36, 26, 13, 80) and abs(z[0]-1.8) < 1e-6 and abs(z[1]-2.5) < 1e-6 and abs(z[2]-20) < 1e-6 \
     and abs(z[3]*(1e-3 if i.header.get_xyzt_units()[1]=='msec' else 1)-0.01) < 1e-6 \
     and t['image']['slice_thickness_mm'] == 8.0 and len(t['probes']) == 13
print(('ok   ' if ok else 'FAIL ') + f'seed protocol: shape {i.shape}, zooms {z}, 8 mm slices, 13 probes')
sys.exit(0 if ok else 1)" || fail=1
  [[ $(head -1 s/pressure.csv | tr ',' '\n' | wc -l) -eq 14 ]] && ok "pressure.csv has time + 13 probes" || bad "pressure.csv columns"
  pv s pv
  "$python" "$oracle" pvtest s pv || fail=1
  ;;
curved)
  cat >curved.json <<'JSON'
{"tube": {"curvature_radius_mm": 250, "reference_pressure_mmHg": 10},
 "regions": {"count": 4, "region_E_MPa": [0.8, 1.2, 1.0, 2.4]},
 "image": {"rotation_deg": [10, 5, 0], "frames": 6, "size": [40, 40, 24]},
 "pv_test": {"volume_noise_mL": 0.02}}
JSON
  "$phantom" --out cv --config curved.json --seed 9 --quiet || bad "curved run failed"
  "$python" "$oracle" truth cv || fail=1
  "$python" "$oracle" rings cv || fail=1
  ;;
badinput)
  echo '{"image": {"snrr": 10}}' >typo.json
  expect_exit 2 "did you mean 'image.snr'" "$phantom" --out o1 --config typo.json
  [[ -e o1 ]] && bad "a rejected config left an output directory" || ok "no output directory for a rejected config"
  echo '{"imag": {"snr": 10}}' >section.json
  expect_exit 2 "did you mean 'image'" "$phantom" --out o2 --config section.json
  echo '{"tube": {"wall_mm": 10}}' >wall.json
  expect_exit 2 "tube.wall_mm" "$phantom" --out o3 --config wall.json
  echo '{"regions": {"E_MPa": -1}}' >negative.json
  expect_exit 2 "regions.E_MPa" "$phantom" --out o4 --config negative.json
  echo '{"regions": {"count": 3, "region_E_MPa": [1, -2, 1]}}' >negative2.json
  expect_exit 2 "regions.region_E_MPa" "$phantom" --out o5 --config negative2.json
  echo '{"tube": {"wall_mm": "thick"}}' >type.json
  expect_exit 2 "tube.wall_mm" "$phantom" --out o6 --config type.json
  echo '{"tube": ' >broken.json
  expect_exit 2 "broken.json" "$phantom" --out o7 --config broken.json
  expect_exit 2 "missing.json" "$phantom" --out o8 --config missing.json
  expect_exit 2 "unknown preset" "$phantom" --out o9 --preset huge
  echo '{"image": {"bath_radius_mm": 8}}' >bath.json
  expect_exit 2 "image.bath_radius_mm" "$phantom" --out o10 --config bath.json
  mkdir full && touch full/x
  expect_exit 2 "not empty" "$phantom" --out full
  expect_exit 2 "missing.csv" "$pvtest" --data missing.csv --length 450 --thickness 1 --poisson 0.45
  printf 'pressure_mmHg,volume_mL\n30,120\n40,x\n' >bad.csv
  expect_exit 2 "line 3" "$pvtest" --data bad.csv --length 450 --thickness 1 --poisson 0.45
  "$phantom" --out d --quiet || bad "default run"
  expect_exit 2 "outside the sampled range" "$pvtest" --data d/pv_test.csv --length 450 --thickness 1 --poisson 0.45 --at 200mmHg
  expect_exit 2 "unknown unit" "$pvtest" --data d/pv_test.csv --length 450 --thickness 1 --poisson 0.45 --at 47psi
  expect_exit 2 "thickness" "$pvtest" --data d/pv_test.csv --length 450 --thickness -1 --poisson 0.45
  expect_exit 2 "poisson" "$pvtest" --data d/pv_test.csv --length 450 --thickness 1 --poisson 0.7
  head -4 d/pv_test.csv >few.csv
  expect_exit 2 "too few" "$pvtest" --data few.csv --length 450 --thickness 1 --poisson 0.45
  ;;
*) echo "unknown mode $mode"; exit 1 ;;
esac
exit $fail
