#!/usr/bin/env bash
# One-shot check on a CUDA machine: gsplat parity tests (pytest -m gpu) and the splat benchmark.
# Usage: bash scripts/gpu_check.sh [OUTDIR]     (needs: pip install -e '.[cuda]')
# Writes OUTDIR/gpu_tests.log, OUTDIR/bench_splat.json and OUTDIR/bench_splat.txt (default: ./gpu_check).
set -uo pipefail
cd "$(dirname "$0")/.."
out="${1:-gpu_check}"
mkdir -p "$out"
python - <<'PY' 2>&1 | tee "$out/env.txt"
import torch
print("torch", torch.__version__, "cuda", torch.version.cuda, "available", torch.cuda.is_available())
if torch.cuda.is_available():
    print("device", torch.cuda.get_device_name(0))
try:
    import gsplat
    print("gsplat", gsplat.__version__)
except Exception as exc:
    print("gsplat import failed:", exc)
PY
python -m pytest -q -m gpu tests/splat -rs 2>&1 | tee "$out/gpu_tests.log"
rc_tests=${PIPESTATUS[0]}
gautoao bench splat --json >"$out/bench_splat.json" 2>"$out/bench_splat.info"
rc_bench=$?
python - "$out" <<'PY'
import json, sys
from gautoao_core.splat.benchmark import format_table
rows = json.load(open(f"{sys.argv[1]}/bench_splat.json"))
info = json.loads(open(f"{sys.argv[1]}/bench_splat.info").read().strip().splitlines()[-1])
txt = format_table(rows, info)
open(f"{sys.argv[1]}/bench_splat.txt", "w").write(txt + "\n")
print(txt)
PY
echo "gpu tests rc=$rc_tests bench rc=$rc_bench"
[ "$rc_tests" -eq 0 ] && [ "$rc_bench" -eq 0 ]
