#!/usr/bin/env bash
# Reproduces the shipped models in assets/models/ from scratch: renders the synthetic
# datasets with fixed seeds, trains the three networks, evaluates them on the held-out
# split and writes the model cards. Resumable: run it again after an interruption.
#
# usage: training/reproduce_models.sh [WORK_DIR]   (default: runs/)
#   env STEPS_DET, STEPS_CLS, STEPS_KPL, BATCH and TRAIN_IMAGES override the defaults.
# On the 2-core CPU machine the defaults take several hours; a GPU, when present, is used.
set -euo pipefail
cd "$(dirname "$0")/.."
work=${1:-runs}
py=/usr/bin/python3
bash scripts/build.sh release
synth=build/release/tools/vton-synth
[ -f "$work/data/train/index.json" ] || "$synth" --out "$work/data" --split train --count "${TRAIN_IMAGES:-20000}" --seed 1
[ -f "$work/data/test/index.json" ] || "$synth" --out "$work/data" --split test --count 1000 --seed 2
train="$work/data/train/index.json"
test="$work/data/test/index.json"
$py training/train_detector.py --train "$train" --val "$test" --out "$work/detector" \
    --steps "${STEPS_DET:-8000}" --batch "${BATCH:-32}"
$py training/train_classifier.py --train "$train" --val "$test" --out "$work/classifier" \
    --steps "${STEPS_CLS:-5000}" --batch 64
$py training/train_keypointloc.py --train "$train" --val "$test" --out "$work/keypointloc" \
    --steps "${STEPS_KPL:-20000}" --batch "${BATCH:-32}"
for m in detector classifier keypointloc; do $py training/model_card.py "$work/$m"; done
echo "reproduce_models: done; models and cards in assets/models/"
