#!/bin/sh
# Reproduce the README's MountNet table: the three estimators side by side on
# the held-out test drives of models/split.json (and on the val drives), then
# the table's stress rows on test: a reset at the change, the box turned in
# 1 s (seen by the gyro), the box turned in a 10 s gap (unseen), the box
# turned in a 10 s gap while the car stands (unseen; since stop 25), and a
# 0.05 rad/s yaw-rate bias. Every eval also prints its table timed from driving
# off (since stop 26).
# Usage: scripts/eval-table.sh [DATA_DIR]   (default ../shared/data)
set -eu
DATA=${1:-../shared/data}
BIN=${MOUNTNET:-./target/release/mountnet}
args_of() {
  case $1 in
    classical) echo "--estimator classical" ;;
    paper) echo "--estimator mountnet --model paper" ;;
    default) echo "--estimator mountnet --model default" ;;
  esac
}
for subset in test val; do
  for est in classical paper default; do
    echo "== $subset · $est"
    $BIN eval --data "$DATA" --split models/split.json --subset $subset $(args_of $est) --rotations 5 --seed 1 --out out/eval-$subset/$est --no-plots
  done
done
for row in reset turn gap stop bias; do
  case $row in
    reset) extra="--reset-at-change" ;;
    turn) extra="--change-turn-s 1" ;;
    gap) extra="--change-gap-s 10" ;;
    stop) extra="--change-at-stop --change-gap-s 10" ;;
    bias) extra="--gyro-bias 0,0,0.05" ;;
  esac
  for est in classical paper default; do
    echo "== test · $est · $extra"
    $BIN eval --data "$DATA" --split models/split.json --subset test $(args_of $est) $extra --rotations 5 --seed 1 --out out/eval-test-$row/$est --no-plots | grep -E "^all|^mid-drive|^the same timed from driving off"
  done
done
