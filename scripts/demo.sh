#!/usr/bin/env bash
# The main job: set everything up, then run the chain on the built-in default data.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/python_env.sh
bash scripts/setup.sh
"$PYTHON" -m sprintblur demo "$@"
