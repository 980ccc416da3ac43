#!/usr/bin/env bash
# A light field built on a Slurm cluster, N shards at once:
#
#   scripts/slurm/build-slabs.sh SCENE.obj -o SCENE.lf --shards N
#       [--only LIST] [--shard-dir DIR] [--lf PATH] [--wait]
#       [SBATCH-OPTION...] [-- BUILD-SLABS-OPTION...]
#
# submits `lf build-slabs SCENE --shard I/N` for I = 1..N as a job array
# and `lf merge` of the shards into SCENE.lf as a job that runs once all of
# them have succeeded; the result is byte for byte the unsharded build.
# Shard files go to SCENE.lf.shards/ unless --shard-dir says otherwise.
# SBATCH-OPTIONs (such as --partition=cpu, --time=2:00:00,
# --cpus-per-task=16) go to both jobs; options after `--` go to
# lf build-slabs (--st 32 --uv 256 --spp 16 ...). --only 3,7 resubmits only
# those shards (after a failure) and a new merge. --lf names the lf program
# (default: the one on PATH); --wait returns once the merge has finished.
# Shared storage is assumed: every path must be the same on every node.
set -euo pipefail
[ $# -ge 1 ] && [[ $1 != -* ]] || { awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0" >&2; exit 2; }
LF_SLURM_DRIVER=build-slabs.sh exec "$(dirname "$0")/submit.sh" lf build-slabs "$@"
