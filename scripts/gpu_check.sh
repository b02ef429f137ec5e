#!/usr/bin/env bash
# Training on a GPU machine, briefly: the step speed per phase (benchmarks/train_speed.py), a short
# CUDA training run, and a torchrun run on every visible GPU; prints pairs/s and whether bf16
# autocast was used. Run from the repository root after `make setup`:
#
#   scripts/gpu_check.sh                  # results under ${OUT:-artifacts/gpu_check}
#   STEPS=200 BATCH=64 scripts/gpu_check.sh
#
# Exits non-zero if there is no CUDA device or a run fails.
set -euo pipefail
case ${1:-} in -h | --help) sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; exit 0 ;; esac

PY=${PY:-.venv/bin/python}
OUT=${OUT:-artifacts/gpu_check}
STEPS=${STEPS:-40}
BATCH=${BATCH:-32}
WORKERS=${WORKERS:-4}
PRESET=${PRESET:-vitn}
mkdir -p "$OUT"

if ! "$PY" -c 'import sys, torch; sys.exit(0 if torch.cuda.is_available() else 1)'; then
    echo "gpu_check: torch sees no CUDA device (torch $("$PY" -c 'import torch; print(torch.__version__)')); run this on a GPU machine" >&2
    exit 2
fi
NGPU=$("$PY" -c 'import torch; print(torch.cuda.device_count())')
"$PY" -c 'import torch; [print(f"gpu {i}: {torch.cuda.get_device_name(i)}, bf16 {torch.cuda.is_bf16_supported()}") for i in range(torch.cuda.device_count())]'

echo "== step speed per phase ($PRESET and vitb, batch $BATCH, fp32 optimizer step on a fixed batch)"
"$PY" benchmarks/train_speed.py --device cuda --presets "$PRESET" vitb --batch "$BATCH" --steps 5 | tee "$OUT/train_speed.txt"

summary() {  # the training record of a final checkpoint, in one line
    "$PY" - "$1" <<'PYEOF'
import sys, torch
r = torch.load(sys.argv[1], map_location="cpu", weights_only=False)["training"]
print(f"{sys.argv[1]}: {r['steps']} steps, {r['samples']} pairs, {r['samples_per_s']:.1f} pairs/s, ranks {r['ranks']}, "
      f"device {r['device']}, autocast {r['autocast'] or 'off'} (bf16 used: {r['autocast'] == 'bfloat16'})")
PYEOF
}

COMMON=(--preset "$PRESET" --device cuda --steps "$STEPS" --batch "$BATCH" --workers "$WORKERS"
        --val-sequences 1 --val-minutes 0 --warmup 5)

echo "== one GPU, $STEPS steps"
"$PY" -m ftedge.train "${COMMON[@]}" --out "$OUT/one" --final "$OUT/one/final.pt"
summary "$OUT/one/final.pt"

echo "== torchrun on $NGPU GPU(s), $STEPS steps, batch $BATCH per GPU"
"$PY" -m torch.distributed.run --standalone --nproc_per_node "$NGPU" -m ftedge.train "${COMMON[@]}" \
    --out "$OUT/ddp" --final "$OUT/ddp/final.pt"
summary "$OUT/ddp/final.pt"
