#!/usr/bin/env bash
# docs/contact_sheet.png: eight stills, one every 2.5 s, of the simulated robot gesturing to a 20 s utterance
# with the shipped default model (the model's 3D skeleton beside the robot), and docs/render_frame.png,
# the README picture (one of them, full size).
#
#   tools/make_contact_sheet.sh [WORK_DIR]
#
# About two minutes on 2 CPU cores (espeak-ng, gesture-robot render, ffmpeg).
set -euo pipefail
cd "$(dirname "$0")/.."
WORK_DIR="${1:-$(mktemp -d -t gesture-robot-sheet.XXXXXX)}"
mkdir -p "$WORK_DIR"
TEXT='<speak>Good morning, everyone. Today I want to show you <emphasis>three</emphasis> things.
<break time="1500ms"/> First, this one here, on the left, is very <emphasis>small</emphasis>.
<break time="1200ms"/> But the other one, over there, is much <emphasis>bigger</emphasis>, and it moves.
<break time="1500ms"/> So, what do we do now? We <emphasis>build</emphasis> it together.</speak>'
espeak-ng -m -v en-us+m3 -s 150 -w "$WORK_DIR/utterance.wav" "$TEXT"
gesture-robot -q render "$WORK_DIR/utterance.wav" -o "$WORK_DIR/robot.mp4" --skeleton --camera three_quarter \
    --still docs/render_frame.png --still-at 9.6
ffmpeg -y -loglevel error -ss 1.25 -i "$WORK_DIR/robot.mp4" \
    -vf "fps=1/2.5,scale=320:-1,tile=4x2:padding=4:color=white" -frames:v 1 docs/contact_sheet.png
echo "wrote docs/contact_sheet.png and docs/render_frame.png (video: $WORK_DIR/robot.mp4)"
