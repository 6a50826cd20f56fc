#!/bin/bash
# One shard of a sweep per task of a Slurm job array, then a dependent job joining them
# (experiments/README.md, "Sweeps over many machines"):
#
#   jobid=$(sbatch --parsable --array=0-7 experiments/tools/slurm_array.sh run EXP.xml OUT [opts])
#   sbatch --dependency=afterok:$jobid --wrap "experiments/tools/slurm_array.sh merge OUT"
#
# `run`: task T of an array of N tasks runs `sortlast run EXP.xml --shard auto
# --out OUT/shard-T [opts]`: the executable reads the shard, the task's position in the array,
# from SLURM_ARRAY_TASK_ID/MIN/MAX/STEP itself, so any --array range works, one task per shard
# (`--shard I/N` in [opts] gives the slice instead). `merge`: `sortlast merge OUT/shard-*
# --out OUT/merged`, which refuses an incomplete or unfinished set of shards; it is submitted
# with --wrap, so that this file's #SBATCH --array does not make the merge an array too.
# `afterok` starts it only once every task has succeeded. A failed task resubmitted alone
# continues its shard's journal: `sbatch --array=5 slurm_array.sh run EXP.xml OUT --shard 5/8
# --resume` (a one-task array cannot tell its slice, hence --shard).
#
# The #SBATCH lines are defaults; sbatch's command-line options override them (--array in
# particular: one task per shard wanted). SORTLAST names the executable (default: `sortlast`
# on PATH, as `pip install .` puts it).
#SBATCH --job-name=sortlast-sweep
#SBATCH --array=0-3
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=2
#SBATCH --time=02:00:00
#SBATCH --output=sortlast-sweep-%A_%a.log
set -euo pipefail

sortlast=${SORTLAST:-sortlast}
usage() {
  echo "usage: slurm_array.sh run EXPERIMENT.xml OUT [sortlast run options...]" >&2
  echo "       slurm_array.sh merge OUT [sortlast merge options...]" >&2
  exit 2
}
[[ $# -ge 2 ]] || usage
mode=$1
shift

case $mode in
  run)
    [[ $# -ge 2 ]] || usage
    experiment=$1 out=$2
    shift 2
    if [[ -z ${SLURM_ARRAY_TASK_ID:-} ]]; then
      echo "slurm_array.sh: SLURM_ARRAY_TASK_ID is not set: submit with sbatch --array" >&2
      exit 2
    fi
    # As many simulations at once as the task has cores, and the slice from the array, unless
    # [opts] say otherwise (a failed task resubmitted alone: --array=5 ... --shard 5/8 --resume).
    jobs=(--jobs "${SLURM_CPUS_PER_TASK:-1}")
    shard=(--shard auto)
    for option in "$@"; do
      [[ $option == --jobs* || $option == -j* ]] && jobs=()
      [[ $option == --shard* ]] && shard=()
    done
    # {shard} is replaced by the executable with the shard's index (0 .. N-1).
    exec "$sortlast" run "$experiment" "${shard[@]}" --out "$out/shard-{shard}" "${jobs[@]}" "$@"
    ;;
  merge)
    if [[ -n ${SLURM_ARRAY_TASK_ID:-} ]]; then
      echo "slurm_array.sh: merge runs once: submit it with --wrap, not as an array" >&2
      exit 2
    fi
    out=$1
    shift
    exec "$sortlast" merge "$out"/shard-* --out "$out/merged" "$@"
    ;;
  *)
    usage
    ;;
esac
