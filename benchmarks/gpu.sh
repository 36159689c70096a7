#!/usr/bin/env bash
# The GPU check of issue 5: the standard workload (10 s, 10,000 steps, equivalent law) in
# float32 and float64 up to N = 10^6 on the first accelerator, in one short run (< 5 min on
# an H100). Writes $OUT/benchmarks_gpu.md (the device tool's output folder) or, without
# $OUT, reports/benchmarks_gpu.md. Uses the machine's own python3 and JAX (CUDA build).
# Smoke test on a CPU: PYTHON=.venv/bin/python SIZES=100 T=0.1 OUT=/tmp/gpu benchmarks/gpu.sh
set -euo pipefail
cd "$(dirname "$0")/.."
out="${OUT:-reports}"
py="${PYTHON:-python3}"
mkdir -p "$out"
"$py" -c "import jax; print(jax.__version__, jax.devices())"
PYTHONPATH="$PWD" "$py" benchmarks/throughput.py --impl jax32,jax64 \
  --sizes "${SIZES:-10000,100000,1000000}" --T "${T:-10}" --repeats 3 --timeout 240 \
  --out "$out/benchmarks_gpu.md" --json "$out/benchmarks_gpu.json"
cat "$out/benchmarks_gpu.md"
