#!/usr/bin/env bash
# Equal-time training ablation on a fit's data: variants trained side by side
# from random weights, each its own `pprnet train` process with one thread (so
# they share the cores evenly and see the same wall time), then each one's
# validation AP with the Siléane protocol, empty-bin crop. This is how the
# table "Rotation-output ablation" in docs/model.md was made.
#
#   scripts/ablation.sh FIT_WORK OUT_DIR NAME="TRAIN FLAGS" [NAME="FLAGS" ...]
#
#   scripts/ablation.sh work/fit/t_pipe work/rot euler="--rotation euler" \
#       6d="--rotation 6d" quat="--rotation quat"
#
# FIT_WORK is a `pprnet fit` work folder (its train/ and val/ heaps and the
# sample cache in run/cache, read and never rewritten); each variant's run is
# OUT_DIR/NAME (metrics.jsonl, best.ckpt, last.ckpt), its evaluation
# OUT_DIR/eval-NAME.json, and OUT_DIR/summary.tsv has one line per variant:
# name, steps of the evaluated checkpoint, validation AP, F1, best val loss.
# Environment: MINUTES=55 (the wall time of every run), EPOCHS=40 (an upper
# bound: the time decides), SEED=31, BATCH=8, LR=0.001, DECAY_EPOCHS=12,
# PRED_FLAGS="--visibility-threshold 0.2 --min-members 10" (the t_pipe fit's
# tuned settings), CKPT=last (or best: the lowest validation loss),
# PPRNET_BIN=build/pprnet, STAGE=all | train | eval.
set -euo pipefail
[ $# -ge 3 ] || { sed -n 2,24p "$0" >&2; exit 2; }
W=$1; OUT=$2; shift 2
B=${PPRNET_BIN:-build/pprnet}
[ -x "$B" ] || { echo "ablation: no pprnet binary at $B (build first, or PPRNET_BIN=)" >&2; exit 1; }
for d in "$W/train" "$W/val"; do
  [ -d "$d" ] || { echo "ablation: $d is missing ($W is not a pprnet fit work folder)" >&2; exit 1; }
done
mkdir -p "$OUT"
names=(); flags=()
for v in "$@"; do
  [[ "$v" == *=* ]] || { echo "ablation: '$v' is not NAME=\"FLAGS\"" >&2; exit 2; }
  names+=("${v%%=*}"); flags+=("${v#*=}")
done

if [ "${STAGE:-all}" != eval ]; then
  pids=()
  for i in "${!names[@]}"; do
    n=${names[$i]}
    # shellcheck disable=SC2206  # the flags are words on purpose
    extra=(${flags[$i]})
    echo "ablation: training $n (${flags[$i]}) for ${MINUTES:-55} min → $OUT/$n" >&2
    OMP_NUM_THREADS=1 timeout "${MINUTES:-55}m" "$B" train --data "$W/train" --val "$W/val" \
      --out "$OUT/$n" --cache "$W/run/cache" --epochs "${EPOCHS:-40}" --batch "${BATCH:-8}" \
      --lr "${LR:-0.001}" --decay-epochs "${DECAY_EPOCHS:-12}" --crop empty-bin --workers 1 \
      --seed "${SEED:-31}" --checkpoint-every 25 "${extra[@]}" \
      > "$OUT/$n.out" 2> "$OUT/$n.err" &
    pids+=($!)
  done
  for p in "${pids[@]}"; do wait "$p" || true; done  # timeout's 124 is the plan
fi

[ "${STAGE:-all}" = train ] && exit 0
poseutils=("$W/val/poseutils.json")
[ -f "${poseutils[0]}" ] || { echo "ablation: $W/val/poseutils.json is missing" >&2; exit 1; }
: > "$OUT/summary.tsv"
for n in "${names[@]}"; do
  ck="$OUT/$n/${CKPT:-last}.ckpt"
  [ -f "$ck" ] || { echo "ablation: $n has no $ck (did it train?)" >&2; exit 1; }
  # shellcheck disable=SC2086
  "$B" predict --model "$ck" --dataset "$W/val" --crop empty-bin --out "$OUT/pred-$n" --force \
    --quiet --no-pick-order ${PRED_FLAGS:---visibility-threshold 0.2 --min-members 10} > /dev/null
  "$B" eval --gt "$W/val/gt" --results "$OUT/pred-$n" --poseutils "${poseutils[0]}" --json \
    > "$OUT/eval-$n.json"
  rm -rf "$OUT/pred-$n"
  steps=$("$B" model info --json "$ck" | python3 -c 'import json,sys; print(json.load(sys.stdin)["step"])')
  python3 - "$n" "$steps" "$OUT" >> "$OUT/summary.tsv" <<'PY'
import json, sys
n, steps, out = sys.argv[1], sys.argv[2], sys.argv[3]
e = json.load(open(f"{out}/eval-{n}.json"))
val = [json.loads(l)["val_loss"] for l in open(f"{out}/{n}/metrics.jsonl")
       if '"kind":"epoch"' in l and json.loads(l).get("val_loss") is not None]
print(f"{n}\t{steps}\t{e['AP']:.3f}\t{e['F1']:.3f}\t{min(val) if val else float('nan'):.2f}")
PY
done
printf 'name\tsteps\tval AP\tF1\tbest val loss\n'
cat "$OUT/summary.tsv"
