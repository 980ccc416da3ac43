#!/usr/bin/env bash
#SBATCH --job-name=lf-merge
#SBATCH --requeue
#SBATCH --open-mode=append
#
# The merge of a sharded run, submitted by submit.sh with
# --dependency=afterok on the shards' job array:
#
#   sbatch merge.sbatch LF DIR OUTPUT
#
# runs `LF merge DIR/shard-*.lfshard -o OUTPUT`. The merge checks the set
# (every shard present once, all of one job) and names what is missing.
set -u
if [ $# -ne 3 ]; then
    echo "usage: sbatch merge.sbatch LF DIR OUTPUT" >&2
    exit 2
fi
lf=$1 dir=$2 out=$3
echo "lf-merge: $dir -> $out on $(hostname) at $(date -u +%FT%TZ)"
shopt -s nullglob
shards=("$dir"/shard-*.lfshard)
if [ ${#shards[@]} -eq 0 ]; then
    echo "lf-merge: no shard files in $dir" >&2
    exit 1
fi
exec "$lf" merge "${shards[@]}" -o "$out"
