#!/usr/bin/env bash
# An esker sweep split into shards run by GNU parallel on this machine, then merged:
#
#   scripts/parallel/sweep.sh SWEEP.ron SHARDS [JOBS [OUT]]
#
# runs `esker sweep SWEEP.ron --out OUT --shard i/SHARDS --resume` for i = 1..SHARDS, JOBS
# shards at a time (default: SHARDS, at most one per CPU), then `esker sweep SWEEP.ron
# --out OUT --merge` (sweep.csv, fit.json, figures) once every shard has succeeded. OUT
# defaults to runs/<sweep name>, as for esker sweep.
#
# Each shard is pinned (taskset) to its own 1/JOBS of the CPUs this script may use:
# `esker sweep` has no --threads and sizes its runs to the CPUs it sees, so unpinned shards
# would each start threads for every core. Per-shard logs: OUT/parallel/shard-I.log; GNU
# parallel's job log: OUT/parallel/joblog.
#
# Rerunning the same command resumes: `--resume` keeps the completed runs and continues
# the interrupted ones from their checkpoints, so an interrupted sweep (Ctrl-C, a reboot)
# is finished by running it again. ESKER names the binary (default: esker on PATH, else
# target/release/esker of this repository).
#
# Needs GNU parallel (apt-get install parallel). Checked by tui/tests/parallel_sweep.rs.
set -euo pipefail

repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
self="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/$(basename "${BASH_SOURCE[0]}")"

# The CPUs this process may use, one id a line (from a list such as 0-3,8,10-11).
allowed_cpus() {
    local list part
    list=$(sed -n 's/^Cpus_allowed_list:[[:space:]]*//p' /proc/self/status 2>/dev/null || true)
    if [ -z "$list" ]; then
        seq 0 $(($(nproc) - 1))
        return
    fi
    for part in ${list//,/ }; do
        case $part in
            *-*) seq "${part%-*}" "${part#*-}" ;;
            *) echo "$part" ;;
        esac
    done
}

# One shard, started by GNU parallel: __shard SLOT JOBS I N SWEEP OUT
if [ "${1:-}" = __shard ]; then
    slot=$2 jobs=$3 i=$4 n=$5 sweep=$6 out=$7
    mapfile -t cpus < <(allowed_cpus)
    per=$((${#cpus[@]} / jobs))
    [ "$per" -ge 1 ] || per=1
    first=$(((slot - 1) * per % ${#cpus[@]}))
    mine=$(printf '%s\n' "${cpus[@]:first:per}" | paste -sd, -)
    log=$out/parallel/shard-$i.log
    echo "shard $i/$n on CPUs $mine (log: $log)"
    set +e
    taskset -c "$mine" "$ESKER" sweep "$sweep" --out "$out" --shard "$i/$n" --resume >>"$log" 2>&1
    rc=$?
    set -e
    [ "$rc" = 0 ] || { echo "shard $i/$n failed (exit $rc); the end of $log:"; tail -n 15 "$log"; }
    exit "$rc"
fi

[ $# -ge 2 ] || { echo "usage: $0 SWEEP.ron SHARDS [JOBS [OUT]]" >&2; exit 2; }
sweep=$1
shards=$2
command -v parallel >/dev/null 2>&1 || { echo "parallel not found: apt-get install parallel (GNU parallel)" >&2; exit 2; }
parallel --version 2>/dev/null | grep -q "GNU parallel" || { echo "$(command -v parallel) is not GNU parallel (moreutils has another one): apt-get install parallel" >&2; exit 2; }
command -v taskset >/dev/null 2>&1 || { echo "taskset not found: apt-get install util-linux" >&2; exit 2; }
[ -f "$sweep" ] || { echo "sweep file not found: $sweep" >&2; exit 2; }
case $shards in
    '' | *[!0-9]* | 0) echo "SHARDS must be a positive integer, got '$shards'" >&2; exit 2 ;;
esac
ncpu=$(allowed_cpus | wc -l)
jobs=${3:-$((shards < ncpu ? shards : ncpu))}
case $jobs in
    '' | *[!0-9]* | 0) echo "JOBS must be a positive integer, got '$jobs'" >&2; exit 2 ;;
esac
if [ -z "${ESKER:-}" ]; then
    if command -v esker >/dev/null 2>&1; then ESKER=$(command -v esker); else ESKER=$repo/target/release/esker; fi
fi
command -v "$ESKER" >/dev/null 2>&1 || { echo "esker not found ($ESKER): cargo build --release, or set ESKER=/path/to/esker" >&2; exit 2; }
export ESKER
out=${4:-}
if [ -z "$out" ]; then
    name=$(sed -n 's/^[[:space:]]*name:[[:space:]]*"\([^"]*\)".*/\1/p' "$sweep" | head -n 1)
    [ -n "$name" ] || { echo "cannot read the sweep's name from $sweep: give OUT" >&2; exit 2; }
    out=runs/$name
fi
mkdir -p "$out/parallel"

"$ESKER" validate "$sweep" >/dev/null || { echo "esker validate $sweep failed: nothing run" >&2; exit 1; }
echo "esker sweep $sweep: $shards shards, $jobs at a time on $ncpu CPUs → $out"
set +e
seq 1 "$shards" | parallel -q --will-cite --line-buffer -j "$jobs" --joblog "$out/parallel/joblog" \
    "$self" __shard '{%}' "$jobs" '{}' "$shards" "$sweep" "$out"
failed=$?
set -e
if [ "$failed" != 0 ]; then
    echo "$failed shard(s) failed (see above and $out/parallel/); run the same command again to resume them" >&2
    exit 1
fi
exec "$ESKER" sweep "$sweep" --out "$out" --merge
