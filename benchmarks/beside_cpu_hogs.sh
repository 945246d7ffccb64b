#!/usr/bin/env bash
# Run a command beside one busy process per CPU (each pinned to its CPU), to see what a loaded
# machine does to it; the busy processes end with the command (or when this script is stopped).
#
#   benchmarks/beside_cpu_hogs.sh llmflax bench --preset sokomindplus --configs default,wall-caps \
#       --config-file benchmarks/configs/cpu-caps.json --workers 2 --pin -o bench-results/soko-hog
#
# HOG_CPUS (default: every CPU this shell may use) picks the CPUs, e.g. HOG_CPUS="0".
set -euo pipefail
if [ $# -eq 0 ]; then
  echo "usage: $0 COMMAND [ARGS...]" >&2
  exit 2
fi
PY=${PYTHON:-python3}
cpus=${HOG_CPUS:-$("$PY" -c 'import os; print(" ".join(map(str, sorted(os.sched_getaffinity(0)))))')}
hogs=()
cleanup() { [ ${#hogs[@]} -gt 0 ] && kill "${hogs[@]}" 2>/dev/null || true; }
trap cleanup EXIT INT TERM
for c in $cpus; do
  taskset -c "$c" "$PY" -c 'while True: pass' &
  hogs+=($!)
done
"$@"
