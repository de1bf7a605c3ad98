#!/usr/bin/env bash
# The main job: set everything up, then run the chain on the built-in default data.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
sprintblur demo "$@"
