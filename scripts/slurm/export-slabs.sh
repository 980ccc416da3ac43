#!/usr/bin/env bash
# A light field sampled from a solved virtual light field on a Slurm
# cluster, N shards at once:
#
#   scripts/slurm/export-slabs.sh SCENE.vlf -o SCENE.lf --shards N
#       [--only LIST] [--shard-dir DIR] [--vlf PATH] [--lf PATH] [--wait]
#       [SBATCH-OPTION...] [-- EXPORT-SLABS-OPTION...]
#
# submits `vlf export-slabs SCENE.vlf --shard I/N` for I = 1..N as a job
# array and `lf merge` into SCENE.lf once all have succeeded; the result is
# byte for byte the unsharded export. --vlf names the vlf program (default:
# the one on PATH), --lf the lf program that merges (default: beside vlf).
set -euo pipefail
[ $# -ge 1 ] && [[ $1 != -* ]] || { awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0" >&2; exit 2; }
LF_SLURM_DRIVER=export-slabs.sh exec "$(dirname "$0")/submit.sh" vlf export-slabs "$@"
