#!/usr/bin/env bash
# Fetch, on a machine with a package index, the wheels that scripts/gpu_check.sh installs on a GPU
# machine whose Python already has torch, transformers, numba and the rest but not this project's
# pydantic: pydantic and its dependencies (typing-extensions too, which pydantic-core needs recent), for CPython 3.12 on x86-64 Linux, into .device/whl
# (git-ignored; name .device in the device tool's carry so that it travels with the checkout).
# Usage: bash scripts/device_wheels.sh [PYTHON_VERSION]   (default 3.12)
set -euo pipefail
cd "$(dirname "$0")/.."
py="${1:-3.12}"
mkdir -p .device/whl
python3 -m pip download -q --no-deps --only-binary=:all: --python-version "$py" --implementation cp \
  --platform manylinux_2_28_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
  -d .device/whl "pydantic>=2.5" pydantic-core typing-inspection annotated-types typing-extensions
# pydantic pins one pydantic-core version; keep only that one
python3 - <<'PY'
import re, zipfile
from pathlib import Path
whl = Path(".device/whl")
pyd = max(whl.glob("pydantic-[0-9]*.whl"), key=lambda p: p.stat().st_mtime)
meta = zipfile.ZipFile(pyd).read(next(n for n in zipfile.ZipFile(pyd).namelist() if n.endswith("METADATA"))).decode()
want = re.search(r"Requires-Dist: pydantic-core==([\d.]+)", meta).group(1)
for p in whl.glob("pydantic_core-*.whl"):
    if not p.name.startswith(f"pydantic_core-{want}-"):
        p.unlink()
print("wheels:", ", ".join(sorted(p.name for p in whl.glob("*.whl"))))
PY
