#!/bin/sh
# Cross-validation of the default model's early-phase training (docs/history.md,
# "What changed at stop 14"): the 27 training drives of models/split.json in
# 3 folds. For each fold, the default model is trained on the other two
# (early stopping on the usual val drives) with and without --early-s 20
# --item-hop 10, and evaluated on the held-out fold. Test drives are never
# used. About 15 min on 2 cores.
# Usage: scripts/crossval-early.sh [DATA_DIR]   (default ../shared/data)
set -eu
DATA=${1:-../shared/data}
BIN=${MOUNTNET:-./target/release/mountnet}
OUT=${OUT:-out/crossval-early}
mkdir -p "$OUT"
for fold in 0 1 2; do
  python3 - "$fold" "$OUT/fold$fold.json" <<'PY'
import json, sys
fold, path = int(sys.argv[1]), sys.argv[2]
s = json.load(open("models/split.json"))
train = s["train"]
held = [d for i, d in enumerate(train) if i % 3 == fold]
json.dump({"note": f"cross-validation fold {fold} of models/split.json's train drives", "train": [d for d in train if d not in held], "val": s["val"], "test": held}, open(path, "w"), indent=1)
PY
  for variant in anywhere early; do
    case $variant in
      anywhere) extra="" ;;
      early) extra="--early-s 20 --item-hop 10" ;;
    esac
    w="$OUT/fold$fold-$variant.safetensors"
    $BIN train --data "$DATA" --split "$OUT/fold$fold.json" --out "$w" --epochs 12 --max-steps 80 --patience 4 $extra > "$OUT/fold$fold-$variant.train.log" 2>&1
    $BIN eval --data "$DATA" --split "$OUT/fold$fold.json" --subset test --estimator mountnet --weights "$w" --rotations 5 --seed 1 --no-plots --out "$OUT/fold$fold-$variant" > "$OUT/fold$fold-$variant.eval.log" 2>&1
    printf 'fold %s %-8s ' "$fold" "$variant"
    grep -E '^all ' "$OUT/fold$fold-$variant.eval.log" | tr -s ' ' | cut -d'|' -f3,5
  done
  $BIN eval --data "$DATA" --split "$OUT/fold$fold.json" --subset test --estimator classical --rotations 5 --seed 1 --no-plots --out "$OUT/fold$fold-classical" > "$OUT/fold$fold-classical.eval.log" 2>&1
  printf 'fold %s %-8s ' "$fold" classical
  grep -E '^all ' "$OUT/fold$fold-classical.eval.log" | tr -s ' ' | cut -d'|' -f3,5
done
