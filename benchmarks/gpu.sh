#!/usr/bin/env bash
# The GPU check of issue 5: the standard workload (10 s, 10,000 steps, equivalent law) in
# float32 and float64 up to N = 10^6 on the first accelerator, in one short run (< 5 min on
# an H100). Writes $OUT/benchmarks_gpu.md (the device tool's output folder) or, without
# $OUT, reports/benchmarks_gpu.md. Uses the machine's own python3 and JAX (CUDA build).
set -euo pipefail
cd "$(dirname "$0")/.."
out="${OUT:-reports}"
mkdir -p "$out"
python3 -c "import jax; print(jax.__version__, jax.devices())"
python3 -m pip install -q --no-deps -e . >/dev/null 2>&1 || true   # console script optional
PYTHONPATH="$PWD" python3 benchmarks/throughput.py --impl jax32,jax64 \
  --sizes 10000,100000,1000000 --T 10 --repeats 3 --timeout 240 \
  --out "$out/benchmarks_gpu.md" --json "$out/benchmarks_gpu.json"
cat "$out/benchmarks_gpu.md"
