#!/usr/bin/env bash
# Regenerates the user guide's screenshots from real recorded data: a T2
# run recorded headless into an earlier session (and solved), then the app's
# scripted walk-through (calibration, three runs button by button, feedback
# with the solver's results, overlay, runs, athlete screen) under Xvfb.
# Usage: scripts/walkthrough.sh [OUT_DIR]   (needs Xvfb; BIN=… to choose)
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-target/release/poolside}
OUT=${1:-docs/screenshots}
DATA=$(mktemp -d)/data
run=$("$BIN" record --simulate --technique t2 --seed 7 --duration 10 --sim-imus \
  --session "$DATA/2026-12-14_earlier" --athlete DEMO --description "UUS T2 trial" | tail -1)
"$BIN" solve "$run" >/dev/null
Xvfb :97 -screen 0 1400x900x24 >/dev/null 2>&1 &
xvfb=$!
trap 'kill $xvfb' EXIT
sleep 1
DISPLAY=:97 POOLSIDE_DATA="$DATA" POOLSIDE_WALKTHROUGH="$OUT" "$BIN"
echo "data in $DATA; screenshots in $OUT"
