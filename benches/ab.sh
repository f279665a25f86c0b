#!/usr/bin/env bash
# Two esker builds on the same scene at the same time, one per core (taskset), swapping
# cores each round; prints each build's rate and B/A per round and the median ratio.
# Both runs share the machine's noise (other tenants, clock, memory), so the ratio is
# far steadier than interleaved runs on this shared 2-core VM: an A/A check stays within
# about 4 %. The absolute rates are lower than solo (the two runs share L3 and memory).
#   bash benches/ab.sh OLD_ESKER NEW_ESKER [SCENARIO] [STEPS] [ROUNDS]
# e.g. bash benches/ab.sh /tmp/esker-before target/release/esker
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
a="$1"; b="$2"
scene="${3:-$here/lammps/esker-box.ron}"
steps="${4:-150}"
rounds="${5:-6}"
command -v taskset >/dev/null || { echo "taskset not found (util-linux)" >&2; exit 2; }
[ "$(nproc)" -ge 2 ] || { echo "needs 2 cores" >&2; exit 2; }
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
rate() { awk '/^threads/ {print $4}' "$1"; }
echo "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //') ($(nproc) cores)"
ratios=()
for r in $(seq "$rounds"); do
    if [ $((r % 2)) = 1 ]; then ca=0; cb=1; else ca=1; cb=0; fi
    taskset -c "$ca" "$a" bench --scenario "$scene" --steps "$steps" --repeats 3 --threads 1 >"$work/a" 2>&1 &
    taskset -c "$cb" "$b" bench --scenario "$scene" --steps "$steps" --repeats 3 --threads 1 >"$work/b" 2>&1 &
    wait
    ra=$(rate "$work/a"); rb=$(rate "$work/b")
    [ -n "$ra" ] && [ -n "$rb" ] || { echo "a run failed:"; cat "$work/a" "$work/b"; exit 1; }
    q=$(awk -v a="$ra" -v b="$rb" 'BEGIN {printf "%.3f", b / a}')
    ratios+=("$q")
    echo "round $r: A $ra, B $rb particle-steps/s, B/A $q"
done
printf '%s\n' "${ratios[@]}" | sort -g | awk '{v[NR]=$1} END {printf "median B/A over %d rounds: %s\n", NR, (NR % 2 ? v[(NR+1)/2] : (v[NR/2] + v[NR/2+1]) / 2)}'
