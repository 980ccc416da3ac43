#!/usr/bin/env bash
# An image path-traced on a Slurm cluster, N bands of rows at once:
#
#   scripts/slurm/render.sh SCENE.obj -o IMAGE.png --shards N
#       [--only LIST] [--shard-dir DIR] [--lf PATH] [--wait]
#       [SBATCH-OPTION...] -- --camera CAMERA.json [RENDER-OPTION...]
#
# submits `lf render SCENE --shard I/N` for I = 1..N as a job array and
# `lf merge` into IMAGE (.png or .exr) once all have succeeded; the image is
# byte for byte the unsharded render. Options as for build-slabs.sh.
set -euo pipefail
[ $# -ge 1 ] && [[ $1 != -* ]] || { awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0" >&2; exit 2; }
LF_SLURM_DRIVER=render.sh exec "$(dirname "$0")/submit.sh" lf render "$@"
