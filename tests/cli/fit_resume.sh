#!/usr/bin/env bash
# pprnet fit, killed in the middle of its training, resumes where it stopped
# and finishes with a card; the data are not generated twice; another option
# against the same work folder is refused with the option named. Started with
# --preset fast and resumed without it, the fit keeps its folder's preset
# (the default became wide in session 28); a new fit without it is wide.
#
#   tests/cli/fit_resume.sh PPRNET_EXE   (CTest: cli_fit_resume)
set -euo pipefail
EXE=${1:?usage: fit_resume.sh PPRNET_EXE}
T=$(mktemp -d)
trap 'kill -9 -- -$(cat "$T/pgid" 2>/dev/null) 2>/dev/null || true; rm -rf "$T"' EXIT
fail() { echo "FAIL: $*" >&2; exit 1; }
ARGS=(fit --part hex_nut --out "$T/model" --work "$T/work" --train-scenes 12 --val-scenes 3
      --test-scenes 8 --max-instances 6 --hours 0.04 --round-minutes 1 --no-icp --ranks 1
      --eval-state-every 2 --min-instances 2 --visibility-power 0 --w-rotation 400
      --confidence-head --rotation 6d)

# 1. Start, kill the whole process group once the first training round has
#    written a checkpoint.
setsid "$EXE" "${ARGS[@]}" --preset fast > "$T/out1" 2> "$T/err1" &
pid=$!
echo "$pid" > "$T/pgid"
for _ in $(seq 1 600); do
  [ -f "$T/work/run/last.ckpt" ] && break
  kill -0 "$pid" 2>/dev/null || fail "fit ended before its first checkpoint: $(tail -3 "$T/err1")"
  sleep 0.2
done
[ -f "$T/work/run/last.ckpt" ] || fail "no checkpoint after 120 s"
# Without --init-from a fit starts from the shipped network of its preset,
# unless that network cannot take the options (its rotation head is Euler's).
grep -q "fit: starting from random weights (--rotation 6d: the shipped washer network's rotation head has \`euler\` output)" "$T/err1" \
  || fail "the fit did not say why it starts from random weights: $(head -3 "$T/err1")"
kill -9 -- "-$pid"
wait "$pid" 2>/dev/null || true
grep -q '"stage": "train"' "$T/work/fit.json" || fail "killed outside the train stage: $(cat "$T/work/fit.json")"
[ ! -f "$T/model/README.md" ] || fail "a card before the fit ended"

# 2. The same command resumes and finishes.
"$EXE" "${ARGS[@]}" > "$T/out2" 2> "$T/err2" || fail "resumed fit failed: $(tail -5 "$T/err2")"
grep -q "fit: resuming" "$T/err2" || fail "the second run did not resume: $(head -3 "$T/err2")"
grep -q "was started with --preset fast: resuming it with that preset" "$T/err2" \
  || fail "the resume without --preset did not say it keeps the folder's: $(head -3 "$T/err2")"
grep -q 'Preset `fast`' "$T/model/README.md" || fail "the card does not name the folder's preset"
"$EXE" model info --json "$T/model/model.ckpt" > "$T/info-preset.json" || fail "model info failed"
grep -q '"preset": "fast"' "$T/info-preset.json" \
  || fail "the resumed fit trained another preset than its folder's"
for f in model.ckpt README.md fit.json inference.json time-to-ap.png; do
  [ -s "$T/model/$f" ] || fail "missing $f"
done
grep -q '"stage": "done"' "$T/work/fit.json" || fail "fit.json not done"
grep -q "Wall time, from nothing to this card" "$T/model/README.md" || fail "card without wall time"
# 8 test scenes of 6-part cycles recorded every 2nd drop are three piles
# (states 2, 4, 6): the test AP has its interval over them.
compgen -G "$T/work/test/gt/test_0002_004*" > /dev/null || fail "no third test pile: $(ls "$T/work/test/gt")"
! compgen -G "$T/work/test/gt/*_00[135].json" > /dev/null || fail "odd states recorded: $(ls "$T/work/test/gt")"
compgen -G "$T/work/train/gt/*_001.json" > /dev/null || fail "the training heaps lost their odd states"
grep -Eq '\| empty-bin \(what a user has\) \| [0-9.]+ \(95 %: [0-9.]+–[0-9.]+ over 3 piles\)' "$T/model/README.md" \
  || fail "no interval over the test piles: $(grep 'what a user has' "$T/model/README.md")"
grep -q "test AP (empty-bin)" "$T/out2" || fail "no summary: $(cat "$T/out2")"
# Generated once per set: one generate command line in each log.
for s in train val test; do
  n=$(grep -c '^\$ pprnet generate' "$T/work/logs/generate-$s.log")
  [ "$n" = 1 ] || fail "$s generated $n times"
done
# Training resumed from the checkpoint rather than starting over.
grep -q -- "--resume" "$T/work/logs/train.log" || fail "no --resume in the training log"

# The rotation output asked for is the model's (kept across the resume) and on its card.
"$EXE" model info "$T/model/model.ckpt" > "$T/info" || fail "model info failed"
grep -q "rotation output 6d" "$T/info" || fail "the model is not a 6d one: $(cat "$T/info")"
grep -q 'rotation output `6d`' "$T/model/README.md" || fail "the card does not name the rotation"
# --confidence-head: the network has the head, and tune chose its vote fraction.
grep -q "confidence head" "$T/info" || fail "the model has no confidence head: $(cat "$T/info")"
grep -Eq '"confidence_select": (1|0\.5|0\.25|0\.1)' "$T/model/inference.json" || fail "no confidence_select in inference.json: $(cat "$T/model/inference.json")"
grep -q "confidence head" "$T/model/README.md" || fail "the card does not name the confidence head"
# Every point voting, 16 passes and the seeding threshold were tuned (one, one and three points
# beside the grid's best) and the card spells the chosen settings as the flags
# predict takes.
python3 -c "import json,sys; t=json.load(open(sys.argv[1]))['tune_bin_freq']; assert sorted(g['min_bin_freq'] for g in t) == [3, 5, 10], t; z=json.load(open(sys.argv[1]))['tune_visibility_zero']; assert [g['visibility_threshold'] for g in z] == [0.0], z; p=json.load(open(sys.argv[1]))['tune_passes']; assert [g['passes'] for g in p] == [16], p" \
  "$T/model/fit.json" || fail "no seeding threshold tuned: $(grep -o '"tune_bin_freq[^]]*' "$T/model/fit.json")"
grep -q 'every point voting (visibility 0), then 16 test-time passes instead of 4, then the seeding threshold 20/10/5/3' "$T/model/README.md" || fail "the card does not name the seeding grid"
grep -Eq -- '`--visibility-threshold [0-9.]+ --min-members [0-9]+( --min-bin-freq (3|5|10))? --score [a-z]+ --confidence-select' "$T/model/README.md" \
  || fail "the card does not spell the chosen settings: $(grep -A2 'Inference settings' "$T/model/README.md")"

# The settings fit chose are the model's defaults in predict; given options win.
"$EXE" predict --model "$T/model/model.ckpt" --dataset "$T/work/test" --out "$T/pred" \
  > "$T/out4" 2> "$T/err4" || fail "predict with the fitted model failed: $(tail -3 "$T/err4")"
grep -q "the model's settings" "$T/err4" || fail "predict did not use inference.json: $(cat "$T/err4")"
"$EXE" predict --model "$T/model/model.ckpt" --dataset "$T/work/test" --out "$T/pred2" \
  --visibility-threshold 0.3 --min-members 5 --score visibility --confidence-select 1 > "$T/out5" 2> "$T/err5" || fail "predict failed"
! grep -q "the model's settings" "$T/err5" || fail "inference.json overrode given options"
# The instance score is one of the tuned settings, in inference.json and on the card.
grep -Eq '"score": "(agreement|visibility)"' "$T/model/inference.json" || fail "no score in inference.json: $(cat "$T/model/inference.json")"
grep -q -- "--score" "$T/err4" || fail "predict did not take the score from inference.json: $(cat "$T/err4")"
grep -q "Where the AP is lost" "$T/model/README.md" || fail "the card has no breakdown"
grep -q "Found by occlusion" "$T/model/README.md" || fail "the card has no recall by occlusion"
# A bad score in inference.json: one error naming the file, no results written.
cp -r "$T/model" "$T/badmodel"
sed -i 's/"score": "[a-z]*"/"score": "best"/' "$T/badmodel/inference.json"
if "$EXE" predict --model "$T/badmodel/model.ckpt" --dataset "$T/work/test" --out "$T/pred6" \
  > "$T/out6" 2> "$T/err6"; then fail "predict took a bad score"; fi
grep -q "badmodel/inference.json: score \"best\"" "$T/err6" || fail "the error does not name the file: $(cat "$T/err6")"
[ ! -e "$T/pred6" ] || [ -z "$(ls -A "$T/pred6")" ] || fail "results were written despite the error"
# A confidence_select that is not a fraction: the same kind of error.
cp -r "$T/model" "$T/badmodel2"
sed -i 's/"confidence_select": [0-9.]*/"confidence_select": 1.5/' "$T/badmodel2/inference.json"
grep -q '"confidence_select": 1.5' "$T/badmodel2/inference.json" || fail "the test could not spoil inference.json"
if "$EXE" predict --model "$T/badmodel2/model.ckpt" --dataset "$T/work/test" --out "$T/pred7" \
  > "$T/out7" 2> "$T/err7"; then fail "predict took a bad confidence_select"; fi
grep -q "badmodel2/inference.json: confidence_select 1.5" "$T/err7" || fail "the error does not name the file: $(cat "$T/err7")"
# The per-point files are for --dataset runs: one scene with them is refused.
SCENE=$(ls "$T/work/test/depth" | head -1)
if "$EXE" predict --model "$T/model/model.ckpt" --depth "$T/work/test/depth/$SCENE" \
  --camera "$T/work/test/camera_params.txt" --out "$T/one.json" --point-votes > "$T/out8" 2> "$T/err8"; then
  fail "predict --depth took --point-votes"
fi
grep -q -- "--point-votes.*--dataset" "$T/err8" || fail "the refusal does not say why: $(cat "$T/err8")"
[ ! -e "$T/one.json" ] || fail "a results file was written despite the refusal"

# --min-instances 2: the rounds trained on the heaps of two parts or more only
# (of 6-part cycles: states 2…6), the card says so.
grep -q '"min_instances": 2' "$T/work/run/options.json" || fail "the rounds did not get --min-instances: $(cat "$T/work/run/options.json")"
N=0
for f in "$T"/work/train/gt/*.json; do
  [ "$(grep -o '"segmentation_id"' "$f" | wc -l)" -ge 2 ] && N=$((N + 1))
done
[ "$N" -gt 0 ] && [ "$N" -lt 12 ] || fail "expected some but not all of the 12 training heaps to hold 2+ parts ($N)"
grep -q "\"scenes\": $N," "$T/work/run/options.json" || fail "the rounds trained on other than the $N heaps of 2+ parts: $(cat "$T/work/run/options.json")"
grep -q "heaps of 2 or more parts only" "$T/model/README.md" || fail "the card does not say --min-instances"
grep -q "from random weights" "$T/model/README.md" || fail "the card does not say where the training started"
grep -q 'Reproduce: `pprnet fit .* --init-from none`' "$T/model/README.md" \
  || fail "the card's command does not name the start: $(grep Reproduce "$T/model/README.md")"
# --visibility-power and --w-rotation (the L-bracket's recipe) reach the
# rounds' training and the card.
python3 -c "import json,sys; o=json.load(open(sys.argv[1])); assert o['visibility_power'] == 0 and o['loss_weights']['rotation'] == 400, o" \
  "$T/work/run/options.json" || fail "the rounds did not get --visibility-power 0 --w-rotation 400"
grep -q "visibility power γ = 0, rotation loss weight 400" "$T/model/README.md" \
  || fail "the card does not name the loss options: $(grep 'Preset' "$T/model/README.md")"

# 3. A changed option is refused, naming it; the finished fit is untouched.
if "$EXE" "${ARGS[@]}" --seed 7 > "$T/out3" 2> "$T/err3"; then
  fail "a changed --seed was accepted"
fi
grep -q "seed" "$T/err3" || fail "the refusal does not name the option: $(cat "$T/err3")"
ROT=("${ARGS[@]}")
ROT[${#ROT[@]}-1]=quat
if "$EXE" "${ROT[@]}" > "$T/out6" 2> "$T/err6"; then fail "a changed --rotation was accepted"; fi
grep -q "rotation" "$T/err6" || fail "the refusal does not name --rotation: $(cat "$T/err6")"
NOHEAD=()
for a in "${ARGS[@]}"; do [ "$a" = --confidence-head ] || NOHEAD+=("$a"); done
if "$EXE" "${NOHEAD[@]}" > "$T/out8" 2> "$T/err8"; then fail "a fit without --confidence-head resumed one with it"; fi
grep -q "confidence_head" "$T/err8" || fail "the refusal does not name confidence_head: $(cat "$T/err8")"
# A stride given is part of the fit, as the other options: a resume without it
# or with another is refused, naming it.
# without OPTION ARG...: the arguments less OPTION and its value, in DROPPED.
without() {
  local opt=$1 skip=0 a
  shift
  DROPPED=()
  for a in "$@"; do
    if [ "$skip" = 1 ]; then skip=0; continue; fi
    if [ "$a" = "$opt" ]; then skip=1; continue; fi
    DROPPED+=("$a")
  done
}
without --eval-state-every "${ARGS[@]}"
NOSTRIDE=("${DROPPED[@]}")
if "$EXE" "${NOSTRIDE[@]}" > "$T/out9" 2> "$T/err9"; then fail "a fit without --eval-state-every resumed one with it"; fi
grep -q "eval_state_every" "$T/err9" || fail "the refusal does not name eval_state_every: $(cat "$T/err9")"
if "$EXE" "${NOSTRIDE[@]}" --eval-state-every 3 > "$T/out10" 2> "$T/err10"; then fail "a changed --eval-state-every was accepted"; fi
grep -q "eval_state_every" "$T/err10" || fail "the refusal does not name eval_state_every: $(cat "$T/err10")"
without --w-rotation "${ARGS[@]}"
if "$EXE" "${DROPPED[@]}" > "$T/out15" 2> "$T/err15"; then fail "a fit without --w-rotation resumed one with it"; fi
grep -q "w_rotation" "$T/err15" || fail "the refusal does not name w_rotation: $(cat "$T/err15")"
without --min-instances "${ARGS[@]}"
MININ=("${DROPPED[@]}")
if "$EXE" "${MININ[@]}" --min-instances 3 > "$T/out11" 2> "$T/err11"; then fail "a changed --min-instances was accepted"; fi
grep -q "min_instances" "$T/err11" || fail "the refusal does not name min_instances: $(cat "$T/err11")"
# Above --max-instances: refused before anything is written (a new fit).
M7=()
for a in "${MININ[@]}"; do
  case "$a" in
    "$T/model") M7+=("$T/m7") ;;
    "$T/work") M7+=("$T/w7") ;;
    *) M7+=("$a") ;;
  esac
done
if "$EXE" "${M7[@]}" --min-instances 7 > "$T/out12" 2> "$T/err12"; then fail "--min-instances above --max-instances was accepted"; fi
[ ! -e "$T/w7" ] || fail "a refused fit wrote its work folder"
grep -q -- "--min-instances 7 is above --max-instances 6" "$T/err12" || fail "the refusal does not say why: $(cat "$T/err12")"
# Another --preset against the finished folder: refused, naming it.
if "$EXE" "${ARGS[@]}" --preset wide > "$T/out13" 2> "$T/err13"; then fail "a changed --preset was accepted"; fi
grep -q 'preset = "fast", not "wide"' "$T/err13" || fail "the refusal does not name the preset: $(cat "$T/err13")"
# A new fit without --preset is a wide one (its state, written before the
# data stage starts; the fit is stopped there).
setsid "$EXE" "${M7[@]}" > "$T/out14" 2> "$T/err14" &
pid=$!
echo "$pid" > "$T/pgid"
for _ in $(seq 1 300); do
  [ -s "$T/w7/fit.json" ] && break
  sleep 0.1
done
kill -9 -- "-$pid" 2>/dev/null || true
wait "$pid" 2>/dev/null || true
grep -q '"preset": "wide"' "$T/w7/fit.json" || fail "a new fit's default preset is not wide: $(head -c 400 "$T/w7/fit.json")"
# Without --rotation the new fit starts from the shipped wide network (the
# T-pipe's); resumed without --init-from it keeps that start; --init-from
# none is random weights. (Each stopped once its state is written.)
# started_state ERR PATTERN ARGS...: runs the fit until its fit.json exists
# and its console (ERR) holds PATTERN.
started_state() {
  local err=$1 pat=$2 pid
  shift 2
  setsid "$EXE" "$@" > /dev/null 2> "$err" &
  pid=$!
  echo "$pid" > "$T/pgid"
  for _ in $(seq 1 300); do
    [ -s "$T/w8/fit.json" ] && grep -q -- "$pat" "$err" && break
    sleep 0.1
  done
  kill -9 -- "-$pid" 2>/dev/null || true
  wait "$pid" 2>/dev/null || true
}
without --rotation "${M7[@]}"
M8=()
for a in "${DROPPED[@]}"; do [ "$a" = "$T/w7" ] && M8+=("$T/w8") || M8+=("$a"); done
started_state "$T/err16" "fit: starting from" "${M8[@]}"
grep -q '"init_shipped": "t_pipe"' "$T/w8/fit.json" && grep -q '"init_from": "[^"]*t_pipe/model.ckpt"' "$T/w8/fit.json" \
  || fail "a new fit did not start from the shipped T-pipe network: $(head -c 600 "$T/w8/fit.json")"
grep -q "fit: starting from the shipped t_pipe network" "$T/err16" || fail "the fit did not say where it starts: $(head -3 "$T/err16")"
started_state "$T/err17" "fit: resuming" "${M8[@]}"
grep -q "fit: resuming" "$T/err17" || fail "the fit started from the shipped network did not resume: $(head -3 "$T/err17")"
rm -rf "$T/w8"
started_state "$T/err18" "fit \[data" "${M8[@]}" --init-from none
grep -q '"init_from": ""' "$T/w8/fit.json" || fail "--init-from none did not start from random weights: $(head -c 600 "$T/w8/fit.json")"
echo "fit_resume: ok"
