#!/usr/bin/env bash
# Fuzz every reader family with atheris, one process at a time, at low priority.
#   bash fuzz/run.sh --short            20,000 runs or 20 s a family (CI; about 2 minutes in all)
#   bash fuzz/run.sh --long [RUNS]      a campaign: RUNS executions a family (default 1,000,000)
#   bash fuzz/run.sh --long RUNS FAMILY...   only these families
# FUZZ_RUNS / FUZZ_SECONDS / FUZZ_SEED set the short mode; FUZZ_MAX_SECONDS caps a long run's family
# (0: no cap). The bag families run at tens of executions a second (rosbags opens a database
# each time): give them hours, or a cap.
# Seeds: build/fuzz/seeds (made by fuzz/make_seeds.py); the growing corpus: build/fuzz/corpus/FAMILY;
# findings (crashing inputs): build/fuzz/findings/FAMILY-*; logs: build/fuzz/logs/FAMILY.log.
# Exit status 1 when any family has a finding.
set -u
cd "$(dirname "$0")/.."
mode=${1:---short}
shift || true
runs=1000000
if [[ $mode == --long && $# -gt 0 && $1 =~ ^[0-9]+$ ]]; then runs=$1; shift; fi
families=("$@")
[[ ${#families[@]} -eq 0 ]] && families=(lvx lvx2 pcd ply las text npy npz rosbag1 rosbag2 cli)
out=build/fuzz
mkdir -p "$out/corpus" "$out/findings" "$out/logs"
python fuzz/make_seeds.py "$out/seeds" || exit 2
status=0
for fam in "${families[@]}"; do
    mkdir -p "$out/corpus/$fam"
    case $mode in
        # The short mode is the same pass every time: a fixed seed and a fixed number of runs
        # (FUZZ_SEED, FUZZ_RUNS), with a time cap for the slow families (FUZZ_SECONDS).
        --short) budget=(-runs="${FUZZ_RUNS:-20000}" -max_total_time="${FUZZ_SECONDS:-20}" -seed="${FUZZ_SEED:-1}") ;;
        --long) budget=(-runs="$runs" -max_total_time="${FUZZ_MAX_SECONDS:-0}") ;;
        *) echo "usage: $0 --short | --long [RUNS] [FAMILY...]" >&2; exit 2 ;;
    esac
    start=$(date +%s)
    nice -n 10 python fuzz/fuzz.py "$fam" -seeds="$out/seeds" "$out/corpus/$fam" "$out/seeds/$fam" \
        "${budget[@]}" -rss_limit_mb=2048 -timeout=20 -max_len=65536 -print_final_stats=1 \
        -artifact_prefix="$out/findings/$fam-" >"$out/logs/$fam.log" 2>&1
    rc=$?
    secs=$(( $(date +%s) - start ))
    execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$out/logs/$fam.log" | grep -o '[0-9]*$' | tail -1)
    printf '%-8s rc=%s  %s executions in %s s (%s/s)\n' "$fam" "$rc" "${execs:-?}" "$secs" \
        "$(( ${execs:-0} / (secs > 0 ? secs : 1) ))"
    [[ $rc -ne 0 ]] && status=1 && tail -30 "$out/logs/$fam.log"
done
exit $status
