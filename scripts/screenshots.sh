#!/usr/bin/env bash
# The report's screenshots in docs/, taken by headless Chromium from a report folder (default: the
# demo's, ./sprintblur-demo; run `sprintblur demo` first):
#   docs/report_view3d.png   the 3-D view at frame 40 (original, proposed, deskew)
#   docs/report_sprint.png   the sprint page: summary, velocity with the splits, per-step bars
#   bash scripts/screenshots.sh [REPORT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
report=$(realpath "${1:-sprintblur-demo}")
[[ -f $report/index.html && -f $report/sprint/index.html ]] || { echo "no report with a sprint page in $report" >&2; exit 2; }
browser=$(command -v chromium || command -v chromium-browser || command -v google-chrome) ||
  { echo "needs headless Chromium (apt-get install chromium)" >&2; exit 2; }
profile=$(mktemp -d)
trap 'rm -rf "$profile"' EXIT
shot() {   # shot OUT.png WIDTH HEIGHT URL
  "$browser" --headless --disable-gpu --no-sandbox --no-first-run --user-data-dir="$profile" --hide-scrollbars \
    --window-size="$2,$3" --virtual-time-budget=5000 --screenshot="$1" "$4" 2>/dev/null
  echo "screenshots: $1"
}
shot docs/report_view3d.png 1100 700 "file://$report/index.html#frame=40"
shot docs/report_sprint.png 1000 2050 "file://$report/sprint/index.html"
