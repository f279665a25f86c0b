#!/usr/bin/env bash
# The cost of a wet grain step against a dry one: the paper-scale wet and dry scenes run at
# the same time, one per core (taskset), swapping cores each round, so that both share the
# machine's noise; prints each round's rates, wet/dry cost ratio and the wet scene's
# per-phase line, then the median ratio. (The issue's target: ≤ 1.5.)
#   bash benches/wetdry.sh [ESKER] [ROUNDS] [STEPS]
# e.g. bash benches/wetdry.sh target/release/esker 3 200
set -euo pipefail
cd "$(dirname "$0")/.."
b="${1:-target/release/esker}"
rounds="${2:-3}"
steps="${3:-200}"
command -v taskset >/dev/null || { echo "taskset not found (util-linux)" >&2; exit 2; }
[ "$(nproc)" -ge 2 ] || { echo "needs 2 cores" >&2; exit 2; }
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
rate() { awk '/^threads/ {print $4}' "$1"; }
echo "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //') ($(nproc) cores)"
ratios=()
for r in $(seq "$rounds"); do
    if [ $((r % 2)) = 1 ]; then cw=0; cd=1; else cw=1; cd=0; fi
    taskset -c "$cw" "$b" bench --scenario scenarios/wet-channel-paper.ron --steps "$steps" --repeats 2 --threads 1 >"$work/w" 2>&1 &
    taskset -c "$cd" "$b" bench --scenario scenarios/dry-channel-paper.ron --steps "$steps" --repeats 2 --threads 1 >"$work/d" 2>&1 &
    wait
    w=$(rate "$work/w"); d=$(rate "$work/d")
    [ -n "$w" ] && [ -n "$d" ] || { echo "a run failed:"; cat "$work/w" "$work/d"; exit 1; }
    q=$(awk -v a="$d" -v b="$w" 'BEGIN {printf "%.3f", a / b}')
    ratios+=("$q")
    echo "round $r: dry $d, wet $w particle-steps/s, wet/dry cost $q"
    grep phases "$work/w" || true
done
printf '%s\n' "${ratios[@]}" | sort -g | awk '{v[NR]=$1} END {printf "median wet/dry cost over %d rounds: %s\n", NR, (NR % 2 ? v[(NR+1)/2] : (v[NR/2] + v[NR/2+1]) / 2)}'
