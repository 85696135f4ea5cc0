#!/usr/bin/env bash
# Reproduce the demo model shipped as gesture_robot/data/demo_model.pt (card: gesture_robot/data/demo_model.md).
#
#   tools/make_demo_model.sh [WORK_DIR]
#
# 1. writes a synthetic corpus (60 takes x 30 s of espeak-ng speech + BVH gestures that follow it),
# 2. trains SpeechE + MotionD on it from MFCC (the paper's input; it streams with a 20 ms window, where
#    segmented Praat prosody would hold frames back 0.5 s) with a 0.5 s lookahead (10 future frames) for live use,
# 3. copies the model into the package. The corpus, training states and loss curves stay in WORK_DIR.
# 3 to 10 minutes on 2 CPU cores. Same seed, espeak-ng version and torch build -> same model.
set -euo pipefail
cd "$(dirname "$0")/.."
WORK_DIR="${1:-$(mktemp -d -t gesture-robot-demo.XXXXXX)}"
mkdir -p "$WORK_DIR"

gesture-robot synth-corpus "$WORK_DIR/corpus" --takes 60 --seconds 30 --seed 0

gesture-robot train "$WORK_DIR/corpus" -o "$WORK_DIR/demo_model.pt" \
    --recipe mfcc --past-frames 10 --future-frames 10 \
    --bottleneck 40 --dae-epochs 20 \
    --frame-widths 128,128 --gru-units 64 --speech-epochs 40 --patience 8 \
    --speech-batch 512 --chunk-frames 32 --threads 1 --seed 0 --no-progress

cp "$WORK_DIR/demo_model.pt" gesture_robot/data/demo_model.pt
echo "demo model: gesture_robot/data/demo_model.pt (loss curves: $WORK_DIR/demo_model.losses.png)"
