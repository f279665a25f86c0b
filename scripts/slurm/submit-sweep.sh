#!/usr/bin/env bash
# Submits an esker sweep to Slurm: a job array of SHARDS tasks (sweep-array.sbatch, one
# `esker sweep --shard i/SHARDS --resume` each) and a merge job that runs once every task
# has succeeded (--dependency=afterok). Prints the two job ids.
#
#   scripts/slurm/submit-sweep.sh SWEEP.ron SHARDS [OUT] [-- SBATCH OPTIONS...]
#
# OUT (default runs/<sweep name>, as for esker sweep) must be on a filesystem that every
# node sees; the task logs go to OUT/slurm/. Options after `--` go to both sbatch calls
# (e.g. -- --partition=long --time=12:00:00); ESKER_SHARD_SBATCH adds options to the array
# only (e.g. "--cpus-per-task=16 --mem=32G"). Environment as for sweep-array.sbatch
# (ESKER, ESKER_SWEEP_JOBS, ESKER_CACHE_DIR): sbatch passes it on to the jobs.
#
# Submitting again with the same arguments resumes: completed runs are kept, interrupted
# ones continue from their checkpoints.
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
usage() {
    echo "usage: $0 SWEEP.ron SHARDS [OUT] [-- SBATCH OPTIONS...]" >&2
    exit 2
}
[ $# -ge 2 ] || usage
sweep=$1
shards=$2
shift 2
out=
if [ $# -gt 0 ] && [ "$1" != -- ]; then
    out=$1
    shift
fi
extra=()
if [ $# -gt 0 ]; then
    [ "$1" = -- ] || usage
    shift
    extra=("$@")
fi

command -v sbatch >/dev/null 2>&1 || { echo "sbatch not found: run this on a Slurm login node (or apt-get install slurm-wlm)" >&2; exit 2; }
[ -f "$sweep" ] || { echo "sweep file not found: $sweep" >&2; exit 2; }
case $shards in
    '' | *[!0-9]* | 0) echo "SHARDS must be a positive integer, got '$shards'" >&2; exit 2 ;;
esac
esker=${ESKER:-esker}
if ! command -v "$esker" >/dev/null 2>&1; then
    echo "esker not found ($esker): put it on PATH or set ESKER=/path/to/esker (cargo build --release gives target/release/esker)" >&2
    exit 2
fi
# Absolute paths: the jobs may start in another folder, on another node.
export ESKER
ESKER=$(command -v "$esker")
ESKER=$(cd "$(dirname "$ESKER")" && pwd)/$(basename "$ESKER")
sweep=$(cd "$(dirname "$sweep")" && pwd)/$(basename "$sweep")
if [ -z "$out" ]; then
    name=$(sed -n 's/^[[:space:]]*name:[[:space:]]*"\([^"]*\)".*/\1/p' "$sweep" | head -n 1)
    [ -n "$name" ] || { echo "cannot read the sweep's name from $sweep: give OUT" >&2; exit 2; }
    out=runs/$name
fi
mkdir -p "$out/slurm"
out=$(cd "$out" && pwd)

# Fail here, not in the queue: the sweep file, its scenario and every run's overrides.
"$ESKER" validate "$sweep" >/dev/null || { echo "esker validate $sweep failed: nothing submitted" >&2; exit 1; }

# shellcheck disable=SC2086 # ESKER_SHARD_SBATCH is a list of options
array=$(sbatch --parsable --array="0-$((shards - 1))" --output="$out/slurm/shard-%A_%a.out" \
    ${ESKER_SHARD_SBATCH:-} "${extra[@]}" "$here/sweep-array.sbatch" "$sweep" "$out" "$shards")
array=${array%%;*}
merge=$(sbatch --parsable --dependency="afterok:$array" --kill-on-invalid-dep=yes --job-name=esker-sweep-merge \
    --cpus-per-task=1 --output="$out/slurm/merge-%j.out" "${extra[@]}" "$here/sweep-array.sbatch" --merge "$sweep" "$out")
merge=${merge%%;*}
echo "array $array ($shards shards of $sweep)"
echo "merge $merge (after $array; writes $out/sweep.csv)"
