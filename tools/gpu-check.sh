#!/usr/bin/env bash
# The GPU check of morph in two steps, for a CUDA machine without network access.
#
#   tools/gpu-check.sh prepare [DIR]   here (PyPI reachable): wheels of morph, its plugins and every
#                                      non-torch dependency (the versions of this environment), the
#                                      built body prior, and this script, into DIR (default gpu-check/)
#   DIR/gpu-check.sh run [DIR]         there (torch with CUDA installed, no network): a venv on top of
#                                      the machine's torch, installed from DIR only, then
#                                      `morph bench --device cuda --json DIR/bench-cuda.json`
#
# Copy DIR to the GPU machine (scp -r / rsync). The wheels match this Python (major.minor) and
# Linux x86-64; for another Python set PYTHON_VERSION=3.12 when preparing (binary wheels only).
# torch, triton and the nvidia-* libraries are never downloaded: the GPU machine's own are used.
# (pytest is: the benchmarks use morph.testing's weight-free plugins, and morph.testing imports it.)
# BENCH_ARGS adds arguments to the bench, e.g. BENCH_ARGS="--quick" or "recipe checks".
set -euo pipefail

mode=${1:-}
dir=$(realpath -m "${2:-gpu-check}")
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)

prepare() {
    local root
    root=$(cd "$here/.." && pwd)
    mkdir -p "$dir/wheels" "$dir/cache/priors"
    python -m pip freeze --exclude-editable \
        | grep -viE '^(torch|torchvision|torchaudio|triton|nvidia-[a-z0-9-]+)==' \
        | grep -vE '^(#|-e )' >"$dir/requirements.txt"
    local target=()
    if [[ -n "${PYTHON_VERSION:-}" ]]; then
        target=(--only-binary=:all: --python-version "$PYTHON_VERSION" --platform manylinux2014_x86_64
                --platform manylinux_2_17_x86_64 --platform manylinux_2_28_x86_64 --platform linux_x86_64)
        python -m pip download --no-deps "${target[@]}" -r "$dir/requirements.txt" -d "$dir/wheels"
    else
        python -m pip wheel --no-deps -r "$dir/requirements.txt" -w "$dir/wheels"
    fi
    # the project itself: pure-Python wheels, valid for any Python >= 3.10
    for package in "$root" "$root/plugins/renderers" "$root/plugins/priors_body" "$root/plugins/diffusion" \
                   "$root/plugins/metrics" "$root/plugins/priors_ictface"; do
        [[ -f "$package/pyproject.toml" ]] || continue
        local had_build=0
        [[ -e "$package/build" ]] && had_build=1
        python -m pip wheel --no-deps --no-build-isolation "$package" -w "$dir/wheels"
        (( had_build )) || rm -rf "$package/build"  # setuptools' scratch folder, not ours to keep
    done
    # the default body prior: building it needs anny's MakeHuman data from the network
    local cache=${MORPH_CACHE_DIR:-$HOME/.cache/morph}
    cp -v "$cache"/priors/body-n500-k100-*.safetensors "$dir/cache/priors/" 2>/dev/null \
        || echo "note: no built body prior in $cache/priors (run 'morph prior build body' first); the recipe" \
                "will then use the tiny test prior and say so" >&2
    cp "$here/gpu-check.sh" "$dir/gpu-check.sh"
    chmod +x "$dir/gpu-check.sh"
    echo "prepared $dir ($(du -sh "$dir" | cut -f1)); on the GPU machine: $dir/gpu-check.sh run $dir"
}

run() {
    python - <<'PY'
import sys
try:
    import torch
except ImportError:
    sys.exit("gpu-check: this Python has no torch; install a CUDA build of torch first (pip install torch)")
if not torch.cuda.is_available():
    sys.exit(f"gpu-check: torch {torch.__version__} sees no CUDA device (built for CUDA {torch.version.cuda})")
print(f"gpu-check: torch {torch.__version__}, CUDA {torch.version.cuda}, {torch.cuda.get_device_name()}")
PY
    local venv="$dir/venv"
    [[ -x "$venv/bin/python" ]] || python -m venv --system-site-packages "$venv"
    "$venv/bin/python" -m pip install --no-index --find-links "$dir/wheels" --no-deps -r "$dir/requirements.txt"
    "$venv/bin/python" -m pip install --no-index --find-links "$dir/wheels" --no-deps \
        morph morph-renderers morph-body morph-diffusion morph-metrics morph-ictface
    "$venv/bin/python" -m pip check || true  # torch comes from the system: report, do not stop
    nvidia-smi >"$dir/nvidia-smi.txt" 2>&1 || true
    export MORPH_CACHE_DIR="$dir/cache" HF_HUB_OFFLINE=1 TRANSFORMERS_OFFLINE=1 HF_HUB_DISABLE_TELEMETRY=1
    # shellcheck disable=SC2086
    "$venv/bin/morph" bench --device cuda --json "$dir/bench-cuda.json" ${BENCH_ARGS:-} >"$dir/bench-cuda.log"
    echo "gpu-check: results in $dir/bench-cuda.json (log: $dir/bench-cuda.log)"
}

case "$mode" in
    prepare) prepare ;;
    run) run ;;
    *) echo "usage: $0 prepare [DIR] | run [DIR]" >&2; exit 2 ;;
esac
