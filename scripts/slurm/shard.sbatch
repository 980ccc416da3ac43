#!/usr/bin/env bash
#SBATCH --job-name=lf-shard
#SBATCH --requeue
#SBATCH --open-mode=append
#
# One shard of a sharded run, as a task of a Slurm job array
# (submitted by submit.sh; see the README, "Scaling out"):
#
#   sbatch --array=1-N shard.sbatch BIN SUBCOMMAND N DIR INPUT [OPTION...]
#
# runs `BIN SUBCOMMAND INPUT --shard I/N -o DIR/shard-I.lfshard OPTION...`
# with I the array task id. The shard file is written atomically, so a task
# that dies leaves no shard that looks complete, and a rerun replaces its
# own earlier attempt. If the program is killed by a signal (the node's OOM
# killer, a preemption that did not requeue the job itself), the task asks
# Slurm to requeue it, up to LF_SLURM_RETRIES times (default 2); a task that
# fails on its own (bad input) is not retried.
set -u
if [ $# -lt 5 ]; then
    echo "usage: sbatch --array=1-N shard.sbatch BIN SUBCOMMAND N DIR INPUT [OPTION...]" >&2
    exit 2
fi
bin=$1 sub=$2 n=$3 dir=$4 input=$5
shift 5
i=${SLURM_ARRAY_TASK_ID:?shard.sbatch runs as a job array task (sbatch --array=1-N)}
restarts=${SLURM_RESTART_COUNT:-0}
echo "lf-shard: shard $i/$n, attempt $((restarts + 1)), on $(hostname) at $(date -u +%FT%TZ)"
"$bin" "$sub" "$input" --shard "$i/$n" -o "$dir/shard-$i.lfshard" "$@"
rc=$?
if [ "$rc" -gt 128 ] && [ "$restarts" -lt "${LF_SLURM_RETRIES:-2}" ]; then
    echo "lf-shard: shard $i/$n was killed by signal $((rc - 128)); requeueing it"
    if scontrol requeue "${SLURM_ARRAY_JOB_ID}_${i}"; then
        # The requeue ends this attempt; wait for it rather than exit as failed.
        sleep 300
    fi
fi
exit "$rc"
