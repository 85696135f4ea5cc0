#!/usr/bin/env bash
# Soak: the fault-injection matrix (tests/test_fault_injection.py: both vendors, a quiet and a
# starved machine) and the stopped daemon's whole range (tests/test_stopped_daemon.py: SIGSTOP of the
# daemon for 0.05, 0.2, 0.7 and 2 s, of its model for 2 s, three emulator stalls) repeated ROUNDS times
# (default 20), each round with its own stop schedule (GESTURE_ROBOT_SOAK_SEED). Not in CI (which runs
# the starved machine and the shortest stop sequence once per vendor): about 3.5 minutes a round on 2 cores.
# One test at a time (-n 0), not on the suite's two workers: its quiet machine is quiet.
#
#   bash tools/soak.sh [ROUNDS] [OUT_DIR] [SELECTION]
#
# SELECTION (optional): a pytest -k expression, to soak one case only (e.g. "op3-quiet" or
# "nao_dynamixel and SIGTERM"); the whole matrix takes both cores for about an hour.
# Prints one line per round and, at the end, the passed / failed count of every test id; each
# round's pytest output is kept in OUT_DIR (default: a new temporary folder), and for each run the
# servo-side judge or the record check failed, its evidence in OUT_DIR/round_N.evidence/CASE/
# (judge.txt: each violation's goals with their arrival stamps beside the record's planned and
# sent times; received.npz: all the emulator applied; the record and the daemon's log; see
# tests/fault_evidence.py). Exit status 1 when any test failed in any round.
set -uo pipefail
cd "$(dirname "$0")/.."

rounds="${1:-20}"
out="${2:-$(mktemp -d -t soak.XXXXXX)}"
selection=()
[ -n "${3:-}" ] && selection=(-k "$3")
mkdir -p "$out"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
export GESTURE_ROBOT_SOAK=1             # the quiet machine too (CI runs the starved one)

for round in $(seq 1 "$rounds"); do
    GESTURE_ROBOT_SOAK_SEED="$round" GESTURE_ROBOT_EVIDENCE_DIR="$out/round_$round.evidence" \
        python3 -m pytest -q -rA -n 0 -p no:cacheprovider "${selection[@]}" \
        tests/test_fault_injection.py tests/test_stopped_daemon.py >"$out/round_$round.log" 2>&1
    echo "round $round: $(tail -n 1 "$out/round_$round.log")"
done

python3 - "$out" <<'PY'
import collections
import pathlib
import re
import sys

counts: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
for log in sorted(pathlib.Path(sys.argv[1]).glob("round_*.log")):
    for line in log.read_text().splitlines():
        found = re.match(r"^(PASSED|FAILED|ERROR) (\S+)", line)
        if found:
            counts[found.group(2)][found.group(1)] += 1
failed = 0
for test, seen in sorted(counts.items()):
    failed += seen["FAILED"] + seen["ERROR"]
    print(f"{seen['PASSED']:3d} passed {seen['FAILED']:3d} failed {seen['ERROR']:3d} errors  {test}")
print(f"soak logs: {sys.argv[1]}")
sys.exit(1 if failed else 0)
PY
