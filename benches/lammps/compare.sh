#!/usr/bin/env bash
# esker against LAMMPS on the same 57,618 grains (the paper's relaxed bed in a closed
# box), 1 and 2 threads / MPI ranks, interleaved, REPEATS rounds; prints each rate, the
# medians and the esker/LAMMPS ratio with the CPU model. Needs LAMMPS and Open MPI
# (`apt-get install lammps openmpi-bin`); run from anywhere:
#   bash benches/lammps/compare.sh [STEPS] [REPEATS]
# Not a test: the machine is shared and noisy, so read the medians and the ratio.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
steps="${1:-2000}"
repeats="${2:-3}"
command -v lmp >/dev/null || { echo "LAMMPS (lmp) not found: apt-get install lammps openmpi-bin" >&2; exit 2; }
[ -n "${ESKER_NO_BUILD:-}" ] || cargo build --release --manifest-path "$root/Cargo.toml" -q
esker="$root/target/release/esker"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
"$esker" export "$root/scenarios/prep/packings/dry-channel-paper-relax-2edbc124f671c1e7.packing" --out "$work/box.data" 2>/dev/null
echo "machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //') ($(nproc) cores)"
echo "$(lmp -h | grep -m1 'Large-scale' | sed 's/Large-scale Atomic\/Molecular Massively Parallel Simulator - //;s/^/LAMMPS /')"
lammps_rate() { # ranks -> particle-steps/s
    local log="$work/lammps-$1.log"
    mpirun --allow-run-as-root --oversubscribe -np "$1" lmp -in "$here/in.box" -var data "$work/box.data" -var steps "$steps" -log none -screen "$log" >/dev/null
    awk '/^Loop time of/ {t=$4; n=$9; a=$12} END {printf "%.4e\n", n*a/t}' "$log"
}
esker_rate() { # threads -> particle-steps/s
    "$esker" bench --scenario "$here/esker-box.ron" --steps "$steps" --repeats 1 --threads "$1" 2>/dev/null |
        awk '/^threads/ {print $4}'
}
declare -A rates
for r in $(seq "$repeats"); do
    for t in 1 2; do
        l=$(lammps_rate "$t"); e=$(esker_rate "$t")
        rates[lammps$t]+="$l "; rates[esker$t]+="$e "
        echo "round $r, $t thread(s)/rank(s): LAMMPS $l, esker $e particle-steps/s"
    done
done
median() { tr ' ' '\n' | grep -v '^$' | sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
for t in 1 2; do
    lm=$(echo "${rates[lammps$t]}" | median); em=$(echo "${rates[esker$t]}" | median)
    echo "median at $t: LAMMPS $lm, esker $em particle-steps/s, esker/LAMMPS $(awk -v a="$em" -v b="$lm" 'BEGIN {printf "%.2f", a/b}')"
done
