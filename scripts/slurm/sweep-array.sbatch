#!/usr/bin/env bash
# An `esker sweep` as a Slurm job array: one array task per shard, and the same script
# with --merge as the job that builds the table, fit and figures once every shard is done.
# scripts/slurm/submit-sweep.sh submits both; by hand (N shards, OUT on a filesystem that
# every node sees):
#
#   jid=$(sbatch --parsable --array=0-$((N-1)) sweep-array.sbatch SWEEP.ron OUT N)
#   sbatch --dependency=afterok:$jid --kill-on-invalid-dep=yes sweep-array.sbatch --merge SWEEP.ron OUT
#
# Array task k (0-based, SLURM_ARRAY_TASK_ID) runs `esker sweep SWEEP.ron --out OUT
# --shard k+1/N --resume`: esker's shards are numbered 1..N and shard i takes the sweep's
# values i, i+N, i+2N, ... (1-based, in the file's order). N is the third argument; without
# it SLURM_ARRAY_TASK_COUNT, which is wrong when only some tasks are resubmitted
# (--array=3,5), hence submit-sweep.sh always passes it.
#
# --resume always: a task that is requeued (node failure, preemption, or the time-limit
# requeue below) continues each interrupted run from its checkpoint (restart.json), keeps
# the runs that completed and starts the others. The first submission has nothing to resume
# and starts every run.
#
# Time limit: Slurm sends USR1 to this shell ~5 min before the limit (--signal below); the
# shell stops esker with SIGTERM (it checkpoints at its next check, every 200 steps) and
# requeues the task, which resumes from that checkpoint. Raise the margin for scenes whose
# 200 steps take longer. A task that is cancelled or killed at the limit without requeue
# fails, and the merge job is dropped (--kill-on-invalid-dep): run submit-sweep.sh again
# with the same arguments; completed runs are kept.
#
# Threads: each task gets SLURM_CPUS_PER_TASK CPUs (--cpus-per-task, default 4 below).
# `esker sweep` has no --threads: it runs `--jobs J` runs at a time (default one per CPU it
# may use) on CPUs/J threads each, counting the CPUs of its affinity mask. Where the
# cluster binds tasks to their CPUs (TaskPlugin=task/affinity or task/cgroup) that is
# already SLURM_CPUS_PER_TASK; where it does not, this script pins esker to the CPUs Slurm
# allocated (scontrol show job -d) with taskset, so two tasks on a node do not both use
# every core.
#
# Environment: ESKER, the esker binary (default: `esker` on PATH); ESKER_SWEEP_JOBS, passed
# as --jobs (runs at a time within one task); ESKER_CACHE_DIR as for esker (a preparation
# cache every node sees; prepare once with `esker prepare` before a large sweep, so that the
# shards do not each prepare the same state).
#
#SBATCH --job-name=esker-sweep
#SBATCH --cpus-per-task=4
#SBATCH --ntasks=1
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --signal=B:USR1@300
#SBATCH --output=esker-sweep-%A_%a.out
set -euo pipefail

usage() {
    echo "usage: sbatch --array=0-\$((N-1)) $0 SWEEP.ron OUT [N]" >&2
    echo "       sbatch --dependency=afterok:JOBID $0 --merge SWEEP.ron OUT" >&2
    exit 2
}

merge=0
if [ "${1:-}" = --merge ]; then
    merge=1
    shift
fi
[ $# -ge 2 ] || usage
sweep=$1
out=$2

esker=${ESKER:-esker}
if ! command -v "$esker" >/dev/null 2>&1; then
    echo "esker not found ($esker) on $(hostname): put it on PATH or set ESKER=/path/to/esker (cargo build --release gives target/release/esker)" >&2
    exit 2
fi
[ -f "$sweep" ] || { echo "sweep file not found: $sweep (relative paths are read from $(pwd))" >&2; exit 2; }

if [ "$merge" = 1 ]; then
    echo "esker sweep $sweep --out $out --merge (job ${SLURM_JOB_ID:-none} on $(hostname))"
    exec "$esker" sweep "$sweep" --out "$out" --merge
fi

if [ -z "${SLURM_ARRAY_TASK_ID:-}" ]; then
    echo "SLURM_ARRAY_TASK_ID is not set: submit with sbatch --array=0-\$((N-1)), or run one shard by hand with esker sweep --shard i/N" >&2
    exit 2
fi
shards=${3:-${SLURM_ARRAY_TASK_COUNT:-}}
[ -n "$shards" ] || { echo "the number of shards is neither the third argument nor SLURM_ARRAY_TASK_COUNT" >&2; exit 2; }
task=$SLURM_ARRAY_TASK_ID
if [ "$task" -ge "$shards" ]; then
    echo "array task $task but $shards shards: the array must be 0-$((shards - 1))" >&2
    exit 2
fi
shard="$((task + 1))/$shards"

# Threads: keep esker to the CPUs this task was given.
cpus=${SLURM_CPUS_PER_TASK:-1}
pin=()
if [ "$(nproc)" -gt "$cpus" ]; then
    ids=$(scontrol show job -d "$SLURM_JOB_ID" 2>/dev/null | grep -o "Nodes=${SLURMD_NODENAME:-$(hostname -s)} CPU_IDs=[^ ]*" | sed 's/.*CPU_IDs=//' | head -n 1 || true)
    if [ -z "$ids" ]; then
        ids=$(scontrol show job -d "$SLURM_JOB_ID" 2>/dev/null | grep -o 'CPU_IDs=[^ ]*' | sed 's/.*CPU_IDs=//' | head -n 1 || true)
    fi
    if [ -n "$ids" ] && command -v taskset >/dev/null 2>&1; then
        pin=(taskset -c "$ids")
    else
        echo "warning: this task may use $(nproc) CPUs but was given $cpus, and Slurm's CPU ids for it were not found: esker will start threads for $(nproc) CPUs (set ESKER_SWEEP_JOBS, or ask for TaskPlugin=task/affinity)" >&2
    fi
fi
# For any pool esker does not size itself (it sizes its runs' pools from the CPUs above).
export RAYON_NUM_THREADS=$cpus
args=(sweep "$sweep" --out "$out" --shard "$shard" --resume)
if [ -n "${ESKER_SWEEP_JOBS:-}" ]; then
    args+=(--jobs "$ESKER_SWEEP_JOBS")
fi

echo "esker ${args[*]} (job ${SLURM_ARRAY_JOB_ID:-?}_${task}, restart ${SLURM_RESTART_COUNT:-0}, $cpus CPUs${pin:+, ${pin[*]}}, on $(hostname))"
"${pin[@]}" "$esker" "${args[@]}" &
pid=$!

# USR1 (the time-limit warning, --signal=B:USR1@300): stop esker, which checkpoints, and
# requeue this task. TERM (scancel, the limit itself): Slurm signals esker too, and a
# second signal would make it quit without its checkpoint, so the shell only waits.
requeue=0
signalled=0
trap 'signalled=1; requeue=1; kill -TERM "$pid" 2>/dev/null || true' USR1
trap 'signalled=1' TERM
while :; do
    set +e
    wait "$pid"
    rc=$?
    set -e
    # wait returns >128 when a trapped signal arrives while esker still runs: wait again
    # for esker's own exit status.
    if [ "$rc" = 127 ] && [ -n "${last:-}" ]; then
        rc=$last # esker had ended with that status (killed) as the signal came
        break
    fi
    if [ "$rc" -gt 128 ] && [ "$signalled" = 1 ]; then
        signalled=0
        last=$rc
        continue
    fi
    break
done
if [ "$requeue" = 1 ]; then
    echo "time limit near: esker stopped (exit $rc) with its checkpoints; requeueing ${SLURM_JOB_ID}"
    scontrol requeue "$SLURM_JOB_ID"
    exit 0
fi
exit "$rc"
