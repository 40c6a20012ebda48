#!/usr/bin/env bash
# The one device session of issue 16 (the JAX engine on a GPU), in ~9 minutes:
# install, the correctness tests with JAX on the GPU, the step benchmark, and
# `bullseye run --preset paper --backend gpu` end to end. Everything lands in $OUT.
#
# Usage (repository root, on the GPU machine): OUT=/some/dir bash benchmarks/device_check.sh
# A CPU dry run of the script itself, leaving the installed package alone:
#   INSTALL=0 SIZES="32 64" FULL=32 PRESET=tiny PYTHONPATH=$PWD/src bash benchmarks/device_check.sh
# The device image's preinstalled CUDA JAX is used (elsewhere: pip install "jax[cuda13]").
set -u
SIZES=${SIZES:-128 256 512}
FULL=${FULL:-256}
PRESET=${PRESET:-paper}
INSTALL=${INSTALL:-1}
OUT=${OUT:-$PWD/device_check_out}
mkdir -p "$OUT"
ROOT=$PWD
stamp() { echo "== $(date +%T) $*" | tee -a "$OUT/summary.txt"; }

stamp "environment"
{
    nvidia-smi || true
    python -c "import jax; print('jax', jax.__version__, jax.devices())"
    python -m pip list 2>/dev/null | grep -iE "^(jax|jaxlib|jax-cuda|numpy|scipy|numba|h5py|matplotlib|pmwd) "
    nproc
} > "$OUT/env.txt" 2>&1
tail -n 3 "$OUT/env.txt" >> "$OUT/summary.txt"

if [ "$INSTALL" = 1 ]; then
    stamp "install"
    python -m pip install --no-deps --no-index -e . > "$OUT/install.txt" 2>&1
    tail -n 1 "$OUT/install.txt" >> "$OUT/summary.txt"
fi

# The tests compare the JAX engine, on the GPU, with the CPU engine; the first
# import also compiles the numba kernels (about a minute).
stamp "tests/sim/test_jax_engine.py"
timeout 170 python -m pytest -q -p no:cacheprovider tests/sim/test_jax_engine.py \
    > "$OUT/tests.txt" 2>&1
echo "exit $?" >> "$OUT/tests.txt"
tail -n 3 "$OUT/tests.txt" >> "$OUT/summary.txt"

stamp "benchmarks/gpu_step.py"
timeout 200 python benchmarks/gpu_step.py --sizes $SIZES --full "$FULL" --pmwd \
    --json "$OUT/gpu_step.json" > "$OUT/gpu_step.txt" 2>&1
echo "exit $?" >> "$OUT/gpu_step.txt"
cat "$OUT/gpu_step.txt" >> "$OUT/summary.txt"

stamp "bullseye run --preset $PRESET --backend gpu"
RUN=$(mktemp -d)
cd "$RUN"
start=$(date +%s.%N)
timeout 190 bullseye run --preset "$PRESET" --backend gpu --out paper > "$OUT/run_paper.txt" 2>&1
status=$?
end=$(date +%s.%N)
cd "$ROOT"
echo "exit $status, wall $(python -c "print(round($end - $start, 1))") s" \
    | tee -a "$OUT/run_paper.txt" >> "$OUT/summary.txt"
cp "$RUN/paper/manifest.json" "$OUT/" 2>/dev/null || true
python - "$RUN/paper" >> "$OUT/summary.txt" 2>&1 <<'PY' || true
import json, sys
from pathlib import Path

m = json.loads((Path(sys.argv[1]) / "manifest.json").read_text())
print("wall_seconds", m.get("wall_seconds"))
for name, stage in m.get("stages", {}).items():
    print(f"  {name}: {stage}")
PY
stamp "done"
