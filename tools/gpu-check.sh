#!/usr/bin/env bash
# The GPU check of morph in two steps, for a CUDA machine without network access.
#
#   tools/gpu-check.sh prepare [DIR] [--have FILE] [--full] [--python 3.12] [--without NAME] [--no-gl]
#       here (PyPI reachable): into DIR (default gpu-check/) the wheels the target lacks, morph and its
#       plugins as wheels, the built body prior (xz, lossless), this script and kit.json; prints the
#       kit's size (at most 60 MiB unless --full). The target is the CUDA image of
#       tools/cuda-image-packages.txt unless --have names another machine's list (`pip freeze` there).
#       --full carries every dependency of the closure (a machine with nothing but torch), as a
#       pip-freeze of this environment would. --no-gl leaves out the EGL/GL loader .debs (libglvnd).
#   DIR/gpu-check.sh run [DIR] [--device cuda|cpu] [--budget-s 300] [--out FILE] [--tiny] [--tasks a,b]
#       there (torch installed, no network): installs the kit into DIR/venv on top of the Python that
#       holds torch (`PYTHON`, default python3; nothing outside DIR is changed), unpacks the prior,
#       then `python -m morph.bench.gpu_check`: every bench suite for the device, the CUDA checks, a
#       50-step tiny-model `morph run` and its validators, each time-boxed, into one JSON (--out,
#       default DIR/gpu-check.json; rewritten after every task, so a cut-off check keeps its results).
#       --device cpu --tiny is the dry run of the same path on any machine.
set -euo pipefail

mode=${1:-}
shift || true
dir=gpu-check
if [[ $# -gt 0 && $1 != --* ]]; then dir=$1; shift; fi
dir=$(realpath -m "$dir")
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)

prepare_full() {  # every non-torch package of this environment at its version (the check's old kit)
    local root=$1
    mkdir -p "$dir/wheels"
    python -m pip freeze --exclude-editable \
        | grep -viE '^(torch|torchvision|torchaudio|triton|nvidia-[a-z0-9-]+)==' \
        | grep -vE '^(#|-e )' >"$dir/requirements.txt"
    python -m pip download --no-deps --only-binary=:all: --python-version "$python_version" \
        --platform manylinux2014_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux_2_28_x86_64 \
        --platform linux_x86_64 -r "$dir/requirements.txt" -d "$dir/wheels"
}

gl_debs() {  # libglvnd's EGL/GL loaders (NVIDIA's EGL driver plugs into them), unpacked there only if missing
    command -v apt-get >/dev/null || { echo "note: no apt-get here: the kit carries no GL loaders" >&2; return; }
    local lists=/tmp/morph-gpu-check-apt o
    mkdir -p "$dir/gl" "$lists/partial"
    o=(-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 "-oDir::State::Lists=$lists")
    if apt-get "${o[@]}" -qq update >/dev/null 2>&1 && (cd "$dir/gl" && apt-get "${o[@]}" -qq download \
            libegl1 libglvnd0 libgl1 libglx0 libopengl0 libgles2 >/dev/null 2>&1); then
        return
    fi
    echo "note: apt-get could not download the GL loaders; the moderngl check may fall back to llvmpipe" >&2
    rm -rf "$dir/gl"
}

prepare() {
    local root args=() full=0 gl=1
    root=$(cd "$here/.." && pwd)
    python_version=3.12
    while [[ $# -gt 0 ]]; do
        case $1 in
            --full) full=1; args+=(--full) ;;
            --no-gl) gl=0 ;;
            --python) python_version=$2; args+=(--python "$2"); shift ;;
            --have|--without|--prior|--budget-mib) args+=("$1" "$2"); shift ;;
            *) echo "gpu-check.sh prepare: unknown option $1" >&2; exit 2 ;;
        esac
        shift
    done
    [[ -e "$dir" ]] && { echo "gpu-check.sh prepare: $dir exists; remove it or name another folder" >&2; exit 2; }
    mkdir -p "$dir"
    (( gl )) && gl_debs
    (( full )) && prepare_full "$root"
    python "$here/gpu_kit.py" "$dir" "${args[@]}"
    echo "on the GPU machine: $(basename "$dir")/gpu-check.sh run $(basename "$dir")"
}

run() {
    local device=cuda py=${PYTHON:-python3} out="" checker=()
    while [[ $# -gt 0 ]]; do
        case $1 in
            --device) device=$2; checker+=(--device "$2"); shift ;;
            --out) out=$2; shift ;;
            --budget-s|--tasks|--run-option) checker+=("$1" "$2"); shift ;;
            --tiny) checker+=(--tiny) ;;
            *) echo "gpu-check.sh run: unknown option $1" >&2; exit 2 ;;
        esac
        shift
    done
    out=$(realpath -m "${out:-$dir/gpu-check.json}")
    DEVICE=$device KIT=$dir "$py" - <<'PY'
import json, os, sys
try:
    import torch
except ImportError:
    sys.exit("gpu-check: this Python has no torch; run with PYTHON=/path/to/python that has it")
kit = os.path.join(os.environ["KIT"], "kit.json")
if os.path.isfile(kit):
    wanted = json.load(open(kit))["python"]
    if wanted != "%d.%d" % sys.version_info[:2]:
        sys.exit(f"gpu-check: the kit was prepared for Python {wanted}, this is {sys.version.split()[0]}; "
                 f"prepare it again with --python {sys.version_info[0]}.{sys.version_info[1]}")
if os.environ["DEVICE"] == "cuda" and not torch.cuda.is_available():
    sys.exit(f"gpu-check: torch {torch.__version__} sees no CUDA device (built for CUDA {torch.version.cuda})")
print(f"gpu-check: torch {torch.__version__}, CUDA {torch.version.cuda}, "
      f"{torch.cuda.get_device_name() if torch.cuda.is_available() else 'no GPU'}")
PY
    # a venv that sees the host's packages (torch and the rest) through a .pth file: pip installs only
    # the kit into it, resolving against the host's packages; the host stays as it was
    local venv=$dir/venv started=$SECONDS
    if [[ ! -x $venv/bin/python ]]; then
        "$py" -m venv --without-pip "$venv"
        "$py" -c 'import site; print("\n".join(site.getsitepackages()))' \
            >"$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/host-site-packages.pth"
    fi
    local pip=("$venv/bin/python" -m pip --disable-pip-version-check -q install --no-index --find-links "$dir/wheels"
               --no-cache-dir --no-compile)
    [[ -s $dir/requirements.txt ]] && "${pip[@]}" -r "$dir/requirements.txt"
    "${pip[@]}" --no-deps morph morph-renderers morph-body morph-diffusion morph-metrics morph-ictface
    "$venv/bin/python" -m pip --disable-pip-version-check check >"$dir/pip-check.txt" 2>&1 || true
    echo "gpu-check: installed in $((SECONDS - started)) s ($(wc -l <"$dir/pip-check.txt") line(s) of pip check)"
    local packed
    for packed in "$dir"/cache/priors/*.xz; do
        [[ -e $packed && ! -e ${packed%.xz} ]] || continue
        "$venv/bin/python" -c 'import lzma, shutil, sys
with lzma.open(sys.argv[1]) as src, open(sys.argv[2] + ".part", "wb") as dst: shutil.copyfileobj(src, dst, 1 << 20)' \
            "$packed" "${packed%.xz}"
        mv "${packed%.xz}.part" "${packed%.xz}"
    done
    if compgen -G "$dir/gl/*.deb" >/dev/null && ! ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1 '; then
        local deb
        for deb in "$dir"/gl/*.deb; do dpkg-deb -x "$deb" "$dir/gl/root"; done
        export LD_LIBRARY_PATH=$dir/gl/root/usr/lib/x86_64-linux-gnu${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
    fi
    local vendor
    for vendor in /usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json /usr/share/glvnd/egl_vendor.d/10_nvidia.json \
                  /etc/glvnd/egl_vendor.d/10_nvidia.json; do
        if [[ -z ${__EGL_VENDOR_LIBRARY_FILENAMES:-} && -f $vendor ]]; then export __EGL_VENDOR_LIBRARY_FILENAMES=$vendor; fi
    done
    export MORPH_CACHE_DIR=$dir/cache HF_HUB_OFFLINE=1 TRANSFORMERS_OFFLINE=1 HF_HUB_DISABLE_TELEMETRY=1 \
        PYTHONUNBUFFERED=1 PYTHONPATH=
    "$venv/bin/python" -m morph.bench.gpu_check "${checker[@]}" --out "$out" --work "$dir/work" --kit "$dir"
}

case "$mode" in
    prepare) prepare "$@" ;;
    run) run "$@" ;;
    *) echo "usage: $0 prepare [DIR] [options] | run [DIR] [options]" >&2; exit 2 ;;
esac
