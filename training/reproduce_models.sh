#!/usr/bin/env bash
# Retrains the shipped models in assets/models/ from scratch: renders the synthetic
# datasets with fixed seeds, trains the three networks, evaluates them with vton-eval on
# the held-out test split and on the "unseen" split (a catalog shoe and a floor family
# never used in training), and writes the model cards. Resumable: run it again after an
# interruption and every finished step is skipped, every training resumes.
#
# usage: training/reproduce_models.sh [WORK_DIR]   (default: runs/)
#   env STEPS_DET, STEPS_CLS, STEPS_KPL, STEPS_KPL_128 and TRAIN_IMAGES override the defaults, which are
#   the shipped models' total step counts. On the 2-core CPU machine they take about 5
#   hours of training; a GPU, when present, is used by the same scripts. This script trains
#   each network from scratch in one cosine schedule. The shipped ones were made in stages
#   (their cards give them): the detector as 23000 steps with a stride-8 head, then 12000
#   with the stride-4 head, warm-started (--init) from it; KeyPointLoc as 23000 steps with
#   a one-layer leg head (the first 6500 with random mirroring), then 6000 with the leg
#   branch, warm-started, then 5000 at a 128-px crop with the CCP training frames' leg masks
#   mixed in (stage 3 below; a third less CPU per crop in the server); the classifier as 52000 steps on renders before the offset
#   lacing, then 40000 (8000 + 10000 + 10000 + 12000) on renders with it, --part-min-sin 0.2 (its card).
#   This script trains the classifier in one stage on renders with the lacing (vton-synth
#   --no-lacing renders the earlier ones, bit for bit). Figures from this script's own runs
#   have not been measured.
#
#   env CCP_DIR: a checkout of github.com/bearpaw/clothing-co-parsing (Apache-2.0; 138 MB).
#   With it, the real training frames are made (convert_ccp.py) and the detector gets its
#   sim-to-real stage (real frames mixed in, strong photometric augmentation, on-screen
#   text, pasted real shoes; STEPS_DET_REAL steps, default 1500), as the shipped one had (at
#   128 px; this script runs it at 144, the input of the shipped model's last stage; its card),
#   and KeyPointLoc's 128-px stage learns real legs from those frames' masks; every model is
#   also measured on the real split assets/real/ccp_eval. Without it the script says so, the
#   detector stays synthetic-only and KeyPointLoc's 128-px stage trains on renders alone.
set -euo pipefail
cd "$(dirname "$0")/.."
work=${1:-runs}
py=/usr/bin/python3
bash scripts/build.sh release
synth=build/release/tools/vton-synth
# Held out of training: the trail runner and carpet floors (the "unseen" split).
seen_assets=canonical,court_hightop,loafer,chelsea_boot,pump,materials_variants_shoe
seen_floors=wood,tile,concrete,photo
[ -f "$work/data/train/index.json" ] || "$synth" --out "$work/data" --split train --count "${TRAIN_IMAGES:-6000}" \
    --seed 11 --assets $seen_assets --floors $seen_floors
[ -f "$work/data/test/index.json" ] || "$synth" --out "$work/data" --split test --count 400 --seed 12 \
    --assets $seen_assets --floors $seen_floors --clips 4 --clip-frames 60
[ -f "$work/data/unseen/index.json" ] || "$synth" --out "$work/data" --split unseen --count 200 --seed 13 \
    --assets trail_runner --floors carpet --clips 2 --clip-frames 60
train="$work/data/train/index.json"
test="$work/data/test/index.json"
$py training/train_keypointloc.py --train "$train" --val "$test" --out "$work/keypointloc" \
    --steps "${STEPS_KPL:-29000}" --batch 32
$py training/train_detector.py --train "$train" --val "$test" --out "$work/detector" \
    --steps "${STEPS_DET:-35000}" --batch 32
$py training/train_classifier.py --train "$train" --val "$test" --out "$work/classifier" \
    --steps "${STEPS_CLS:-52000}" --batch 64 --width 0.5
detector="$work/detector"
splits="test unseen"
real=""
if [ -n "${CCP_DIR:-}" ]; then
  real="$work/data/ccp/train/index.json"
  [ -f "$real" ] || $py training/convert_ccp.py --ccp "$CCP_DIR" --out "$work/data/ccp" --splits train
  $py training/train_detector.py --train "$train" "$real" "$real" --val "$test" assets/real/ccp_eval/index.json \
      --out "$work/detector_real" --init "$work/detector/checkpoint.pt" --steps "${STEPS_DET_REAL:-1500}" \
      --lr 0.001 --cutouts "$real" --paste 0.3 --strong 0.6 --text 0.15 --input-size 144
  detector="$work/detector_real"
else
  echo "reproduce_models: CCP_DIR not set: no real training data; the detector stays synthetic-only"
fi
# KeyPointLoc at the served crop size, 128 px (the C++ side reads it from the model), with
# real leg masks where there are any (their shoes have no keypoints: they teach the mask).
# shellcheck disable=SC2086
$py training/train_keypointloc.py --train "$train" $real --val "$test" --out "$work/keypointloc_128" \
    --init "$work/keypointloc/checkpoint.pt" --input-size 128 --strong 0.2 --lr 0.0005 \
    --steps "${STEPS_KPL_128:-5000}" --batch 32
mkdir -p "$work/eval"
for split in $splits; do
  build/release/tools/vton-eval --data "$work/data/$split/index.json" --detector "$detector/detector.onnx" \
      --classifier "$work/classifier/classifier.onnx" --keypointloc "$work/keypointloc_128/keypointloc.onnx" \
      --json "$work/eval/$split.json" | tee "$work/eval/$split.md"
done
build/release/tools/vton-eval --data assets/real/ccp_eval/index.json --detector "$detector/detector.onnx" \
    --classifier "$work/classifier/classifier.onnx" --keypointloc "$work/keypointloc_128/keypointloc.onnx" \
    --no-clips --json "$work/eval/real.json" | tee "$work/eval/real.md"
for run in "$detector" "$work/classifier" "$work/keypointloc_128"; do
  $py training/model_card.py "$run" --eval "$work/eval/test.json" --eval-unseen "$work/eval/unseen.json" \
      --eval-real "$work/eval/real.json"
done
echo "reproduce_models: done; models and cards in assets/models/, evaluation in $work/eval/"
