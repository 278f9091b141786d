#!/bin/sh
# Reproduce the table of the paper's network at longer input (docs/estimator-notes.md)
# windows (its Fig. 10): the shipped 5 s paper model and the 10, 20 and 40 s
# weights in models/, on the validation and the held-out test drives.
# Usage: scripts/eval-windows.sh [DATA_DIR]   (default ../shared/data)
set -eu
DATA=${1:-../shared/data}
BIN=${MOUNTNET:-./target/release/mountnet}
for subset in val test; do
  for w in 5 10 20 40; do
    if [ "$w" = 5 ]; then weights=""; else weights="--weights models/mountnet-paper-${w}s.safetensors"; fi
    echo "== $subset · paper model, ${w} s window"
    $BIN eval --data "$DATA" --split models/split.json --subset $subset --estimator mountnet --model paper $weights --rotations 5 --seed 1 --out out/eval-windows/$subset-${w}s --no-plots
  done
done
