#!/usr/bin/env bash
# Opt-in check of the Slurm recipe (not run by CI: it starts daemons and needs root):
# starts a throwaway one-node Slurm cluster on localhost (munged, slurmctld and slurmd
# from Debian's slurm-wlm, everything under one temporary folder: key, sockets, config,
# state, spool and logs), submits a tiny sweep with scripts/slurm/submit-sweep.sh in 2
# shards, waits for the array and the merge job, and checks that the merged outputs are
# those of an unsharded `esker sweep` of the same sweep:
#   - sweep.csv, every column but wall_time_s (the runs' wall times differ), field by field;
#   - fit.json, byte for byte;
#   - every run's observables.csv and restart.esk, byte for byte.
# Then it submits the same sweep again and checks that every run is kept ("completed
# earlier, kept": the --resume path a requeued task takes) and the outputs are unchanged.
# Exits non-zero on any mismatch or failed job.
#
#   apt-get install slurm-wlm munge      # Debian 12: Slurm 22.05
#   cargo build --release
#   sudo scripts/slurm/test-single-node.sh [SWEEP.ron]   # default tui/tests/scenarios/tiny.sweep.ron
#
# ESKER overrides the binary (default target/release/esker); KEEP=1 keeps the temporary
# folder (its path is printed); TASK_PLUGIN=task/none starts the node without CPU binding,
# where sweep-array.sbatch pins each task to its CPUs itself (default task/affinity). It leaves no system path changed: the daemons are ended
# (by their pids) and the folder removed when it exits, however it exits.
set -euo pipefail

repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
sweep=${1:-$repo/tui/tests/scenarios/tiny.sweep.ron}
start=$(date +%s)

need() {
    command -v "$1" >/dev/null 2>&1 || { echo "$1 not found: $2" >&2; exit 2; }
}
need sbatch "apt-get install slurm-wlm"
need slurmctld "apt-get install slurm-wlm"
need slurmd "apt-get install slurm-wlm"
need scontrol "apt-get install slurm-wlm"
need squeue "apt-get install slurm-wlm"
need scancel "apt-get install slurm-wlm"
need munged "apt-get install munge"
[ "$(id -u)" = 0 ] || { echo "slurmd must run as root to start jobs: run this with sudo (it changes no system path)" >&2; exit 2; }
export ESKER=${ESKER:-$repo/target/release/esker}
[ -x "$ESKER" ] || { echo "esker not found at $ESKER: cargo build --release, or set ESKER" >&2; exit 2; }
[ -f "$sweep" ] || { echo "sweep file not found: $sweep" >&2; exit 2; }

tmp=$(mktemp -d /tmp/esker-slurm-test.XXXXXX)
chmod 755 "$tmp"
pids=()
cleanup() {
    rc=$?
    set +e
    if [ -n "${SLURM_CONF:-}" ] && [ -f "$SLURM_CONF" ]; then
        scontrol shutdown >/dev/null 2>&1
    fi
    for pid in "${pids[@]}"; do
        for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
        kill "$pid" 2>/dev/null
        wait "$pid" 2>/dev/null
    done
    if [ "${KEEP:-}" = 1 ] || [ "$rc" != 0 ]; then
        echo "kept $tmp (logs in $tmp/log)" >&2
    fi
    if [ "${KEEP:-}" != 1 ] && [ "$rc" = 0 ]; then
        rm -rf "$tmp"
    fi
    exit "$rc"
}
trap cleanup EXIT

mkdir -p "$tmp"/{munge,state,spool,run,log}
chmod 711 "$tmp/munge"

# munge: a fresh key and a private socket.
dd if=/dev/urandom of="$tmp/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$tmp/munge/munge.key"
munged --foreground --force --key-file="$tmp/munge/munge.key" --socket="$tmp/munge/munge.socket" \
    --pid-file="$tmp/munge/munged.pid" --log-file="$tmp/log/munged.log" --seed-file="$tmp/munge/munge.seed" >"$tmp/log/munged.out" 2>&1 &
pids+=("$!")
for _ in $(seq 50); do [ -S "$tmp/munge/munge.socket" ] && break; sleep 0.1; done
[ -S "$tmp/munge/munge.socket" ] || { echo "munged did not start:" >&2; tail -n 20 "$tmp/log/munged.log" >&2; exit 1; }

# Ports nobody else's cluster uses (the default 6817/6818 may be taken).
port=$((20000 + ($$ % 20000)))
read -r cpus sockets cores threads < <(slurmd -C | head -n 1 | sed -E 's/.*CPUs=([0-9]+).*SocketsPerBoard=([0-9]+).*CoresPerSocket=([0-9]+).*ThreadsPerCore=([0-9]+).*/\1 \2 \3 \4/')
export SLURM_CONF=$tmp/slurm.conf
cat >"$SLURM_CONF" <<EOF
ClusterName=esker-test
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$tmp/munge/munge.socket
StateSaveLocation=$tmp/state
SlurmdSpoolDir=$tmp/spool/slurmd
SlurmctldPidFile=$tmp/run/slurmctld.pid
SlurmdPidFile=$tmp/run/slurmd.pid
SlurmctldLogFile=$tmp/log/slurmctld.log
SlurmdLogFile=$tmp/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=${TASK_PLUGIN:-task/affinity}
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
JobCompType=jobcomp/none
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
MpiDefault=none
MailProg=/bin/true
ReturnToService=2
MinJobAge=600
NodeName=localhost NodeAddr=127.0.0.1 CPUs=$cpus Sockets=$sockets CoresPerSocket=$cores ThreadsPerCore=$threads State=UNKNOWN
PartitionName=test Nodes=localhost Default=YES MaxTime=INFINITE State=UP
EOF

slurmctld -D -i -f "$SLURM_CONF" >"$tmp/log/slurmctld.out" 2>&1 &
pids+=("$!")
for _ in $(seq 100); do scontrol ping 2>/dev/null | grep -q UP && break; sleep 0.2; done
scontrol ping | grep -q UP || { echo "slurmctld did not start:" >&2; tail -n 20 "$tmp/log/slurmctld.log" "$tmp/log/slurmctld.out" >&2; exit 1; }
slurmd -D -N localhost -f "$SLURM_CONF" >"$tmp/log/slurmd.out" 2>&1 &
pids+=("$!")
for _ in $(seq 100); do sinfo -h -o %t 2>/dev/null | grep -q idle && break; sleep 0.2; done
sinfo -h -o %t | grep -q idle || { echo "the node did not come up:" >&2; sinfo >&2; tail -n 20 "$tmp/log/slurmd.log" "$tmp/log/slurmd.out" >&2; exit 1; }
echo "cluster up: $(sinfo -h -o '%P %D node(s) %c CPUs %t') (Slurm $(sbatch --version | awk '{print $2}'), $tmp)"

# The reference: the same sweep unsharded.
"$ESKER" sweep "$sweep" --out "$tmp/whole" >"$tmp/log/whole.out" 2>&1 || { cat "$tmp/log/whole.out" >&2; echo "the unsharded sweep failed" >&2; exit 1; }

# Waits for the jobs named in submit-sweep.sh's output ($1) and checks that each ended
# COMPLETED with exit code 0.
wait_jobs() {
    local array merge state
    array=$(awk '/^array /{print $2}' <<<"$1")
    merge=$(awk '/^merge /{print $2}' <<<"$1")
    if [ -z "$array" ] || [ -z "$merge" ]; then echo "submit-sweep.sh printed no job ids: $1" >&2; exit 1; fi
    for _ in $(seq 1200); do
        [ -z "$(squeue -h -j "$array,$merge" -o %i 2>/dev/null)" ] && break
        sleep 0.5
    done
    [ -z "$(squeue -h -j "$array,$merge" -o %i)" ] || { echo "jobs still queued after 600 s:" >&2; squeue >&2; exit 1; }
    state=$({ scontrol -o show job "$array"; scontrol -o show job "$merge"; } | sed -E 's/.*JobName=([^ ]*) .* JobState=([A-Z_]+) .* ExitCode=([0-9:]+) .*/\1 JobState=\2 ExitCode=\3/' | sort | uniq -c)
    echo "$state" | sed 's/^/  /'
    if echo "$state" | grep -v 'JobState=COMPLETED' | grep -q .; then
        echo "a job did not complete; logs:" >&2
        tail -n 30 "$tmp"/*/slurm/*.out >&2
        exit 1
    fi
    if echo "$state" | grep -v 'ExitCode=0:0' | grep -q .; then
        echo "a job exited non-zero" >&2
        exit 1
    fi
}

fail=0
compare() {
    local a=${1:-$tmp/whole} b=${2:-$tmp/sharded}
    # sweep.csv without the wall_time_s column.
    strip() { awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i == "wall_time_s") w = i } { s = ""; for (i = 1; i <= NF; i++) if (i != w) s = s (s == "" ? "" : ",") $i; print s }' "$1"; }
    if [ "$(strip "$a/sweep.csv")" = "$(strip "$b/sweep.csv")" ] && [ "$(wc -l <"$a/sweep.csv")" -gt 1 ]; then
        echo "  sweep.csv: the same $(($(wc -l <"$a/sweep.csv") - 1)) rows (wall_time_s left out)"
    else
        echo "  MISMATCH sweep.csv:" >&2
        diff <(strip "$a/sweep.csv") <(strip "$b/sweep.csv") >&2 || true
        fail=1
    fi
    if [ -f "$a/fit.json" ] && cmp -s "$a/fit.json" "$b/fit.json"; then
        echo "  fit.json: identical"
    elif [ -f "$a/fit.json" ]; then
        echo "  MISMATCH fit.json:" >&2
        diff "$a/fit.json" "$b/fit.json" >&2 || true
        fail=1
    fi
    local n=0 run
    for run in "$a"/runs/*/; do
        run=$(basename "$run")
        for f in observables.csv restart.esk; do
            if cmp -s "$a/runs/$run/$f" "$b/runs/$run/$f"; then n=$((n + 1)); else echo "  MISMATCH runs/$run/$f" >&2; fail=1; fi
        done
    done
    echo "  $n run files (observables.csv, restart.esk) identical"
}

echo "submitting $sweep in 2 shards"
sub=$(ESKER_SHARD_SBATCH=--cpus-per-task=1 "$repo/scripts/slurm/submit-sweep.sh" "$sweep" 2 "$tmp/sharded")
echo "$sub" | sed 's/^/  /'
wait_jobs "$sub"
grep -h "shard .* done" "$tmp/sharded/slurm/"shard-*.out | sed 's/^/  /' || true
compare

echo "submitting again (every run kept)"
cp "$tmp/sharded/fit.json" "$tmp/fit.first" 2>/dev/null || true
sub=$(ESKER_SHARD_SBATCH=--cpus-per-task=1 "$repo/scripts/slurm/submit-sweep.sh" "$sweep" 2 "$tmp/sharded")
echo "$sub" | sed 's/^/  /'
wait_jobs "$sub"
runs=$(find "$tmp/whole/runs" -mindepth 1 -maxdepth 1 -type d | wc -l)
kept=$(cat "$tmp/sharded/slurm/"shard-*.out | grep -c "completed earlier, kept" || true)
if [ "$kept" = "$runs" ]; then
    echo "  $kept of $runs runs kept"
else
    echo "  MISMATCH: $kept runs kept on resubmission, expected $runs" >&2
    fail=1
fi
compare

# A requeued task: the same sweep with a 20 times longer loading stage (about 20 s a run
# on a free core), one run per shard. Once shard 1's run has written a checkpoint, its
# shell gets USR1 (what --signal=B:USR1@300 sends before the time limit): it stops esker
# and requeues the task, which resumes the run from its checkpoint. The merged outputs must
# be those of the same sweep run unsharded and uninterrupted.
requeue_check() {
    local array log ckpt sub
    echo "a requeued task (USR1, as before the time limit)"
    sed -e "s|scenario: \"tiny-box.ron\"|scenario: \"$(dirname "$sweep")/tiny-box.ron\"|" \
        -e 's|values: \[5e3, 10e3, 15e3\]|values: [5e3, 15e3], overrides: ["stages[1].duration=1.0"]|' "$sweep" >"$tmp/long.sweep.ron"
    grep -q 'duration=1.0' "$tmp/long.sweep.ron" || { echo "could not make the long sweep from $sweep" >&2; exit 1; }
    "$ESKER" sweep "$tmp/long.sweep.ron" --out "$tmp/long-whole" >"$tmp/log/long-whole.out" 2>&1 || { cat "$tmp/log/long-whole.out" >&2; echo "the unsharded long sweep failed" >&2; exit 1; }
    sub=$(ESKER_SHARD_SBATCH=--cpus-per-task=1 "$repo/scripts/slurm/submit-sweep.sh" "$tmp/long.sweep.ron" 2 "$tmp/long")
    echo "$sub" | sed 's/^/  /'
    array=$(awk '/^array /{print $2}' <<<"$sub")
    ckpt=$tmp/long/runs/N=5e3/restart.json
    for _ in $(seq 1200); do [ -f "$ckpt" ] && break; sleep 0.25; done
    [ -f "$ckpt" ] || { echo "shard 1 wrote no checkpoint within 300 s" >&2; exit 1; }
    scancel --batch --signal=USR1 "${array}_0"
    wait_jobs "$sub"
    log=$(ls "$tmp/long/slurm/shard-${array}_0.out")
    if grep -q "requeueing" "$log" && grep -q "N = 5e3: resuming" "$log" && grep -q "restart 1" "$log"; then
        echo "  shard 1 was stopped, requeued (restart 1) and resumed its run from the checkpoint"
    else
        echo "  MISMATCH: shard 1 was not requeued and resumed:" >&2
        cat "$log" >&2
        fail=1
    fi
    compare "$tmp/long-whole" "$tmp/long"
}
if [ "$(basename "$sweep")" = tiny.sweep.ron ]; then
    requeue_check
else
    echo "the requeue check skipped: it lengthens tiny.sweep.ron's runs, and $sweep is another sweep"
fi

took=$(($(date +%s) - start))
if [ "$fail" = 0 ]; then
    echo "PASS: the 2-shard Slurm sweep equals the unsharded one (${took} s)"
else
    echo "FAIL: the sharded sweep differs from the unsharded one (${took} s)" >&2
    exit 1
fi
