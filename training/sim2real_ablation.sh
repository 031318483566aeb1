#!/usr/bin/env bash
# The detector's sim-to-real steps, one at a time, measured on the real split: each row
# fine-tunes the shipped detector for STEPS steps (default 1500) with one more step of
# the recipe than the row before, then vton-eval measures it on the real evaluation split
# (assets/real/ccp_eval) and the synthetic test split. Resumable (finished rows are kept).
#
# usage: training/sim2real_ablation.sh SYNTH_TRAIN_INDEX REAL_TRAIN_INDEX SYNTH_TEST_INDEX [WORK_DIR]
#   REAL_TRAIN_INDEX: training/convert_ccp.py --splits train output (it has shoe masks)
#   env STEPS (default 1500), THREADS (default 1; two rows can run at once)
set -euo pipefail
cd "$(dirname "$0")/.."
synth=$1 real=$2 test=$3 work=${4:-runs/ablation}
steps=${STEPS:-1500}
threads=${THREADS:-1}
py=/usr/bin/python3
mkdir -p "$work"
[ -f "$work/shipped_detector.pt" ] || (cd training && $py -m vton_train.from_onnx detector \
    ../assets/models/detector.onnx "$work/shipped_detector.pt")
declare -A rows=(
  [1_synthetic_only]="--train $synth"
  [2_real_mixed]="--train $synth $real $real"
  [3_plus_paste]="--train $synth $real $real --cutouts $real --paste 0.3"
  [4_plus_strong]="--train $synth $real $real --cutouts $real --paste 0.3 --strong 0.6"
  [5_plus_text]="--train $synth $real $real --cutouts $real --paste 0.3 --strong 0.6 --text 0.15"
)
for row in $(printf '%s\n' "${!rows[@]}" | sort); do
  out="$work/$row"
  if [ ! -f "$out/detector.onnx" ] || [ ! -f "$out/real.json" ]; then
    echo "ablation: $row (${rows[$row]})"
    # shellcheck disable=SC2086
    $py training/train_detector.py ${rows[$row]} --out "$out" --steps "$steps" --lr 0.001 \
        --init "$work/shipped_detector.pt" --freeze-bn --threads "$threads" --log-every 250 | grep -E "^step .*000/|after"
    build/release/tools/vton-eval --data assets/real/ccp_eval/index.json --detector "$out/detector.onnx" \
        --no-clips --no-timing --json "$out/real.json" >/dev/null 2>&1
    build/release/tools/vton-eval --data "$test" --detector "$out/detector.onnx" \
        --no-clips --no-timing --json "$out/synthetic.json" >/dev/null 2>&1
  fi
done
echo
echo "| detector fine-tune ($steps steps from the shipped model) | real AP50 | real recall | real FP/image | synthetic AP50 |"
echo "|---|---|---|---|---|"
for row in $(printf '%s\n' "${!rows[@]}" | sort); do
  $py - "$work/$row" "$row" <<'EOF'
import json, sys
r = json.load(open(sys.argv[1] + "/real.json")); s = json.load(open(sys.argv[1] + "/synthetic.json"))
print(f"| {sys.argv[2]} | {r['ap50']:.3f} | {r['recall']:.3f} | {r['false_positives_per_image']:.2f} | {s['ap50']:.3f} |")
EOF
done
