#!/usr/bin/env bash
# Start a PulseAudio server with a 16 kHz mono null sink "vsink" for audio tests in CI.
#
# Recording from the sink's monitor (the default source) gives back bit-exactly what is played
# into the sink (paplay), so tests capture real audio through PortAudio's ALSA "pulse" device
# without a sound card. A keep-alive pacat writes silence into the sink: without it the sink
# suspends and the first seconds of a recording are lost.
#
# usage:  eval "$(tools/pulse-null-sink.sh start)"   # prints the exports to use (XDG_RUNTIME_DIR, ...)
#         tools/pulse-null-sink.sh stop
# As root, PulseAudio needs --disallow-exit and XDG_RUNTIME_DIR / HOME pointing at a fresh 0700
# folder (it refuses the usual root runtime dir); the folder is printed and kept in $STATE.
set -euo pipefail

STATE="${GESTURE_ROBOT_PULSE_STATE:-/tmp/gesture-robot-pulse.state}"

start() {
    local dir
    dir="$(mktemp -d /tmp/gesture-robot-pulse.XXXXXX)"
    chmod 0700 "$dir"
    # PULSE_SERVER from an earlier server would point pactl at the wrong socket.
    export XDG_RUNTIME_DIR="$dir" HOME="$dir" PULSE_SERVER="unix:$dir/pulse/native"
    local extra=()
    if [ "$(id -u)" = 0 ]; then extra+=(--system=no --disallow-exit); fi
    pulseaudio -n --daemonize=no --exit-idle-time=-1 "${extra[@]}" \
        -L module-native-protocol-unix \
        -L "module-null-sink sink_name=vsink rate=16000 channels=1" \
        -L module-always-sink >"$dir/pulseaudio.log" 2>&1 &
    local server_pid=$!
    for _ in $(seq 1 300); do
        if pactl info >/dev/null 2>&1; then break; fi
        if ! kill -0 "$server_pid" 2>/dev/null; then
            echo "pulse-null-sink: pulseaudio exited; log:" >&2; cat "$dir/pulseaudio.log" >&2; exit 1
        fi
        sleep 0.1
    done
    pactl info >/dev/null 2>&1 || { echo "pulse-null-sink: pactl info never answered" >&2; exit 1; }
    pactl set-default-sink vsink
    pactl set-default-source vsink.monitor
    pacat --playback --device=vsink --rate=16000 --channels=1 --format=s16le </dev/zero >/dev/null 2>&1 &
    local keepalive_pid=$!
    # Until the keep-alive stream is connected the monitor delivers nothing: wait for it.
    for _ in $(seq 1 100); do
        if [ -n "$(pactl list short sink-inputs 2>/dev/null)" ]; then break; fi
        sleep 0.05
    done
    printf 'XDG_RUNTIME_DIR=%s\nHOME_DIR=%s\nSERVER_PID=%s\nKEEPALIVE_PID=%s\n' \
        "$dir" "$dir" "$server_pid" "$keepalive_pid" >"$STATE"
    echo "export XDG_RUNTIME_DIR='$dir' PULSE_SERVER='unix:$dir/pulse/native'"
}

stop() {
    [ -f "$STATE" ] || exit 0
    # shellcheck disable=SC1090
    . "$STATE"
    kill "$KEEPALIVE_PID" 2>/dev/null || true
    kill "$SERVER_PID" 2>/dev/null || true
    rm -f "$STATE"
}

case "${1:-start}" in
    start) start ;;
    stop) stop ;;
    *) echo "usage: $0 start|stop" >&2; exit 2 ;;
esac
