#!/usr/bin/env bash
# Regenerates the user guide's screenshots from real recorded data: a T2
# run recorded headless into an earlier session (and solved), then the app's
# scripted walk-through (calibration, three runs button by button, feedback
# with the solver's results, overlay, runs and the athlete's trend, Compare
# side by side and superimposed, drawings on the video, athlete screen, a
# short study from the Studies tab)
# under Xvfb, at 1280×800 (docs/screenshots/) and 1920×1080
# (docs/screenshots/1920x1080/); the exported figure and the PDF report's
# page beside them.
# Usage: scripts/walkthrough.sh [OUT_DIR]   (needs Xvfb, and pdftoppm for
# the report's page; BIN=… to choose the binary). Run it on a quiet
# machine: on a loaded one the synthetic camera drops frames and the solves
# are (rightly) invalid.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-target/release/poolside}
OUT=${1:-docs/screenshots}
# Each size starts from empty app storage (XDG_DATA_HOME), as a new user
# does: a window size and panel widths saved by an earlier run would win.
for size in ${SIZES:-1280x800 1920x1080}; do
  dir=$OUT
  [ "$size" = 1280x800 ] || dir=$OUT/$size
  mkdir -p "$dir"
  DATA=$(mktemp -d)/data
  run=$("$BIN" record --simulate --technique t2 --seed 7 --duration 10 --sim-imus \
    --session "$DATA/2026-12-14_earlier" --athlete DEMO --description "UUS T2 trial" | tail -1)
  "$BIN" solve "$run" >/dev/null
  Xvfb :97 -screen 0 "${size}x24" -nolisten tcp >/dev/null 2>&1 &
  xvfb=$!
  sleep 1
  DISPLAY=:97 XDG_DATA_HOME=$(mktemp -d) POOLSIDE_WINDOW_SIZE=$size POOLSIDE_DATA="$DATA" POOLSIDE_WALKTHROUGH="$dir" "$BIN" || true
  kill $xvfb; wait $xvfb 2>/dev/null || true
  if [ "$size" = 1280x800 ]; then
    png=$(ls "$DATA"/exports/*_feedback.png | head -1)
    cp "$png" "$OUT/export-feedback.png"
    pdf=$(ls "$DATA"/exports/*_report.pdf | head -1)
    if command -v pdftoppm >/dev/null; then
      pdftoppm -png -r 60 -singlefile "$pdf" "$OUT/export-report"
    else
      echo "pdftoppm not found (apt-get install poppler-utils): $OUT/export-report.png not refreshed" >&2
    fi
  fi
  echo "$size: data in $DATA; screenshots in $dir"
done
