#!/usr/bin/env bash
# The recipe of models/sileane_bunny: a bunny model trained only on
# pprnet-generated bulk heaps, then scored on Siléane's own piles.
#
#   scripts/train_sileane_bunny.sh [DATA_DIR] [WORK_DIR]
#
# DATA_DIR (default ../shared/data) holds Siléane's bunny mesh
# (meshes/SileaneBunny.obj), its poseutils and camera
# (sileane-bunny-sample/poseutils.json, sileane-camera_params.txt): they give
# the object and the camera of the generated heaps. Siléane's ground-truth
# piles (sileane-bunny-sample/gt) are the TEST set: nothing here reads them
# before the final `pprnet benchmark sileane`.
#
# Stages (STAGE=all | data | train | benchmark): generate bulk heaps of up to
# 80 bunnies with Siléane's camera and the fitted structured-light sensor
# (training seed 21, validation seed 22; no generated test set), train the
# fast preset with the empty-bin crop (resuming WORK_DIR/run when it holds a
# checkpoint, else from INIT_FROM's weights when given), copy the best
# checkpoint to models/sileane_bunny/, then run the benchmark.
# Knobs as in scripts/train_model.sh (TRAIN_SCENES, EPOCHS, LR, ...), plus
# PHYSICS (generate --physics; default concavity=0.02,hull_vertices=32,hz=120:
# a coarser collision shape and time step, ~10x cheaper physics than the
# defaults for this 22 cm part, docs/sim.md) and SEEDS (benchmark noise seeds).
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=${1:-../shared/data}
WORK=${2:-work/sileane_bunny}
BIN=${PPRNET_BIN:-build/pprnet}
STAGE=${STAGE:-all}
PHYSICS=${PHYSICS:-concavity=0.02,hull_vertices=32,hz=120}
SEEDS=${SEEDS:-3}
for f in meshes/SileaneBunny.obj sileane-bunny-sample/poseutils.json sileane-camera_params.txt; do
  [ -f "$DATA/$f" ] || { echo "train_sileane_bunny: $DATA/$f not found" >&2; exit 1; }
done
export OBJECT_FLAGS="--mesh $DATA/meshes/SileaneBunny.obj --poseutils $DATA/sileane-bunny-sample/poseutils.json --camera $DATA/sileane-camera_params.txt --physics $PHYSICS"
export TRAIN_SCENES=${TRAIN_SCENES:-480} VAL_SCENES=${VAL_SCENES:-80} TEST_SCENES=0
export MAX_INSTANCES=${MAX_INSTANCES:-80} TRAIN_SEED=${TRAIN_SEED:-21} VAL_SEED=${VAL_SEED:-22}
export EPOCHS=${EPOCHS:-20} DECAY_EPOCHS=${DECAY_EPOCHS:-6}
for s in data train; do
  if [ "$STAGE" = all ] || [ "$STAGE" = $s ]; then
    STAGE=$s scripts/train_model.sh sileane_bunny "$WORK"
  fi
done
if [ "$STAGE" = all ] || [ "$STAGE" = benchmark ]; then
  "$BIN" benchmark sileane --data "$DATA" --model models/sileane_bunny/model.ckpt \
    --out "$WORK/benchmark" --seeds "$SEEDS" --json > models/sileane_bunny/benchmark.json.tmp
  mv models/sileane_bunny/benchmark.json.tmp models/sileane_bunny/benchmark.json
  cp "$WORK/benchmark/table.md" models/sileane_bunny/benchmark.md
  cat models/sileane_bunny/benchmark.md
fi
