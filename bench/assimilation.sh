#!/usr/bin/env bash
# ROUKF benchmark: (1) the filter's own cost per step against one model step, with a
# synthetic model of 10^6 state entries and p = 10 (target: overhead <= 5%); (2) wall time
# per filter step of the serial, threads and MPI engines at 2 workers (target >= 1.8x).
# Usage: bench/assimilation.sh [BUILD_DIR]   (default: build); needs assimilation_bench.
# Machine note: the speed-ups are only meaningful on 2 otherwise idle cores; the script
# prints the load average so a shared machine shows in the output.
set -euo pipefail
build=${1:-build}
exe=$build/bin/assimilation_bench
[[ -x $exe ]] || { echo "missing $exe (cmake --build $build --target assimilation_bench)" >&2; exit 2; }
field() { tr ' ' '\n' <<<"$1" | sed -n "s/^$2=//p"; }

echo "== load average: $(cut -d' ' -f1-3 /proc/loadavg) on $(nproc) cores"
echo "== filter overhead: n = 10^6 state entries, p = 10 (11 particles), one thread"
for sweeps in 200 1000; do
  line=$("$exe" --mode overhead --n 1000000 --p 10 --sweeps "$sweeps" --steps 3)
  echo "   $line"
  printf '   model step (%s stencil sweeps) %.3f s CPU; filter step %.3f s CPU = %.0f sweeps; overhead %.1f%%\n' \
    "$sweeps" "$(field "$line" model_step_cpu)" "$(field "$line" filter_step_cpu)" \
    "$(field "$line" filter_cpu_in_sweeps)" "$(awk "BEGIN{print 100*$(field "$line" overhead_cpu)}")"
done

echo "== engines at 2 workers: n = 10^6, 50 sweeps per model step"
for p in 9 10; do
  r=$((p + 1)); ideal=$(awk "BEGIN{printf \"%.2f\", $r / int(($r + 1) / 2)}")
  s=$("$exe" --mode engine --engine serial --n 1000000 --p $p --sweeps 50 --steps 3)
  t=$("$exe" --mode engine --engine threads --workers 2 --n 1000000 --p $p --sweeps 50 --steps 3)
  m=$(mpirun --allow-run-as-root --oversubscribe --mca mpi_yield_when_idle 1 -np 2 \
        "$exe" --mode engine --engine mpi --n 1000000 --p $p --sweeps 50 --steps 3)
  for l in "$s" "$t" "$m"; do echo "   $l"; done
  ts=$(field "$s" step_seconds)
  same_t=$([[ $(field "$s" theta0) == $(field "$t" theta0) ]] && echo same || echo DIFFERENT)
  same_m=$([[ $(field "$s" theta0) == $(field "$m" theta0) ]] && echo same || echo DIFFERENT)
  printf '   p = %d (%d particles, ideal %.2fx): serial %.3f s/step, threads %.2fx (theta %s), mpi %.2fx (theta %s)\n' \
    $p $r "$ideal" "$ts" "$(awk "BEGIN{print $ts / $(field "$t" step_seconds)}")" "$same_t" \
    "$(awk "BEGIN{print $ts / $(field "$m" step_seconds)}")" "$same_m"
done
echo "== load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
