#!/usr/bin/env bash
# The crowd benchmark (`rotjax bench`) on an NVIDIA GPU, at every size, in a fresh
# virtual environment with a CUDA build of jax (the PyPI wheels `jax[cuda12]`, which bring
# their own CUDA libraries; only the NVIDIA driver must be installed).
#
#   bash benchmarks/gpu.sh [OUT_DIR]      (default OUT_DIR: bench-gpu)
#
# Writes OUT_DIR/crowd.json (the rows, as `rotjax bench --json`), OUT_DIR/crowd.md (the
# table), OUT_DIR/crowd.png when matplotlib installs, and OUT_DIR/device.txt (nvidia-smi).
# About 5 minutes after the install: each row times 50 frames; scipy runs to 1 000
# characters only (a loop over bones on the host). A run is refused past 8 minutes.
# Without network access, point ROTJAX_GPU_WHEELS at a directory holding the wheels
# (pip's --find-links, --no-index).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-bench-gpu}
venv=${ROTJAX_GPU_VENV:-.gpu-venv}
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/device.txt"

rm -rf "$venv"
python3 -m venv "$venv"
# shellcheck disable=SC1091
. "$venv/bin/activate"
pip_args=(-q)
if [[ -n "${ROTJAX_GPU_WHEELS:-}" ]]; then
    pip_args+=(--no-index --find-links "$ROTJAX_GPU_WHEELS")
fi
python -m pip install "${pip_args[@]}" --upgrade pip
python -m pip install "${pip_args[@]}" -e . "jax[cuda12]"
python -m pip install "${pip_args[@]}" scipy matplotlib || true  # peers and the plot
python -m pip install "${pip_args[@]}" jaxlie || true  # the jaxlie path, when available
python - <<'EOF'
import jax
assert jax.default_backend() == "gpu", f"no GPU backend: {jax.devices()}"
print("devices:", jax.devices())
EOF
plot=()
if python -c "import matplotlib" 2>/dev/null; then
    plot=(--plot "$out")
fi
timeout 480 rotjax bench --json "$out/crowd.json" "${plot[@]}" | tee "$out/crowd.md"
