#!/usr/bin/env bash
# Reproduce the default model shipped as gesture_robot/data/demo_model.pt (card: gesture_robot/data/demo_model.md).
#
#   tools/make_demo_model.sh [WORK_DIR]
#
# 1. writes the synthetic gesture corpus (80 takes x 30 s; gesture units with phases, handedness, space and
#    stroke shapes; speech from every installed TTS voice EXCEPT the held-out ones below, with room noise),
# 2. writes held-out test speech: 6 takes spoken only by voices the model never hears in training, each as
#    three sox-processed copies (16 kHz; 44.1 kHz with reverberation; 48 kHz high-passed and 8 dB quieter),
# 3. trains SpeechE + MotionD (the regression) from MFCC with a 0.5 s lookahead (10 future frames),
# 4. fits the sampler onto it (train --stage sampler: a 4-component mixture density model, draws low-passed,
#    each mixture component kept from frame to frame with probability 0.85),
# 5. evaluates it on the corpus' test split (Table 1 + gesture statistics) and on the held-out speech
#    (gesture statistics), writing both tables to WORK_DIR,
# 6. copies the model into the package. The corpus, states and loss curves stay in WORK_DIR.
# About 20 minutes on 2 free CPU cores. Same seed, TTS versions and torch build -> same model. The corpus is
# the one before synth-corpus put room tone, hum, breaths and clicks in its pauses (--no-pause-sounds);
# tools/make_robust_models.sh is the recipe with them and with damaged copies (issue 23; not shipped).
set -euo pipefail
cd "$(dirname "$0")/.."
WORK_DIR="${1:-$(mktemp -d -t gesture-robot-demo.XXXXXX)}"
mkdir -p "$WORK_DIR"
# shellcheck source=tools/heldout_speech.sh
source tools/heldout_speech.sh  # HELD_OUT, NOT_HELD_OUT, heldout_audio

gesture-robot synth-corpus "$WORK_DIR/corpus" --takes 80 --seconds 30 --seed 0 --speakers "$NOT_HELD_OUT" --no-pause-sounds
gesture-robot synth-corpus "$WORK_DIR/heldout" --takes 6 --seconds 30 --seed 7 --speakers "$HELD_OUT" --no-pause-sounds
heldout_audio "$WORK_DIR/heldout" "$WORK_DIR/heldout_audio"

gesture-robot train "$WORK_DIR/corpus" -o "$WORK_DIR/demo_model.pt" \
    --recipe mfcc --past-frames 10 --future-frames 10 \
    --bottleneck 40 --dae-positions --dae-learning-rate 1e-3 --dae-epochs 20 \
    --frame-widths 128,128 --gru-units 64 --speech-epochs 30 --patience 6 \
    --speech-batch 512 --chunk-frames 32 --no-augment --threads 1 --seed 0 --no-progress
gesture-robot train "$WORK_DIR/corpus" -o "$WORK_DIR/demo_model.pt" --stage sampler --mixtures 4 --smoothing 0.5 --spread 1.5 --persistence 0.85 \
    --epochs 40 --patience 6 --threads 1 --seed 0 --no-progress

gesture-robot evaluate "$WORK_DIR/corpus" --model "$WORK_DIR/demo_model.pt" \
    -o "$WORK_DIR/table1.csv" --gestures-csv "$WORK_DIR/gestures_corpus.csv"
gesture-robot evaluate "$WORK_DIR/heldout_audio" --model "$WORK_DIR/demo_model.pt" --per-file \
    --gestures-csv "$WORK_DIR/gestures_heldout.csv"

cp "$WORK_DIR/demo_model.pt" gesture_robot/data/demo_model.pt
echo "default model: gesture_robot/data/demo_model.pt (tables and loss curves in $WORK_DIR)"
