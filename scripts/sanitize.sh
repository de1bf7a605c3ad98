#!/usr/bin/env bash
# The C++ core under AddressSanitizer + UndefinedBehaviorSanitizer:
#   1. the C++ tests (CTest), built with the sanitizers;
#   2. the core's pytest suites against a sanitized build of the extension `_core`, loaded from a
#      staged copy of the package (the installed package is left as it is).
# Exits non-zero on any sanitizer report or test failure. Builds are incremental in
# build/sanitize (override with SANITIZE_BUILD_DIR); the C++ tests and the extension share it, so
# the core and PCL's reference filter are compiled once.
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$PWD
PYTHON=$("${PYTHON:-python3}" -c 'import sys; print(sys.executable)')  # the real binary, not a shim
jobs=${JOBS:-$(nproc)}
build=${SANITIZE_BUILD_DIR:-$repo/build/sanitize}
stage=$build/stage
log=$build/sanitize.log
san="-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all"
start=$(date +%s)

# -O1 -g: quick to build, fast enough to run, readable traces; NDEBUG left out so asserts run too.
cmake -S . -B "$build" -Wno-dev -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g" -DCMAKE_CXX_FLAGS="$san" \
  -DCMAKE_EXE_LINKER_FLAGS="$san" -DCMAKE_SHARED_LINKER_FLAGS="$san" -DCMAKE_MODULE_LINKER_FLAGS="$san" \
  -DSPRINTBLUR_BUILD_PYTHON=ON -DSPRINTBLUR_BUILD_TESTS=ON -DSPRINTBLUR_BUILD_BENCHMARKS=ON \
  -DPython_EXECUTABLE="$PYTHON" -Dpybind11_DIR="$("$PYTHON" -m pybind11 --cmakedir)" >/dev/null
cmake --build "$build" -j"$jobs"
built=$(date +%s)

: >"$log"
# Any report also fails the job when some path let the process go on (belt and braces).
check_log() {
  if grep -qE "ERROR: (Address|Leak)Sanitizer|runtime error:|SUMMARY: (Address|UndefinedBehavior)Sanitizer" "$log"; then
    echo "sanitize.sh: sanitizer report, see $log" >&2
    exit 1
  fi
}

# 1. C++ tests: plain executables, so leaks are checked too.
# A failing test does not stop the Python part; the job still fails at the end.
failed=0
ASAN_OPTIONS=detect_leaks=1:halt_on_error=1:abort_on_error=0 \
UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 \
  ctest --test-dir "$build" --output-on-failure -j"$jobs" 2>&1 | tee -a "$log" || failed=1
check_log
ctest_done=$(date +%s)

# 2. The package staged with the sanitized extension beside it.
rm -rf "$stage"
mkdir -p "$stage"
cp -r python/sprintblur "$stage/sprintblur"
find "$stage/sprintblur" \( -name '_core*.so' -o -name '__pycache__' \) -prune -exec rm -rf {} +
cp "$build"/_core*.so "$stage/sprintblur/"
# The editable install puts a redirecting finder ahead of PYTHONPATH; drop it for this run.
cat >"$stage/sitecustomize.py" <<'EOF'
import sys
sys.meta_path[:] = [f for f in sys.meta_path if "ScikitBuildRedirectingFinder" not in type(f).__name__]
EOF
preload="$(gcc -print-file-name=libasan.so):$(gcc -print-file-name=libubsan.so)"
run_sanitized() {
  # Python keeps its objects until exit by design: leak detection would only report those.
  env PYTHONPATH="$stage" LD_PRELOAD="$preload" PYTHONDONTWRITEBYTECODE=1 \
    ASAN_OPTIONS=detect_leaks=0:halt_on_error=1:abort_on_error=0 \
    UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 "$PYTHON" "$@"
}
core=$(cd "$build" && run_sanitized -c 'import sprintblur._core as c; print(c.__file__)')
case "$core" in
  "$stage"/*) echo "sanitized core: $core" ;;
  *) echo "sanitize.sh: the tests would import $core, not the sanitized build" >&2; exit 1 ;;
esac
suites=(test_correction.py test_sor.py test_core_limits.py test_extraction.py)
# --capture=sys: pytest's default fd capture would swallow a report written as the process dies.
(cd "$build" && run_sanitized -m pytest -q -p no:cacheprovider --capture=sys --rootdir "$repo" \
  "${suites[@]/#/$repo/tests/python/}") 2>&1 | tee -a "$log" || failed=1
check_log
end=$(date +%s)
times="build $((built - start)) s, C++ tests $((ctest_done - built)) s, Python suites $((end - ctest_done)) s"
if [ "$failed" -ne 0 ]; then
  echo "sanitize.sh: no sanitizer report, but tests failed ($times); see $log" >&2
  exit 1
fi
echo "sanitize.sh: clean ($times)"
