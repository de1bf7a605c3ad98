#!/usr/bin/env bash
# Fuzz every reader family with atheris, one process at a time, at low priority.
#   bash fuzz/run.sh --short                 the CI pass: a fixed number of runs a family from seed 1,
#                                            an empty corpus and a fixed hash seed (about 3 minutes)
#   bash fuzz/run.sh --short FAMILY...       the same pass for some families
#   bash fuzz/run.sh --long [RUNS]           a campaign: RUNS executions a family (default 1,000,000)
#   bash fuzz/run.sh --long RUNS FAMILY...   only these families
# The short pass is deterministic: the same seed and run counts give the same inputs, coverage and
# result on any machine (no time budget decides where it stops; FUZZ_SEED and FUZZ_RUNS change it,
# FUZZ_RUNS applying to every family). A family that runs past FUZZ_HANG_SECONDS (default 900) fails.
# A campaign grows build/fuzz/corpus/FAMILY from run to run; FUZZ_MAX_SECONDS caps its families.
# Seeds: build/fuzz/seeds (made by fuzz/make_seeds.py); findings (failing inputs):
# build/fuzz/findings/FAMILY-*, including the input a crash of the fuzzing process left behind
# (FAMILY-crash-*: a stack overflow or an abort writes no libFuzzer artifact); logs:
# build/fuzz/logs/FAMILY.log. Exit status 1 when any family has a finding.
set -u
cd "$(dirname "$0")/.."
mode=${1:---short}
shift || true
runs=1000000
if [[ $mode == --long && $# -gt 0 && $1 =~ ^[0-9]+$ ]]; then runs=$1; shift; fi
families=("$@")
[[ ${#families[@]} -eq 0 ]] && families=(lvx lvx2 pcd ply las text npy npz rosbag1 rosbag2 cli net)
# Short-pass runs a family: 20,000 where an input takes under a millisecond or two; the bag readers
# open a database or an index for every input and the CLI starts a command, so fewer there.
declare -A short_runs=([rosbag1]=3000 [rosbag2]=1200 [cli]=3000 [net]=10000)
out=build/fuzz
mkdir -p "$out/corpus" "$out/findings" "$out/logs"
PYTHONHASHSEED=0 "${PYTHON:-python}" fuzz/make_seeds.py "$out/seeds" || exit 2
# Addresses the same on every run (id()-ordered containers in the readers otherwise change the path
# a pass takes); where the container forbids it the pass still runs, only no longer repeatable.
norandom=(setarch "$(uname -m)" -R)
"${norandom[@]}" true 2>/dev/null || { echo "fuzz: setarch -R refused; addresses stay randomised" >&2; norandom=(); }
status=0
for fam in "${families[@]}"; do
    case $mode in
        --short)
            # An empty corpus every time: what a fresh clone meets is what every checkout runs.
            corpus=$out/short-corpus/$fam
            rm -rf "$corpus"
            budget=(-runs="${FUZZ_RUNS:-${short_runs[$fam]:-20000}}" -seed="${FUZZ_SEED:-1}" -reload=0)
            limit=${FUZZ_HANG_SECONDS:-900} ;;
        --long)
            corpus=$out/corpus/$fam
            budget=(-runs="$runs" -max_total_time="${FUZZ_MAX_SECONDS:-0}")
            limit=0 ;;
        *) echo "usage: $0 --short [FAMILY...] | --long [RUNS] [FAMILY...]" >&2; exit 2 ;;
    esac
    mkdir -p "$corpus"
    # The target writes each input here before reading it: the last one is kept when the process dies.
    scratch=$PWD/$out/scratch/$fam
    rm -rf "$scratch"
    mkdir -p "$scratch"
    start=$(date +%s)
    PYTHONHASHSEED=0 RUST_BACKTRACE=0 SPRINTBLUR_FUZZ_DIR=$scratch timeout --signal=INT --kill-after=30 "$limit" \
        nice -n 10 "${norandom[@]}" "${PYTHON:-python}" fuzz/fuzz.py "$fam" -seeds="$out/seeds" "$corpus" "$out/seeds/$fam" \
        "${budget[@]}" -rss_limit_mb=2048 -timeout=60 -max_len=65536 -print_final_stats=1 \
        -artifact_prefix="$out/findings/$fam-" >"$out/logs/$fam.log" 2>&1
    rc=$?
    secs=$(( $(date +%s) - start ))
    execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$out/logs/$fam.log" | grep -o '[0-9]*$' | tail -1)
    cov=$(grep -o 'cov: [0-9]* ft: [0-9]*' "$out/logs/$fam.log" | tail -1)
    printf '%-8s rc=%s  %s executions in %s s (%s/s), %s\n' "$fam" "$rc" "${execs:-?}" "$secs" \
        "$(( ${execs:-0} / (secs > 0 ? secs : 1) ))" "${cov:-cov ?}"
    if [[ $rc -ne 0 ]]; then
        status=1
        # Died of a signal of its own (SIGSEGV, SIGABRT, SIGBUS, SIGFPE, SIGILL, SIGSYS) with no
        # artifact (a stack overflow, an abort): keep what it was reading. Not when it was stopped
        # from outside (SIGHUP, SIGINT, SIGKILL, SIGTERM) or timed out.
        if [[ $rc =~ ^(132|134|135|136|139|159)$ ]] && ! grep -q "Test unit written to" "$out/logs/$fam.log"; then
            left=$(find "$scratch" -type f | head -1)
            if [[ -n $left ]]; then
                keep=$out/findings/$fam-crash-$(sha1sum "$left" | cut -c1-16)
                cp "$left" "$keep"
                echo "$fam: the process died on the input kept as $keep"
            fi
        fi
        [[ $limit != 0 ]] && [[ $rc -eq 124 ]] && echo "$fam: ran past ${limit} s"
        tail -30 "$out/logs/$fam.log"
    fi
done
exit $status
