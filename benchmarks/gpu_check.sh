#!/usr/bin/env bash
# The GPU check on a bare machine, in one command: set up Python, then run benchmarks/gpu_check.py.
#
#   bash benchmarks/gpu_check.sh [gpu_check.py options, e.g. --budget 330 --sections correctness speed]
#
# Set-up, timed apart from the checks: a Python (${PYTHON:-python3}) whose PyTorch sees a CUDA device and
# that has the package's dependencies is used as it is, with the package from src/; otherwise the
# virtual environment .venv-gpu-check is reused, or made with torch==2.14.1 torchvision==0.29.1 and
# `pip install -e ".[export]"` from the package registry. Where onnxruntime has no CUDA provider,
# onnxruntime-gpu is tried into .venv-gpu-check/ort (a failure is reported, not fatal).
# With `--device cpu` among the options no CUDA is asked for (e.g. `--smoke --device cpu`).
# Results go to $OUT, else benchmarks/gpu_check: gpu_check.json, gpu_check.md, setup.log, run.log.
# The checks are stopped after ${GPU_CHECK_TIMEOUT:-480} s in all (their own budget, --budget, is 330 s).
# The exit status is gpu_check.py's: 1 when a correctness check failed (124 when stopped, 3 set-up failed).
set -uo pipefail
cd "$(dirname "$0")/.."
OUT_DIR="${OUT:-benchmarks/gpu_check}"
mkdir -p "$OUT_DIR"
SETUP_LOG="$OUT_DIR/setup.log"
: >"$SETUP_LOG"
START_NS=$(date +%s%N)
VENV=.venv-gpu-check
NEED_CUDA=1
PREVIOUS=
for ARG in "$@"; do
    if [ "$PREVIOUS" = "--device" ] && [ "$ARG" = "cpu" ]; then NEED_CUDA=0; fi
    PREVIOUS=$ARG
done
DEPS='import sys, torch, torchvision, cv2, safetensors, yaml, tqdm, scipy, matplotlib'
if [ "$NEED_CUDA" = 1 ]; then DEPS="$DEPS; assert torch.cuda.is_available(), 'PyTorch sees no CUDA device'"; fi
DEPS="$DEPS; print(sys.executable, 'torch', torch.__version__)"

log() { echo "[gpu_check.sh] $*" | tee -a "$SETUP_LOG" >&2; }

PY="${PYTHON:-python3}"
if FOUND=$("$PY" -c "$DEPS" 2>>"$SETUP_LOG"); then
    NOTE="existing Python: $FOUND"
elif [ -x "$VENV/bin/python" ] && "$VENV/bin/python" -c "$DEPS" >>"$SETUP_LOG" 2>&1; then
    PY="$VENV/bin/python"
    NOTE="reused $VENV"
else
    log "no Python with PyTorch (on CUDA) and the package's dependencies: creating $VENV"
    python3 -m venv "$VENV" >>"$SETUP_LOG" 2>&1 \
        && "$VENV/bin/pip" install -q torch==2.14.1 torchvision==0.29.1 >>"$SETUP_LOG" 2>&1 \
        && "$VENV/bin/pip" install -q -e ".[export]" >>"$SETUP_LOG" 2>&1 \
        || { log "set-up failed, see $SETUP_LOG"; exit 3; }
    PY="$VENV/bin/python"
    NOTE="new $VENV with torch==2.14.1"
fi
export PYTHONPATH="$PWD/src${PYTHONPATH:+:$PYTHONPATH}"

if [ "$NEED_CUDA" = 1 ] \
    && ! "$PY" -c 'import onnxruntime as o; assert "CUDAExecutionProvider" in o.get_available_providers()' 2>/dev/null; then
    if timeout 60 "$PY" -m pip install -q --no-deps --retries 0 --timeout 10 --target "$VENV/ort" onnxruntime-gpu \
        >>"$SETUP_LOG" 2>&1; then
        export PYTHONPATH="$PWD/$VENV/ort:$PYTHONPATH"
        NOTE="$NOTE; onnxruntime-gpu installed"
    else
        NOTE="$NOTE; onnxruntime-gpu not installed (see setup.log)"
    fi
fi
SETUP_MS=$(( ($(date +%s%N) - START_NS) / 1000000 ))
SETUP_S=$(printf '%d.%03d' $((SETUP_MS / 1000)) $((SETUP_MS % 1000)))
log "set-up took ${SETUP_S} s: $NOTE"

timeout --kill-after=20 "${GPU_CHECK_TIMEOUT:-480}" \
    "$PY" benchmarks/gpu_check.py --out "$OUT_DIR" --setup-seconds "$SETUP_S" --setup-note "$NOTE" "$@" 2>&1 \
    | tee "$OUT_DIR/run.log"
exit "${PIPESTATUS[0]}"
