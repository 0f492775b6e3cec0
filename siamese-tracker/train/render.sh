#!/bin/bash
# Renders the training (seeds 1000-1015) and validation (1900-1903) recordings into $R.
# Usage: R=/tmp/tend-siamrpn/rec bash render.sh   (after `cargo build --release -p skill`)
# training recordings: seeds 1000-1015, validation: 1900-1903
T=${T:-$(cd "$(dirname "$0")/../.." && pwd)/target/release/tend}
R=${R:-/tmp/tend-siamrpn/rec}
P=(approach pan lost-and-found distractors)
for i in $(seq 0 15); do s=$((1000+i)); p=${P[$((i%4))]}; m=$((3+i%3));
  [ -f $R/train_$s/truth.json ] || nice -n 10 $T sim record --seed $s --out $R/train_$s --preset $p --format frames --seconds 20 --fps 10 --size 960x540 --machines $m --threads 1 >/dev/null
done
for i in 0 1 2 3; do s=$((1900+i)); p=${P[$(( (i+3)%4 ))]};
  [ -f $R/val_$s/truth.json ] || nice -n 10 $T sim record --seed $s --out $R/val_$s --preset $p --format frames --seconds 10 --fps 30 --size 960x540 --machines 4 --threads 1 >/dev/null
done
echo RENDER DONE
