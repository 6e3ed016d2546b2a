#!/usr/bin/env bash
# pprnet runs plot: several runs' metrics in one PNG; a missing folder, a
# metric no run has and a corrupt metrics line are refused, naming them.
#
#   tests/cli/runs_plot.sh PPRNET_EXE   (CTest: cli_runs_plot)
set -euo pipefail
EXE=${1:?usage: runs_plot.sh PPRNET_EXE}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
fail() { echo "FAIL: $*" >&2; exit 1; }
for r in a b; do
  mkdir -p "$T/$r"
  for e in 0 1 2; do
    for s in 1 2; do
      st=$((e * 2 + s))
      echo "{\"epoch\":$e,\"kind\":\"step\",\"loss\":$((20 - st)).5,\"rotation\":$((9 - st)).25,\"step\":$st}"
    done
    echo "{\"epoch\":$e,\"kind\":\"epoch\",\"step\":$(((e + 1) * 2)),\"train_loss\":$((19 - e)),\"val_loss\":$((18 - e))}"
  done > "$T/$r/metrics.jsonl"
done
"$EXE" runs plot "$T/a" "$T/b" --label EULER --label 6D --out "$T/val.png" > "$T/out" \
  || fail "runs plot failed"
[ "$(head -c 4 "$T/val.png" | od -An -c | tr -d ' ')" = "211PNG" ] || fail "not a PNG"
grep -q "EULER: 3 points, last 16 at step 6" "$T/out" || fail "val_loss series: $(cat "$T/out")"
# A step term is averaged per epoch: epoch 2's steps 5 and 6 have rotation 4.25 and 3.25.
"$EXE" runs plot "$T/a" --metric rotation --linear --out "$T/rot.png" > "$T/out2" \
  || fail "runs plot --metric rotation failed"
grep -q "a: 3 points, last 3.75 at step 6" "$T/out2" || fail "rotation series: $(cat "$T/out2")"

expect_error() {  # expect_error PATTERN ARGS...: the command fails and stderr names PATTERN
  local pat=$1; shift
  if "$EXE" runs plot "$@" --out "$T/bad.png" > /dev/null 2> "$T/err"; then
    fail "accepted: $*"
  fi
  grep -q -- "$pat" "$T/err" || fail "the error does not name '$pat': $(cat "$T/err")"
  [ ! -e "$T/bad.png" ] || fail "a picture was written for a refused plot"
}
expect_error "no metrics.jsonl" "$T/a" "$T/nothing"
expect_error '"grasp"' "$T/a" --metric grasp
expect_error "2 --label for 1 runs" "$T/a" --label x --label y
echo '{"epoch":3,"kind":"step",' >> "$T/b/metrics.jsonl"
expect_error "metrics.jsonl:10" "$T/b"
echo "runs_plot: ok"
