#!/usr/bin/env bash
# The recipe of a shipped model: one command per part.
#
#   scripts/train_model.sh PART [WORK_DIR]
#
# generates a training, a validation and a held-out test set of PART's bulk
# heaps (`--pile bulk`, structured-light sensor, per-cycle empty-bin
# captures; distinct seeds), writes their statistics (pprnet dataset stats),
# trains the `fast` preset with the crop a user has (the empty bin, a share
# of scenes uncropped; resuming when WORK_DIR/run already holds a checkpoint,
# starting from INIT_FROM's weights otherwise when given), copies the best
# checkpoint to models/PART/model.ckpt and evaluates it on the test set with
# `pprnet eval` (Siléane protocol), with and without ICP, for each crop:
#   empty-bin (the headline), none, and oracle-segmentation (the ground-truth
#   mask: an ABLATION, no user has it) → models/PART/eval.json.
#   STAGE=data scripts/train_model.sh PART; STAGE=eval scripts/train_model.sh PART
# re-evaluate the shipped model without training; STAGE=baseline runs the PPF
# baseline on the same test set with the same crop (models/PART/eval-ppf.json);
# STAGE=latency times it (models/PART/latency.json).
#
# Every knob is an environment variable (defaults = the shipped models' recipe):
#   TRAIN_SCENES=1200 VAL_SCENES=60 TEST_SCENES=120 MAX_INSTANCES=60 PILE=bulk
#   TRAIN_SEED=11 VAL_SEED=12 TEST_SEED=13   (seeds never used by another set)
#   EPOCHS=12 DECAY_EPOCHS=4 LR=5e-4 BATCH=8 THREADS=0 WORKERS=1 INIT_FROM=
#   CROP=empty-bin UNCROPPED=0.25
#   STAGE=all | data | train | eval | baseline | latency  (all = data, train, eval)
#   MODEL=models/PART/model.ckpt        (the model the eval stage evaluates)
#   PPRNET_BIN=build/pprnet
#   OBJECT_FLAGS="--part PART"   what generate is given as the object (and camera);
#     for your own mesh, e.g. OBJECT_FLAGS="--mesh part.stl --units mm --symmetry
#     cyclic:6:z" with PART any name for the model's folder (docs/training.md);
#     the Siléane bunny: scripts/train_sileane_bunny.sh.
#   PRESET=fast                  the network preset (fast | paper)
#   TEST_SCENES=0                no generated test set (e.g. when the test set is another's)
#   GEN_THREADS=0                generate's worker threads (0: all cores)
set -euo pipefail
cd "$(dirname "$0")/.."
PART=${1:?usage: scripts/train_model.sh PART [WORK_DIR]}
WORK=${2:-work/$PART}
BIN=${PPRNET_BIN:-build/pprnet}
TRAIN_SCENES=${TRAIN_SCENES:-1200}
VAL_SCENES=${VAL_SCENES:-60}
TEST_SCENES=${TEST_SCENES:-120}
MAX_INSTANCES=${MAX_INSTANCES:-60}
PILE=${PILE:-bulk}
TRAIN_SEED=${TRAIN_SEED:-11}
VAL_SEED=${VAL_SEED:-12}
TEST_SEED=${TEST_SEED:-13}
EPOCHS=${EPOCHS:-12}
DECAY_EPOCHS=${DECAY_EPOCHS:-4}
LR=${LR:-5e-4}
BATCH=${BATCH:-8}
THREADS=${THREADS:-0}
WORKERS=${WORKERS:-1}
INIT_FROM=${INIT_FROM:-}
CROP=${CROP:-empty-bin}
UNCROPPED=${UNCROPPED:-0.25}
STAGE=${STAGE:-all}
OBJECT_FLAGS=${OBJECT_FLAGS:---part $PART}
PRESET=${PRESET:-fast}
GEN_THREADS=${GEN_THREADS:-0}
MODEL_DIR=models/$PART
MODEL=${MODEL:-$MODEL_DIR/model.ckpt}
[ -x "$BIN" ] || { echo "train_model: $BIN not found; run scripts/setup.sh first" >&2; exit 1; }
mkdir -p "$WORK" "$MODEL_DIR"

gen() {  # NAME SCENES SEED
  local dir="$WORK/$1"
  if [ -f "$dir/.complete-$2-$3" ]; then
    echo "train_model: $dir already holds $2 scenes (seed $3)"
    return
  fi
  # shellcheck disable=SC2086  # OBJECT_FLAGS is a list of arguments
  "$BIN" generate $OBJECT_FLAGS --pile "$PILE" --out "$dir" --scenes "$2" --seed "$3" \
    --max-instances "$MAX_INSTANCES" --prefix "$1" --threads "$GEN_THREADS" --append
  touch "$dir/.complete-$2-$3"
}

if [ "$STAGE" = all ] || [ "$STAGE" = data ]; then
  gen train "$TRAIN_SCENES" "$TRAIN_SEED"
  gen val "$VAL_SCENES" "$VAL_SEED"
  sets=(train)
  if [ "$TEST_SCENES" -gt 0 ]; then gen test "$TEST_SCENES" "$TEST_SEED"; sets+=(test); fi
  for s in "${sets[@]}"; do
    "$BIN" dataset stats "$WORK/$s" --json > "$WORK/stats-$s.json"
  done
  { printf '{"train": '; cat "$WORK/stats-train.json"
    if [ "$TEST_SCENES" -gt 0 ]; then printf ', "test": '; cat "$WORK/stats-test.json"; fi
    printf '}\n'; } > "$MODEL_DIR/data-stats.json"
fi

if [ "$STAGE" = all ] || [ "$STAGE" = train ]; then
  start=()
  if [ -f "$WORK/run/last.ckpt" ]; then start=(--resume)
  elif [ -n "$INIT_FROM" ]; then start=(--init-from "$INIT_FROM"); fi
  OMP_NUM_THREADS=${THREADS/#0/$(nproc)} "$BIN" train --data "$WORK/train" --val "$WORK/val" \
    --preset "$PRESET" --out "$WORK/run" --epochs "$EPOCHS" --decay-epochs "$DECAY_EPOCHS" \
    --lr "$LR" --batch "$BATCH" --workers "$WORKERS" --crop "$CROP" \
    --uncropped-fraction "$UNCROPPED" "${start[@]}"
  cp "$WORK/run/best.ckpt" "$MODEL_DIR/model.ckpt.tmp"
  mv "$MODEL_DIR/model.ckpt.tmp" "$MODEL_DIR/model.ckpt"
  cp "$WORK/run/curve.png" "$MODEL_DIR/curve.png"
fi

evaluate() {  # RESULTS_DIR OUT_JSON [PLOT]
  "$BIN" eval --gt "$WORK/test/gt" --results "$1" --poseutils "$WORK/test/poseutils.json" \
    --json > "$2"
  [ -z "${3:-}" ] || "$BIN" eval --gt "$WORK/test/gt" --results "$1" \
    --poseutils "$WORK/test/poseutils.json" --plot "$3" | tail -8
}

if [ "$STAGE" = all ] || [ "$STAGE" = eval ]; then
  [ -f "$MODEL" ] || { echo "train_model: no model $MODEL (train first)" >&2; exit 1; }
  for crop in empty-bin none oracle-segmentation; do
    for mode in plain icp; do
      flags=()
      [ "$mode" = icp ] && flags=(--icp)
      out="$WORK/pred-$crop-$mode"
      echo "train_model: crop $crop, $mode"
      "$BIN" predict --model "$MODEL" --dataset "$WORK/test" --crop "$crop" --force \
        --out "$out" "${flags[@]}" --quiet | tail -1
      plot=""
      [ "$crop" = empty-bin ] && plot="$MODEL_DIR/pr-$mode.svg"
      evaluate "$out" "$WORK/eval-$crop-$mode.json" "$plot"
    done
  done
  {
    printf '{"protocol": "Siléane, occlusion <= 0.5, threshold 0.1 x diameter; held-out bulk test heaps (seed %s)",\n' "$TEST_SEED"
    sep=""
    for crop in empty-bin none oracle-segmentation; do
      printf '%s "%s": {"plain": ' "$sep" "$crop"; cat "$WORK/eval-$crop-plain.json"
      printf ', "icp": '; cat "$WORK/eval-$crop-icp.json"; printf '}\n'
      sep=","
    done
    printf '}\n'
  } > "$MODEL_DIR/eval.json"
  echo "train_model: model $MODEL, evaluation $MODEL_DIR/eval.json"
fi

if [ "$STAGE" = baseline ]; then  # the PPF baseline on the same test set and crop
  for mode in plain icp; do
    flags=()
    [ "$mode" = icp ] && flags=(--icp)
    "$BIN" baseline ppf --dataset "$WORK/test" --crop "$CROP" --out "$WORK/ppf-$mode" \
      "${flags[@]}" | tail -1
    evaluate "$WORK/ppf-$mode" "$WORK/ppf-$mode.json"
  done
  { printf '{"crop": "%s", "ppf": ' "$CROP"; cat "$WORK/ppf-plain.json"; printf ', "ppf_icp": '
    cat "$WORK/ppf-icp.json"; printf '}\n'; } > "$MODEL_DIR/eval-ppf.json"
  echo "train_model: PPF baseline evaluation $MODEL_DIR/eval-ppf.json"
fi

if [ "$STAGE" = latency ]; then
  "$BIN" bench predict --model "$MODEL" --dataset "$WORK/test" --scenes 5 --crop "$CROP" \
    --json > "$MODEL_DIR/latency.json"
  grep -E '"(end_to_end|network|preprocess)_ms"' "$MODEL_DIR/latency.json" | head -6
fi
