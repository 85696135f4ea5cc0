#!/usr/bin/env bash
# Installs everything gesture-robot needs on a fresh Debian (12 or newer) machine:
# the Debian packages (PortAudio, espeak-ng, flite, festival and its English voices, offscreen GL, PulseAudio for CI audio, ffmpeg),
# then PyTorch 2.13.0 (CPU build) and the package itself, editable, with its test extras; last, librosa's numba cache, once.
set -euo pipefail
cd "$(dirname "$0")/.."

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

DEBIAN_PACKAGES=(
    libportaudio2          # sounddevice (microphone, speakers)
    libsndfile1            # soundfile (WAV/FLAC/OGG/MP3)
    espeak-ng              # speech for tests and the synthetic corpus
    flite festival festvox-kallpc16k festvox-kdlpc16k festvox-us-slt-hts   # the corpus' other TTS voices
    libegl1 libgl1-mesa-dri libosmesa6   # MuJoCo offscreen rendering (MUJOCO_GL=egl or osmesa)
    pulseaudio pulseaudio-utils          # a null-sink audio server for capture tests
    ffmpeg sox             # video muxing and audio checks
    chromium chromium-driver   # the browser console's tests (headless, through Selenium)
    alsa-utils             # its recorded voice prompts: human speech the bandwidth tests judge the guard on
)
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${DEBIAN_PACKAGES[@]}"

# torch first and pinned: an unpinned torch would pull a multi-GB CUDA build.
python3 -m pip install --quiet "torch==2.13.0"
python3 -m pip install --quiet -e ".[test]"
python3 -c "import torch; print('torch', torch.__version__, 'cuda' if torch.cuda.is_available() else 'cpu')"

# librosa's numba kernels compiled once, here, by one process (about 50 s on a busy 2-core machine):
# numba writes a cached gufunc as two files (kernel, wrapper) with no lock between them (numba issue
# 10128), so two processes compiling at once can leave one's kernel beside the other's wrapper, and
# the next call (onset detection in evaluate's beat consistency) dies of a segmentation fault.
python3 -c "import numpy as np, librosa.filters; from gesture_robot.model.field_metrics import audio_onsets_s
audio_onsets_s(np.zeros(16000, np.float32), 16000); librosa.filters.mel(sr=16000, n_fft=512)"
