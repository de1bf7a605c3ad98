#!/usr/bin/env bash
# Sets up everything sprintblur needs on a Debian machine: the system libraries (PCL, Eigen,
# nanoflann, Catch2; Chromium with the test extra), then the package itself with `pip install .`,
# into the interpreter that scripts/python_env.sh picks (a virtual environment: the active one, or
# the checkout's .venv).
#   SPRINTBLUR_EXTRAS   pip extras to install (default: test,recognition)
#   PYTHON              install into this interpreter instead
set -euo pipefail
cd "$(dirname "$0")/.."

extras=${SPRINTBLUR_EXTRAS:-test,recognition}
debian_packages=(libpcl-dev libeigen3-dev libnanoflann-dev catch2 build-essential)
# Headless Chromium opens the report's page in the tests (its 3-D view, driven by its controls).
if [[ ",$extras," == *",test,"* ]]; then debian_packages+=(chromium fonts-liberation); fi
missing=()
for p in "${debian_packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "setup: installing Debian packages: ${missing[*]}"
  SUDO=""; [[ $(id -u) -ne 0 ]] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

source scripts/python_env.sh
echo "setup: installing into $PYTHON"
command -v cmake >/dev/null || "$PYTHON" -m pip install -q "cmake>=3.18"
# The sanitizer job configures the extension with CMake directly, outside pip's build isolation.
"$PYTHON" -c "import pybind11" 2>/dev/null || "$PYTHON" -m pip install -q "pybind11>=2.12"
# PyTorch for the recognition study, pinned: this machine image serves 2.13.0 as a CPU build,
# where an open range could pull a CUDA build of several GB.
if ! "$PYTHON" -c "import torch" 2>/dev/null; then
  echo "setup: pip install torch==2.13.0"
  "$PYTHON" -m pip install -q "torch==2.13.0"
fi
echo "setup: pip install .[${extras}]"
"$PYTHON" -m pip install -q ".[${extras}]"
