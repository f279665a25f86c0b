#!/bin/bash
# The quick dry channel at N = 10 kPa for several realisations of its packing.
# The quick packing repeats one 70-grain tile (scenarios/prep/tile-quick.ron) 12 x 4
# times, so that tile's random start (its seed) sets the whole flank's structure. This
# copies the scenario chain per seed, changes only the tile's seed, and prints W_max.
# Usage: docs/dry-channel/seed-ensemble.sh [SEED ...]   (default 7 8 9 10 11; ~2 min each
# on one core). Needs a release build: cargo build --release.
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
esker="$root/target/release/esker"
seeds=("$@"); [ ${#seeds[@]} -eq 0 ] && seeds=(7 8 9 10 11)
work=${ESKER_ENSEMBLE_DIR:-$root/runs/dry-seed-ensemble}
for seed in "${seeds[@]}"; do
  d="$work/seed-$seed"; rm -rf "$d"; mkdir -p "$d"
  cp -r "$root/scenarios/prep" "$d/prep"; rm -rf "$d/prep/.esker-cache"
  cp "$root/scenarios/dry-channel-quick.ron" "$d/"
  sed -i "s/seed: 7,/seed: $seed,/" "$d/prep/tile-quick.ron"
  (cd "$d" && "$esker" run dry-channel-quick.ron --threads 1 --quiet --out "$d/out") > "$d/log" 2>&1
  w=$(grep -o '"channel_width": [0-9.e-]*' "$d/out/summary.json" | head -1 | cut -d' ' -f2)
  echo "seed $seed: W_max = $w m"
done
