#!/usr/bin/env bash
# Every test: set everything up, build and run the C++ tests (CTest), then the Python tests.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
PYTHON=${PYTHON:-python3}
build=build/cpp-tests
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DSPRINTBLUR_BUILD_PYTHON=OFF \
  -DSPRINTBLUR_BUILD_TESTS=ON -DSPRINTBLUR_BUILD_BENCHMARKS=ON -Wno-dev >/dev/null
cmake --build "$build" -j"$(nproc)"
ctest --test-dir "$build" --output-on-failure
# Run from outside the tree so the tests exercise the installed package.
"$PYTHON" -m pytest -q -p no:cacheprovider "$PWD/tests/python" --rootdir "$PWD"
