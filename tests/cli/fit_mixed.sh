#!/usr/bin/env bash
# pprnet fit on a mixed bin of two library parts, started from a shipped
# single-part model: the network gets the semantic branch (the backbone
# initialised from the one-class weights), validation and test are scored
# per class (CLASS=poseutils for each part), and the card lists each class.
# With --point-features normals: the one-class network's input layers grow.
#
#   tests/cli/fit_mixed.sh PPRNET_EXE MODELS_DIR   (CTest: cli_fit_mixed)
set -euo pipefail
EXE=${1:?usage: fit_mixed.sh PPRNET_EXE MODELS_DIR}
MODELS=${2:?usage: fit_mixed.sh PPRNET_EXE MODELS_DIR}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
fail() { echo "FAIL: $*" >&2; exit 1; }

ARGS=(fit --part hex_nut --part washer --out "$T/model" --work "$T/work" --train-scenes 8
      --val-scenes 2 --test-scenes 2 --max-instances 4 --hours 0.03 --round-minutes 1 --no-icp
      --ranks 1 --init-from "$MODELS/washer/model.ckpt" --point-features normals)
# A stop between the first round's training and its validation; the resumed
# round trains nothing and must not measure the epoch time from that.
set +e
PPRNET_FIT_TEST_STOP_BEFORE_VALIDATION=1 "$EXE" "${ARGS[@]}" > "$T/out0" 2> "$T/err0"
rc=$?
set -e
[ "$rc" = 3 ] || fail "the test stop did not happen (rc $rc): $(tail -3 "$T/err0")"
"$EXE" "${ARGS[@]}" > "$T/out" 2> "$T/err" || fail "mixed fit failed: $(tail -5 "$T/err")"
grep -q "no epoch trained in this call" "$T/err" \
  || fail "the resumed round measured its epoch time from nothing: $(grep -m3 round "$T/err")"
grep -q "where they fit" "$T/work/logs/train.log" \
  || fail "training did not start from the one-class weights: $(grep -m3 -i init "$T/work/logs/train.log")"
grep -q "grown by 3 zero columns" "$T/work/logs/train.log" \
  || fail "the normals did not grow the washer network's input layers: $(grep -m3 -i init "$T/work/logs/train.log")"
"$EXE" model info --json "$T/model/model.ckpt" > "$T/info0.json" || fail "model info failed"
grep -q '"point_features": "normals"' "$T/info0.json" || fail "the fit's model does not read normals"
grep -q "Per class" "$T/model/README.md" || fail "card without per-class AP"
grep -q '`hex_nut`' "$T/model/README.md" || fail "card does not name the class hex_nut"
grep -q '`washer`' "$T/model/README.md" || fail "card does not name the class washer"
grep -q '"num_classes": 2' "$T/model/fit.json" || fail "test evaluation was not per class"
# predict reports each detection's class by name. The fit's budget is
# wall time, so on a loaded machine its model may be too young to detect
# anything with the default settings (its visibility output can even be
# negative): these let every vote cluster count.
"$EXE" predict --model "$T/model/model.ckpt" --dataset "$T/work/test" --out "$T/pred" \
  --visibility-threshold=-1e9 --min-members 1 --min-bin-freq 1 \
  > /dev/null 2> "$T/err2" || fail "predict failed: $(tail -3 "$T/err2")"
# (grep on the files, not `cat | grep -q`: grep -q stops at the first match
# and under pipefail cat's SIGPIPE failed the check when the results were
# long — the flake of the fresh-clone CI.)
grep -q '"class_name"' "$T"/pred/*.json \
  || fail "results without class names: $(tail -3 "$T/err2"; head -c 300 "$T"/pred/*.json)"
# The shipped file is weights only (a third of the size); the work folder
# keeps the resumable checkpoint.
"$EXE" model info --json "$T/model/model.ckpt" > "$T/info.json" || fail "model info failed"
grep -q '"optimizer": false' "$T/info.json" || fail "model.ckpt still carries the optimiser state"
"$EXE" model info --json "$T/work/best-ap.ckpt" > "$T/info-best.json" || fail "model info failed"
grep -q '"optimizer": true' "$T/info-best.json" || fail "the work folder lost its resumable checkpoint"
# Its one-line description says what the network reads besides xyz.
"$EXE" model info "$T/model/model.ckpt" > "$T/info.txt" || fail "model info failed"
grep -q "point features normals (64 neighbours)" "$T/info.txt" \
  || fail "model info does not name the point features: $(cat "$T/info.txt")"
# The weights decide the width: the card names the washer's preset, and a
# --preset that differs from the checkpoint's network is refused before
# anything is written.
grep -q 'Preset `fast`' "$T/model/README.md" || fail "the card does not name the --init-from network's preset"
grep -q 'Reproduce: `pprnet fit .*--init-from .* --preset fast`' "$T/model/README.md" \
  || fail "the card's command does not name the preset: $(grep Reproduce "$T/model/README.md")"
if "$EXE" fit --part hex_nut --out "$T/m2" --work "$T/w2" --init-from "$MODELS/washer/model.ckpt" \
  --preset wide > "$T/out3" 2> "$T/err3"; then fail "--preset wide with a fast --init-from was accepted"; fi
grep -q 'holds a `fast` network' "$T/err3" || fail "the refusal does not say why: $(cat "$T/err3")"
[ ! -e "$T/w2" ] || fail "a refused fit wrote its work folder"
echo "fit_mixed: ok"
