# Sourced by tools/make_demo_model.sh and tools/make_robust_models.sh: the one home of the voices a
# model never hears in training, and of the three sox-processed copies each held-out take is judged on.
# shellcheck shell=bash

#: Voices left out of the training corpus and spoken only in the held-out takes (synth-corpus --speakers).
HELD_OUT='flite:slt,festival:cmu_us_slt_arctic_hts,espeak-ng:en-gb-x-gbcwmd+*,espeak-ng:*+f5'
#: Every other voice: the same list, each entry negated.
# shellcheck disable=SC2034  # used by the scripts that source this file
NOT_HELD_OUT="!${HELD_OUT//,/,!}"

# heldout_audio IN_DIR OUT_DIR: each IN_DIR/*.wav as three copies in OUT_DIR (16 kHz; 44.1 kHz with
# reverberation; 48 kHz high-passed and 8 dB quieter), so the evaluation hears rates and rooms training did not.
heldout_audio() {
    local wav stem
    mkdir -p "$2"
    for wav in "$1"/*.wav; do
        stem="$(basename "$wav" .wav)"
        sox "$wav" -r 16000 "$2/${stem}_16k.wav"
        sox "$wav" -r 44100 "$2/${stem}_44k_reverb.wav" reverb 25 50 40
        sox "$wav" -r 48000 "$2/${stem}_48k_quiet.wav" highpass 100 gain -8
    done
}
