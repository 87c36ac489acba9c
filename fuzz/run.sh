#!/usr/bin/env bash
# Runs the fuzz targets (all, or those named) one after the other, each for
# MAX_TOTAL_TIME seconds or RUNS inputs, whichever comes first (defaults:
# 600 s, 1,000,000), and prints one summary line per target. See
# docs/FUZZING.md. Needs cargo-fuzz and a nightly toolchain.
#
#   fuzz/run.sh                      # every target
#   fuzz/run.sh heart_csv scenario_toml
#   RUNS=100000 MAX_TOTAL_TIME=60 fuzz/run.sh
#   BUILD=0 fuzz/run.sh heart_mcap    # the last build, as it is
#
# New inputs go to fuzz/target/corpus/<target>/ (the seeds in
# fuzz/corpus/<target>/ are only read), logs to fuzz/target/logs/, and a
# crashing input to fuzz/artifacts/<target>/.
set -uo pipefail
cd "$(dirname "$0")"
runs=${RUNS:-1000000}
max_total_time=${MAX_TOTAL_TIME:-600}
if [ $# -gt 0 ]; then
    targets=("$@")
else
    mapfile -t targets < <(cargo +nightly fuzz list)
fi
# Build once (BUILD=0: use the last build), then run the binaries: every
# target fuzzes the same build.
if [ "${BUILD:-1}" != 0 ]; then
    cargo +nightly fuzz build || exit 2
fi
bin_dir=target/x86_64-unknown-linux-gnu/release
mkdir -p target/logs
status=0
for t in "${targets[@]}"; do
    mkdir -p "target/corpus/$t" "artifacts/$t"
    log="target/logs/$t.log"
    start=$(date +%s)
    nice -n 10 "$bin_dir/$t" -artifact_prefix="artifacts/$t/" \
        "target/corpus/$t" "corpus/$t" -runs="$runs" -max_total_time="$max_total_time" -timeout=10 \
        -rss_limit_mb=2048 -print_final_stats=1 >"$log" 2>&1
    rc=$?
    elapsed=$(($(date +%s) - start))
    execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log")
    rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log")
    last=$(grep -E '^#[0-9]+' "$log" | tail -n 1 | grep -oE 'cov: [0-9]+ ft: [0-9]+ corp: [0-9]+/[^ ]+')
    if [ $rc -eq 0 ]; then
        result=ok
    else
        result="FAILED (exit $rc, see fuzz/$log)"
        status=1
    fi
    echo "$t: ${execs:-?} inputs in ${elapsed} s (${rate:-?}/s), ${last:-no coverage line}: $result"
done
exit $status
