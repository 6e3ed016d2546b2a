#!/usr/bin/env bash
# The main job on a bundled default: a bin of a bundled part is generated
# (one drop cycle of a bulk heap, structured-light depth, the empty bin's
# capture), drawn, the parts are detected with the bin removed as a user
# would (the empty-bin capture, no ground truth) and the detections are
# evaluated with the Siléane protocol.
#
#   scripts/demo.sh [OUT_DIR]            default OUT_DIR: demo-out
#   PPRNET_DEMO_PART=washer scripts/demo.sh
#
# Detector: the shipped PPR-Net model of the part (models/<part>/model.ckpt)
# when there is one; otherwise the classic point-pair-feature baseline
# (pprnet baseline ppf), so the job runs end to end on a fresh machine.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${PPRNET_BIN:-build/pprnet}
OUT=${1:-demo-out}
PART=${PPRNET_DEMO_PART:-l_bracket}
SCENES=${PPRNET_DEMO_SCENES:-20}
# The tote is sized for the pile size the part's model was trained on
# (its card), so the camera sees the bin as in training; the demo shows the
# first SCENES states of such a cycle.
case "$PART" in
  washer) PILE=40 ;;
  l_bracket) PILE=60 ;;
  *) PILE=$SCENES ;;
esac
[ -x "$BIN" ] || { echo "demo: $BIN not found; run scripts/setup.sh first" >&2; exit 1; }

mkdir -p "$OUT"
echo "demo: generating $SCENES scenes of '$PART' into $OUT/scenes"
"$BIN" generate --part "$PART" --pile bulk --out "$OUT/scenes" --scenes "$SCENES" \
  --max-instances "$PILE" --seed 2026 --threads 1 --force
first=$(ls "$OUT/scenes/gt" | head -1)
first=${first%.json}
last=$(ls "$OUT/scenes/gt" | tail -1)
last=${last%.json}
"$BIN" view "$OUT/scenes" --scene "$last" --out "$OUT/scene.png"

MODEL="models/$PART/model.ckpt"
if [ -f "$MODEL" ] && "$BIN" predict --help >/dev/null 2>&1; then
  echo "demo: detecting with PPR-Net ($MODEL)"
  # The bin is removed as a user would: with the empty bin's capture, taken
  # before the parts were dropped (the generator writes it: scenes/empty/).
  "$BIN" predict --model "$MODEL" --dataset "$OUT/scenes" --out "$OUT/results" --crop empty-bin --force
  cycle=${last%_*}
  "$BIN" predict --model "$MODEL" --depth "$OUT/scenes/depth/$last.PNG" \
    --camera "$OUT/scenes/camera_params.txt" --empty-bin "$OUT/scenes/empty/$cycle.PNG" \
    --out "$OUT/$last.result.json" \
    --overlay "$OUT/overlay.png"
  method="PPR-Net"
elif "$BIN" baseline ppf --help >/dev/null 2>&1; then
  echo "demo: no shipped model for '$PART' yet; detecting with the PPF baseline"
  "$BIN" baseline ppf --icp --dataset "$OUT/scenes" --out "$OUT/results" --crop empty-bin
  method="PPF baseline"
else
  echo "demo: no detector available in this build" >&2
  exit 1
fi
"$BIN" eval --gt "$OUT/scenes/gt" --results "$OUT/results" \
  --poseutils "$OUT/scenes/poseutils.json" --plot "$OUT/pr.svg" --json > "$OUT/eval.json"
"$BIN" eval --gt "$OUT/scenes/gt" --results "$OUT/results" \
  --poseutils "$OUT/scenes/poseutils.json"

echo
echo "demo: done ($method on '$PART')"
echo "  dataset      $OUT/scenes   (depth/, segmentation/, gt/, camera_params.txt)"
echo "  picture      $OUT/scene.png"
[ -f "$OUT/overlay.png" ] && echo "  detections   $OUT/overlay.png"
echo "  results      $OUT/results/"
echo "  evaluation   $OUT/eval.json, PR curve $OUT/pr.svg"
