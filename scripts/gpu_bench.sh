#!/usr/bin/env bash
# The GPU checks of docs/performance.md ("A GPU benchmark, ready to run") in one
# script, for a machine with an NVIDIA GPU and bladeseg's packages importable
# (taichi 1.7.4, numpy, scipy, matplotlib, imageio):
#
#     bash scripts/gpu_bench.sh [OUT_DIR]      # default outputs/gpu-bench
#
# 1. `bladeseg validate --arch cuda`: the analytic checks on the GPU (at most 3 min);
# 2. the benchmark: the paper scene and the h11 depth, one bed, batches of 16 and 64
#    beds in one engine, and each bed tiled 8 x 8 (the paper bed: about 946 000
#    particles), f64, every effect on, 1000 timed steps, two alternating rounds
#    (at most 7 min, settling the two beds on the GPU included).
# Each step writes its output to OUT_DIR (validate.txt, bench.json) even when
# the other fails or runs out of time.
set -uo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-outputs/gpu-bench}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv > "$OUT/gpu.txt" 2>&1
timeout 180 python3 -m bladeseg validate --arch cuda > "$OUT/validate.txt" 2>&1
echo "validate exit $?" >> "$OUT/validate.txt"
timeout 420 python3 -m bladeseg bench engine --arch cuda --scene paper,deep --precision f64 \
    --replicas 1,16,64 --tile 8 --effects-off '' --steps 1000 --repeats 2 --json \
    > "$OUT/bench.json" 2> "$OUT/bench.log"
echo "bench exit $?" >> "$OUT/bench.log"
tail -n 3 "$OUT/validate.txt" "$OUT/bench.log"
