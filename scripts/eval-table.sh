#!/bin/sh
# Reproduce the README's MountNet table: the three estimators side by side on
# the held-out test drives of models/split.json (and on every drive).
# Usage: scripts/eval-table.sh [DATA_DIR]   (default ../shared/data)
set -eu
DATA=${1:-../shared/data}
BIN=${MOUNTNET:-./target/release/mountnet}
for subset in test val; do
  for est in "classical" "paper" "default"; do
    case $est in
      classical) args="--estimator classical" ;;
      paper) args="--estimator mountnet --model paper" ;;
      default) args="--estimator mountnet --model default" ;;
    esac
    echo "== $subset · $est"
    $BIN eval --data "$DATA" --split models/split.json --subset $subset $args --rotations 5 --seed 1 --out out/eval-$subset/$est --no-plots
  done
done
