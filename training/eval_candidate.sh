#!/usr/bin/env bash
# Measures a candidate model on every split, the way a model change is judged (issue 27):
# the real splits first, then renders, single frames and tracked clips; no ceilings and no
# timing, so that a candidate takes about 2 minutes on the 2-core machine. Compare runs with
# training/compare_evals.py.
#
#   training/eval_candidate.sh OUT_DIR [vton-eval flags: --keypointloc F, --detector F, ...]
#   training/eval_candidate.sh runs/eval_shipped                     # the shipped models
#   training/eval_candidate.sh runs/eval_5f --keypointloc runs/kpl5f/keypointloc.onnx
#   /usr/bin/python3 training/compare_evals.py runs/eval_shipped runs/eval_5f
#
# Splits (each skipped with a note when missing): assets/real/ccp_eval, assets/real/focus_feet
# (committed); DATA/{test,unseen,demo}/index.json (training/reproduce_models.sh's test and
# unseen splits; demo: scripts/demo.sh's clip); DATA/clips12 and DATA/clips6u, 12 and 6 more
# clips of 60 frames (one or two clips sway with a single lost track), made here when missing.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:?usage: training/eval_candidate.sh OUT_DIR [vton-eval flags]}; shift
data=${DATA:-runs/data}
bin=build/release/tools
mkdir -p "$out"
eval_split() {  # NAME INDEX [flags]
  local name=$1 index=$2; shift 2
  if [ ! -f "$index" ]; then echo "eval_candidate: $name: no $index, skipped"; return; fi
  echo "eval_candidate: $name ($index) ..."
  "$bin/vton-eval" --data "$index" --no-timing --no-ceiling --json "$out/$name.json" "$@" > "$out/$name.md" 2> "$out/$name.log"
}
if [ ! -f "$data/clips12/test/index.json" ]; then
  "$bin/vton-synth" --out "$data/clips12" --split test --count 10 --seed 31 --clips 12 --clip-frames 60 \
    --assets canonical,court_hightop,loafer,chelsea_boot,pump,materials_variants_shoe --floors wood,tile,concrete,photo | tail -1
fi
if [ ! -f "$data/clips6u/unseen/index.json" ]; then
  "$bin/vton-synth" --out "$data/clips6u" --split unseen --count 10 --seed 33 --clips 6 --clip-frames 60 \
    --assets trail_runner --floors carpet | tail -1
fi
eval_split real assets/real/ccp_eval/index.json --no-clips --worst "$out/real" "$@"
eval_split focus assets/real/focus_feet/index.json --no-clips "$@"
for split in test unseen demo; do eval_split "$split" "$data/$split/index.json" "$@"; done
eval_split clips12 "$data/clips12/test/index.json" "$@"
eval_split clips6u "$data/clips6u/unseen/index.json" "$@"
# Shoe-free photos (clothing-dataset-small's held-out test folder, not mined for negatives):
# vton-infer has --models only, so the candidate's files are linked into one folder.
neg=${NEGATIVES:-$data/clothing_all/negatives}
if [ -f "$neg/test_part.json" ]; then
  echo "eval_candidate: negatives ($neg/test_part.json) ..."
  models="$out/models"; mkdir -p "$models"
  for n in detector classifier keypointloc; do ln -sf "$PWD/assets/models/$n.onnx" "$models/$n.onnx"; done
  args=("$@")
  for ((i = 0; i + 1 < ${#args[@]}; ++i)); do
    case ${args[i]} in --detector|--classifier|--keypointloc)
      ln -sf "$(realpath "${args[i+1]}")" "$models/${args[i]#--}.onnx";; esac
  done
  "$bin/vton-infer" --images "$neg/images" --models "$models" --out "$out/negatives_infer.json" > "$out/negatives.log" 2>&1
  /usr/bin/python3 training/count_drawn_on_negatives.py --index "$neg/test_part.json" --infer "$out/negatives_infer.json" \
    --json "$out/negatives.json" | tee "$out/negatives.txt"
else
  echo "eval_candidate: negatives: no $neg/test_part.json, skipped (training/README.md: the clothing negatives)"
fi
echo "eval_candidate: wrote $out/*.json, *.md (real worst frames: $out/real_frames.jpg)"
