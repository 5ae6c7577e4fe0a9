#!/usr/bin/env bash
# ROUKF benchmark: (1) the filter's own cost per step against one model step, with a
# synthetic model of 10^6 state entries and p = 10 (target: overhead <= 5%); (2) wall time
# per filter step of the serial, threads and MPI engines at 2 workers (target >= 1.8x), next
# to the ceiling of this machine: two model instances run at once with no filter.
# Two stand-in models, both with n = 10^6 + p (assimilation_bench.cpp):
#   stencil   memory-bound: explicit 7-point diffusion sweeps (the figures of issue 7)
#   elements  compute-bound: matrix-free trilinear-hexahedron passes, element geometry
#             recomputed per element (closer to an FSI step's assembly + Krylov per byte)
# Usage: bench/assimilation.sh [BUILD_DIR]   (default: build); needs assimilation_bench.
# Machine note: the speed-ups are only meaningful on 2 otherwise idle cores; the script
# prints the load average before and after each part so a shared machine shows.
set -euo pipefail
build=${1:-build}
exe=$build/bin/assimilation_bench
[[ -x $exe ]] || { echo "missing $exe (cmake --build $build --target assimilation_bench)" >&2; exit 2; }
field() { tr ' ' '\n' <<<"$1" | sed -n "s/^$2=//p"; }
ratio() { awk "BEGIN{printf \"%.2f\", $1 / $2}"; }
load() { echo "== load average: $(cut -d' ' -f1-3 /proc/loadavg) on $(nproc) cores"; }
mpi() { mpirun --allow-run-as-root --oversubscribe --mca mpi_yield_when_idle 1 -np 2 "$exe" "$@"; }

load
echo "== filter overhead: n = 10^6 state entries, p = 10 (11 particles), one thread, CPU time"
for run in "stencil 200" "stencil 1000" "elements 10"; do
  read -r model sweeps <<<"$run"
  line=$("$exe" --mode overhead --model "$model" --n 1000000 --p 10 --sweeps "$sweeps" --steps 3)
  echo "   $line"
  printf '   %s model step (%s sweeps) %.3f s CPU; filter step %.4f s CPU = %.1f sweeps; overhead %.1f%%\n' \
    "$model" "$sweeps" "$(field "$line" model_step_cpu)" "$(field "$line" filter_step_cpu)" \
    "$(field "$line" filter_cpu_in_sweeps)" "$(awk "BEGIN{print 100*$(field "$line" overhead_cpu)}")"
done

# Engines: 50 stencil sweeps (~0.1 s per particle step), 2 element sweeps (~0.1-0.15 s),
# and the 10 element sweeps of the overhead part (~0.5 s, still far cheaper than an FSI
# step with 10^6 unknowns). Each round costs the engine a fixed time (transfers, rank 0's
# algebra while the workers wait), so the speed-up grows with the model's step.
for run in "stencil 50" "elements 2" "elements 10"; do
  read -r model sweeps <<<"$run"
  load
  echo "== $model model, $sweeps sweeps per model step, n = 10^6, 2 workers"
  c=$("$exe" --mode ceiling --model "$model" --sweeps "$sweeps" --steps 4 --workers 2)
  echo "   $c"
  ct=$(field "$c" ceiling_threads); cp=$(field "$c" ceiling_processes)
  echo "   ceiling (2 instances at once, no filter): threads ${ct}x, processes ${cp}x"
  for p in 9 10; do
    r=$((p + 1)); ideal=$(ratio $r $(((r + 1) / 2)))
    s=$("$exe" --mode engine --model "$model" --engine serial --n 1000000 --p $p --sweeps "$sweeps" --steps 3)
    t=$("$exe" --mode engine --model "$model" --engine threads --workers 2 --n 1000000 --p $p --sweeps "$sweeps" --steps 3)
    m=$(mpi --mode engine --model "$model" --engine mpi --n 1000000 --p $p --sweeps "$sweeps" --steps 3)
    for l in "$s" "$t" "$m"; do sed 's/^/   /' <<<"$l"; done  # mpi: + a phase line per rank
    ts=$(field "$s" step_seconds)
    st=$(ratio "$ts" "$(field "$t" step_seconds)"); sm=$(ratio "$ts" "$(field "$m" step_seconds)")
    same_t=$([[ $(field "$s" theta0) == $(field "$t" theta0) ]] && echo same || echo DIFFERENT)
    same_m=$([[ $(field "$s" theta0) == $(field "$m" theta0) ]] && echo same || echo DIFFERENT)
    # Bound: the ideal split (ceil(r/2) particles on the busier worker) at the ceiling's pace.
    bt=$(awk "BEGIN{printf \"%.2f\", $ideal * $ct / 2}"); bm=$(awk "BEGIN{printf \"%.2f\", $ideal * $cp / 2}")
    printf '   p = %d (%d particles, ideal %sx): serial %.3f s/step; threads %sx (bound %sx, efficiency %s, theta %s); mpi %sx (bound %sx, efficiency %s, theta %s)\n' \
      $p $r "$ideal" "$ts" "$st" "$bt" "$(ratio "$st" "$bt")" "$same_t" "$sm" "$bm" "$(ratio "$sm" "$bm")" "$same_m"
  done
done

load
echo "== MPI traffic per filter step: rank 1's particles to it and back (10^6 doubles each)"
for p in 9 10; do
  echo "   $(mpi --mode transfer --n 1000000 --p $p --steps 3)"
done
load
