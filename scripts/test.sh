#!/usr/bin/env bash
# Every test, in named stages (all of them by default, in this order):
#   cpp       the C++ tests (CTest) of the core, PCL's reference filter included
#   python    the Python tests, against the installed package
#   nopcl     the extension and CTest built without PCL
#   sanitize  the core under AddressSanitizer + UndefinedBehaviorSanitizer (scripts/sanitize.sh)
#   fuzz      a short, deterministic fuzzing pass over every reader family (fuzz/run.sh --short)
#
#   bash scripts/test.sh                 set up, then every stage (what CI runs)
#   bash scripts/test.sh python fuzz     set up, then these stages
#   bash scripts/test.sh --quick         no reinstall where the package is installed; CTest and the
#                                        Python tests not marked slow
# Each stage's wall time is printed when it ends, and all of them at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
quick=0
stages=()
for a in "$@"; do
  case $a in
    --quick) quick=1 ;;
    cpp | python | nopcl | sanitize | fuzz) stages+=("$a") ;;
    *) echo "usage: $0 [--quick] [cpp] [python] [nopcl] [sanitize] [fuzz]" >&2; exit 2 ;;
  esac
done
((${#stages[@]})) || { ((quick)) && stages=(cpp python) || stages=(cpp python nopcl sanitize fuzz); }
source scripts/python_env.sh
summary=()
timed() {   # timed NAME COMMAND...: run, print and remember the wall time
  local name=$1 start=$SECONDS
  shift
  echo "test.sh: stage $name"
  "$@"
  summary+=("$name $((SECONDS - start)) s")
  echo "test.sh: stage $name done in $((SECONDS - start)) s"
}

setup() {
  if ((quick)) && "$PYTHON" -c "import sprintblur._core" 2>/dev/null; then
    echo "test.sh: --quick: the installed package as it is (run without --quick to reinstall)"
  else
    bash scripts/setup.sh
  fi
}

stage_cpp() {
  local build=build/cpp-tests
  cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DSPRINTBLUR_BUILD_PYTHON=OFF \
    -DSPRINTBLUR_BUILD_TESTS=ON -DSPRINTBLUR_BUILD_BENCHMARKS=ON -Wno-dev >/dev/null
  cmake --build "$build" -j"$(nproc)"
  ctest --test-dir "$build" --output-on-failure
}

stage_python() {
  # From outside the tree, so that the tests exercise the installed package.
  local marks=()
  ((quick)) && marks=(-m "not slow")
  "$PYTHON" -m pytest -q -p no:cacheprovider "${marks[@]}" "$PWD/tests/python" --rootdir "$PWD"
}

stage_nopcl() {
  local nopcl=build/no-pcl
  cmake -S . -B "$nopcl" -DCMAKE_BUILD_TYPE=Release -DSPRINTBLUR_PCL_REFERENCE=OFF -DSPRINTBLUR_BUILD_PYTHON=ON \
    -DSPRINTBLUR_BUILD_TESTS=ON -Wno-dev -DPython_EXECUTABLE="$(command -v "$PYTHON")" \
    -Dpybind11_DIR="$("$PYTHON" -m pybind11 --cmakedir)" >/dev/null
  cmake --build "$nopcl" -j"$(nproc)"
  ctest --test-dir "$nopcl" --output-on-failure
  if ldd "$nopcl"/_core*.so | grep -q libpcl; then echo "test.sh: _core links PCL with the reference off" >&2; exit 1; fi
  (cd "$nopcl" && "$PYTHON" -c "import _core; assert not _core.HAS_PCL_REFERENCE; print('test.sh: _core without PCL imports')")
}

stage_sanitize() { bash scripts/sanitize.sh; }
stage_fuzz() { bash fuzz/run.sh --short; }

timed setup setup
for s in "${stages[@]}"; do
  timed "$s" "stage_$s"
done
echo "test.sh: passed; stage times: $(IFS=,; echo "${summary[*]}" | sed 's/,/, /g')"
