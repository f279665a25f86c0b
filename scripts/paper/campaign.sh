#!/usr/bin/env bash
# The paper-scale campaign (issue 14, docs/paper/README.md) across sessions that end:
# put the committed checkpoints back, keep every core busy with one 1-thread run each,
# stop with checkpoints written, and copy back what the next session needs.
#
#   bash scripts/paper/campaign.sh restore        # docs/paper/campaign/ -> runs/ (a fresh clone)
#   bash scripts/paper/campaign.sh start [BIN]    # one worker per core, in the background
#   bash scripts/paper/campaign.sh status         # where each run stands
#   bash scripts/paper/campaign.sh pause|cont     # SIGSTOP / SIGCONT the runs (benchmarks)
#   bash scripts/paper/campaign.sh stop           # SIGTERM: each run writes its checkpoint
#   bash scripts/paper/campaign.sh save           # runs/ -> docs/paper/campaign/ (to commit; while
#                                                 # runs go, only the completed ones)
#
# The runs (a worker takes the first in `runs` below that is neither completed nor taken):
#   dry-n10      scenarios/dry-channel-paper.ron as shipped (N = 10 kPa) -> runs/dry-channel-paper-n10;
#                its final state starts the wet sweep (shipped as a packing once it completes)
#   dry N=V      the dry sweep's values but 10 kPa (scenarios/sweeps/dry-paper.sweep.ron) -> runs/dry-sweep-paper/runs/N=V
#   wet dp_dx=V  the wet sweep's values (scenarios/wet-sweep-paper.sweep.ron) -> runs/wet-sweep-paper/runs/dp_dx=V;
#                taken only once dry-n10 has completed
#   dry-n7       N = 7 kPa for Fig 9 -> runs/dry-channel-paper-n7
# Each is the `esker run` that `esker sweep` would do for it (same --set, same folder), so
# `esker sweep SWEEP --merge` (or `--merge --partial`) reads them. The N = 10 kPa point of
# the dry sweep is dry-n10, copied into the sweep's folder by `restore` and when it ends.
#
# BIN defaults to target/release/esker. ESKER_CAMPAIGN_JOBS sets the worker count
# (default: the number of cores). Workers log to runs/campaign/worker.log, each run to
# runs/campaign/<name>.log.
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$PWD
STATE=runs/campaign
SAVED=docs/paper/campaign
mkdir -p "$STATE"

# name|scenario|set|out|needs, in the order the workers take them: the dry N = 10 kPa
# state first (the wet runs start from it), the strongest gradient (the flush, which
# does not become steady and so runs its whole 10 s on one core), the rest of the dry
# sweep (Fig 7 and the fit, which Fig 12 uses), then the weak gradients and N = 7 kPa.
runs() {
    dry() { echo "dry N=$1|scenarios/dry-channel-paper.ron|modules.ice-wall.normal_stress=$1|runs/dry-sweep-paper/runs/N=$1|"; }
    wet() { echo "wet dp_dx=$1|scenarios/wet-channel-paper.ron|modules.channel-bc.gradient[0]=$1|runs/wet-sweep-paper/runs/dp_dx=$1|dry-n10"; }
    echo "dry-n10|scenarios/dry-channel-paper.ron||runs/dry-channel-paper-n10|"
    dry 2.5e3; dry 2e4; dry 5e3
    wet -1e4; dry 7.5e3; dry 1.5e4; dry 3e4; dry 4e4; wet -1e2; wet -1e3
    echo "dry-n7|scenarios/dry-channel-paper.ron|modules.ice-wall.normal_stress=7e3|runs/dry-channel-paper-n7|"
}

completed() { grep -qs '"status": "completed"' "$1/summary.json"; }

# The run folders that hold something worth keeping, relative to runs/.
run_dirs() {
    runs | while IFS='|' read -r _ _ _ out _; do
        [ -d "$out" ] && echo "${out#runs/}"
    done
    return 0
}

restore() {
    [ -d "$SAVED" ] || { echo "nothing saved in $SAVED"; return 0; }
    (cd "$SAVED" && find . -name summary.json -printf '%h\n') | sed 's|^\./||' | sort | while read -r rel; do
        dst="runs/$rel"
        if [ -f "$dst/restart.json" ] || completed "$dst" 2>/dev/null; then
            echo "kept $dst (already there)"
            continue
        fi
        mkdir -p "$dst"
        cp -r "$SAVED/$rel/." "$dst/"
        echo "restored $dst from $SAVED/$rel"
    done
    n10_point
}

# The dry sweep's N = 10 kPa point: this build's run of the shipped scenario (dry-n10)
# once it has completed, else the older record in docs/dry-channel/paper-n10 (an older
# build's bits: a point from another realisation, until dry-n10 replaces it).
n10_point() {
    local dst=runs/dry-sweep-paper/runs/N=1e4
    if completed runs/dry-channel-paper-n10; then
        if ! cmp -s runs/dry-channel-paper-n10/observables.csv "$dst/observables.csv"; then
            rm -rf "$dst" && mkdir -p "$dst"
            cp -r runs/dry-channel-paper-n10/. "$dst/"
            echo "the dry sweep's N = 10 kPa point is now runs/dry-channel-paper-n10 (this build's run)"
        fi
    elif [ ! -e "$dst/summary.json" ]; then
        mkdir -p "$dst"
        cp docs/dry-channel/paper-n10/{observables.csv,summary.json} "$dst/"
        echo "restored $dst from the older N = 10 kPa record (docs/dry-channel/paper-n10)"
    fi
}

worker() {
    local bin=$1
    while [ ! -f "$STATE/stop" ]; do
        local picked=""
        exec 9>"$STATE/claims.lock"
        flock 9
        while IFS='|' read -r name scen set out needs; do
            local tag=${name// /_}
            [ -e "$STATE/claim.$tag" ] && continue
            completed "$out" && continue
            if [ -n "$needs" ]; then
                completed runs/dry-channel-paper-n10 || continue
            fi
            echo "$$" > "$STATE/claim.$tag"
            picked="$name|$scen|$set|$out|$needs"
            break
        done < <(runs)
        flock -u 9
        [ -z "$picked" ] && { echo "$(date -u +%FT%TZ) worker $$: nothing left" >> "$STATE/worker.log"; return 0; }
        IFS='|' read -r name scen set out needs <<< "$picked"
        local tag=${name// /_}
        if [ -n "$needs" ] && [ ! -f "$STATE/adopted" ]; then
            # The wet runs start from the final dry N = 10 kPa state: adopt it as the
            # preparation (and ship it, so a fresh clone has it too), once.
            flock "$STATE/claims.lock" bash -c "[ -f '$STATE/adopted' ] || { '$bin' prepare scenarios/dry-channel-paper.ron --adopt runs/dry-channel-paper-n10 --ship >> '$STATE/dry-n10.log' 2>&1 && touch '$STATE/adopted'; }"
        fi
        local args=(run "$scen" --out "$out" --threads 1 --quiet)
        [ -n "$set" ] && args+=(--set "$set")
        [ -f "$out/restart.json" ] && args+=(--resume)
        echo "$(date -u +%FT%TZ) worker $$: $name: ${args[*]}" >> "$STATE/worker.log"
        local rc=0
        nice -n 19 "$bin" "${args[@]}" >> "$STATE/$tag.log" 2>&1 || rc=$?
        echo "$(date -u +%FT%TZ) worker $$: $name ended, exit status $rc" >> "$STATE/worker.log"
        [ "$name" = dry-n10 ] && n10_point >> "$STATE/worker.log"
        rm -f "$STATE/claim.$tag"
        # A run that failed (not stopped) is not taken again by this worker loop.
        if [ "$rc" -ne 0 ] && [ ! -f "$STATE/stop" ]; then
            echo "$(date -u +%FT%TZ) worker $$: $name failed; see $STATE/$tag.log" >> "$STATE/worker.log"
            touch "$STATE/claim.$tag"
        fi
    done
}

# The frames worth committing (docs/paper/campaign/ is the exception to .gitignore's *.vtu):
# a completed dry run's last frame (Figs 6 and 9); a wet run's frames at t = 0.5 and 1.5 s
# (Figs 10 and 11), grains and pore water, completed or not, because a resumed run does not
# write its earlier frames again; and a completed wet run's last. Picked by their time in
# series.pvd: the frame a stopped run writes at its stop time is left out (the resumed run
# replaces it). 8-11 MB a grains frame.
save_frames() {
    local src=$1 dst=$2 rel=$3 keep=()
    [ -f "$src/series.pvd" ] || return 0
    local frames last
    # "time number" of each grains frame, in the order written.
    frames=$(grep -o 'timestep="[^"]*" part="0" file="snapshots/grains_[0-9]*.vtu"' "$src/series.pvd" \
        | sed 's/timestep="\([^"]*\)".*grains_\([0-9]*\).vtu"/\1 \2/' || true)
    [ -n "$frames" ] || return 0
    last=$(echo "$frames" | tail -n 1 | cut -d' ' -f2)
    case "$rel" in
    wet-*)
        keep=($(echo "$frames" | awk '{ t = $1 + 0; if ((t > 0.499 && t < 0.501) || (t > 1.499 && t < 1.501)) print $2 }'))
        completed "$src" && keep+=("$last")
        ;;
    *) completed "$src" && keep=("$last") ;;
    esac
    rm -f "$dst"/snapshots/grains_*.vtu "$dst"/snapshots/fluid_*.vti
    [ ${#keep[@]} -gt 0 ] || return 0
    mkdir -p "$dst/snapshots"
    for k in "${keep[@]}"; do
        for f in "$src/snapshots/grains_$k.vtu" "$src/snapshots/fluid_$k.vti"; do
            [ -f "$f" ] && cp "$f" "$dst/snapshots/"
        done
    done
    return 0
}

pids() { pgrep -f -- "--out runs/(dry|wet)-[^ ]* --threads 1 --quiet" || true; }

case "${1:-}" in
restore) restore ;;
start)
    bin=$(realpath "${2:-target/release/esker}")
    [ -x "$bin" ] || { echo "no esker binary at $bin (cargo build --release)"; exit 1; }
    if [ -n "$(pids)" ]; then echo "campaign runs already going: $(pids | tr '\n' ' ')"; exit 1; fi
    rm -f "$STATE/stop" "$STATE"/claim.*
    jobs=${ESKER_CAMPAIGN_JOBS:-$(nproc)}
    for _ in $(seq "$jobs"); do
        setsid nohup bash "$0" _worker "$bin" < /dev/null > /dev/null 2>&1 &
        sleep 2
    done
    echo "$jobs workers started with $bin; log in $STATE/worker.log"
    ;;
_worker) worker "$2" ;;
status)
    runs | while IFS='|' read -r name _ _ out _; do
        if [ -f "$out/observables.csv" ]; then
            t=$(tail -n 1 "$out/observables.csv" | cut -d, -f1)
            s=$(grep -o '"status": "[a-z]*"' "$out/summary.json" 2>/dev/null | cut -d'"' -f4 || true)
            printf '%-14s t = %-10.4f summary: %-10s %s\n' "$name" "$t" "${s:-none}" "$out"
        else
            printf '%-14s not started\n' "$name"
        fi
    done
    echo "running: $(pids | tr '\n' ' ')"
    ;;
pause) p=$(pids); [ -n "$p" ] && kill -STOP $p; echo "paused: $p" ;;
cont) p=$(pids); [ -n "$p" ] && kill -CONT $p; echo "continued: $p" ;;
stop)
    touch "$STATE/stop"
    p=$(pids)
    if [ -n "$p" ]; then
        kill -CONT $p 2>/dev/null || true
        kill -TERM $p
        for _ in $(seq 120); do [ -z "$(pids)" ] && break; sleep 1; done
    fi
    echo "stopped: ${p:-none}; still running: $(pids)"
    ;;
save)
    # While runs are going, only the completed ones are saved (a checkpoint being
    # written is not copied); after `stop`, the interrupted ones too.
    going=$(pids)
    [ -n "$going" ] && echo "runs still going ($(echo $going)): saving the completed runs only"
    for rel in $(run_dirs); do
        src="runs/$rel"
        dst="$SAVED/$rel"
        [ -f "$src/summary.json" ] || continue
        [ -n "$going" ] && ! completed "$src" && continue
        mkdir -p "$dst"
        for f in observables.csv summary.json series.pvd; do [ -f "$src/$f" ] && cp "$src/$f" "$dst/"; done
        if completed "$src"; then
            # A completed run: no checkpoint (but dry-n10's final state, which starts the
            # wet sweep).
            rm -f "$dst/restart.esk" "$dst/restart.json"
            [ "$rel" = dry-channel-paper-n10 ] && cp "$src/restart.esk" "$dst/"
        else
            for f in restart.esk restart.json; do [ -f "$src/$f" ] && cp "$src/$f" "$dst/"; done
        fi
        save_frames "$src" "$dst" "$rel"
        echo "saved $src -> $dst"
    done
    ;;
*) sed -n '2,30p' "$0"; exit 2 ;;
esac
