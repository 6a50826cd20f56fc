#!/usr/bin/env bash
# A longer fuzzing campaign (tests/fuzz/README.md): each harness in turn, one process at a time,
# niced, for the given minutes each, resuming after a finding until its time is used. Inputs
# that grow coverage collect in BUILD/tests/fuzz/corpus/<harness>, findings in .../artifacts/.
#   bash tests/fuzz/fuzz_long.sh BUILD MINUTES [HARNESS...]   (default: every harness)
# e.g. bash tests/fuzz/fuzz_long.sh build-fuzz 30 nrrd experiment
set -euo pipefail
cd "$(dirname "$0")/../.."
build=${1:?usage: fuzz_long.sh BUILD MINUTES [HARNESS...]}
minutes=${2:?usage: fuzz_long.sh BUILD MINUTES [HARNESS...]}
shift 2
harnesses=("$@")
[ ${#harnesses[@]} -gt 0 ] || harnesses=(dat gzip inv3 nifti nrrd raw experiment)
work=$build/tests/fuzz
mkdir -p "$work/artifacts" "$work/logs"
for name in "${harnesses[@]}"; do
  mkdir -p "$work/corpus/$name"
  budget=$((minutes * 60))
  start=$SECONDS
  run=0
  # A finding ends libFuzzer's run; the loop starts it again for the time left, so that one
  # shallow crash does not stop the campaign (its input is kept in artifacts/).
  while [ $((SECONDS - start)) -lt "$budget" ]; do
    run=$((run + 1))
    left=$((budget - (SECONDS - start)))
    log=$work/logs/$name-$run.log
    # CPU seconds (user + sys) of the run go to the end of its log: niced, the fuzzer gets
    # less than the wall time on a busy machine, and the campaign's report counts CPU time.
    status=0
    { TIMEFORMAT='cpu_seconds %U %S'
      time nice -n 19 "$build/fuzz_$name" -rss_limit_mb=2048 -malloc_limit_mb=512 -timeout=30 \
        -max_total_time="$left" -print_final_stats=1 -artifact_prefix="$work/artifacts/$name-" \
        "$work/corpus/$name" "tests/fuzz/seeds/$name" >"$log" 2>&1 || status=$?; } 2>>"$log"
    [ "$status" = 0 ] || echo "fuzz_long: $name run $run found something (status $status): $log"
  done
  execs=$(grep -h 'stat::number_of_executed_units' "$work/logs/$name"-*.log | awk '{s += $2} END {print s + 0}')
  cpu=$(grep -h '^cpu_seconds' "$work/logs/$name"-*.log | awk '{s += $2 + $3} END {printf "%.0f", s}')
  echo "fuzz_long: $name: $run runs, $execs executions, ${cpu} CPU s in $((SECONDS - start)) s"
done
