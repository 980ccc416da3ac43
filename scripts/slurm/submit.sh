#!/usr/bin/env bash
# Submits a sharded run to Slurm: a job array of N shards and a merge job
# that starts once every shard has succeeded. Called by build-slabs.sh,
# render.sh and export-slabs.sh, which name the program (lf or vlf) and
# subcommand:
#
#   submit.sh PROGRAM SUBCOMMAND INPUT -o OUTPUT --shards N [--only LIST]
#             [--shard-dir DIR] [--lf PATH] [--vlf PATH] [--wait]
#             [SBATCH-OPTION...] [-- SUBCOMMAND-OPTION...]
#
# --lf and --vlf name the programs (default: on PATH; lf, which merges,
# beside vlf for export-slabs.sh).
#
# Shared storage is assumed: INPUT, OUTPUT, the shard directory and the
# programs must be at the same paths on every node (relative paths are made
# absolute here).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
usage() {
    awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0" >&2
    exit 2
}
[ $# -ge 3 ] || usage
prog=$1 sub=$2 input=$3
shift 3
out="" n="" only="" dir="" lf="" vlf="" wait=0
sbatch_opts=() prog_opts=()
me=${LF_SLURM_DRIVER:-$(basename "$0")}
die() { echo "$me: $*" >&2; exit 2; }
value() { [ $# -ge 2 ] || die "$1 needs a value"; }
while [ $# -gt 0 ]; do
    case $1 in
        -o|--output) value "$@"; out=$2; shift 2 ;;
        --shards) value "$@"; n=$2; shift 2 ;;
        --only) value "$@"; only=$2; shift 2 ;;
        --shard-dir) value "$@"; dir=$2; shift 2 ;;
        --lf) value "$@"; lf=$2; shift 2 ;;
        --vlf) value "$@"; vlf=$2; shift 2 ;;
        --wait) wait=1; shift ;;
        --) shift; prog_opts=("$@"); break ;;
        -h|--help) usage ;;
        *) sbatch_opts+=("$1"); shift ;;
    esac
done
[ -n "$out" ] || die "no output: give -o OUTPUT"
[[ $n =~ ^[1-9][0-9]{0,3}$ ]] && [ "$n" -le 4096 ] || die "--shards N: a number from 1 to 4096, not \`$n'"
[ -e "$input" ] || die "$input: no such file"
[[ -z $only || $only =~ ^[0-9,-]+$ ]] || die "--only LIST: shard numbers such as 3 or 2,5-7, not \`$only'"
command -v sbatch >/dev/null || die "sbatch not found: is this a Slurm submit host?"
abs() { case $1 in /*) printf '%s\n' "$1" ;; *) printf '%s/%s\n' "$PWD" "$1" ;; esac; }
resolve() { # a program given by name or path, as an absolute path
    local p
    p=$(command -v "$1") || die "$1: program not found (give its path: --lf PATH, or --vlf PATH for export-slabs.sh)"
    abs "$p"
}
case $prog in
    lf) bin=$(resolve "${lf:-lf}"); lf=$bin ;;
    vlf) bin=$(resolve "${vlf:-vlf}"); lf=$(resolve "${lf:-$(dirname "$bin")/lf}") ;;
    *) die "unknown program \`$prog' (lf or vlf)" ;;
esac
input=$(abs "$input")
out=$(abs "${out%/}")
dir=$(abs "${dir:-$out.shards}")
mkdir -p "$dir"
array=${only:-1-$n}
jid=$(sbatch --parsable --array="$array" --output="$dir/slurm-%A_%a.out" "${sbatch_opts[@]}" \
    "$here/shard.sbatch" "$bin" "$sub" "$n" "$dir" "$input" "${prog_opts[@]}")
jid=${jid%%;*}
echo "submitted shards $array of $n as job array $jid (logs: $dir/slurm-${jid}_I.out)"
merge_opts=(--parsable --dependency="afterok:$jid" --kill-on-invalid-dep=yes --output="$dir/slurm-merge-%j.out")
[ $wait -eq 1 ] && merge_opts+=(--wait)
echo "submitting the merge -> $out (after every shard succeeds)"
set +e
mid=$(sbatch "${merge_opts[@]}" "${sbatch_opts[@]}" "$here/merge.sbatch" "$lf" "$dir" "$out")
rc=$?
set -e
mid=${mid%%;*}
if [ $wait -eq 1 ]; then
    if [ $rc -ne 0 ]; then
        echo "the merge job ${mid:-?} did not succeed (exit $rc): a shard failed, or the set is incomplete;" >&2
        echo "see $dir/slurm-*.out, then resubmit the missing shards with --only LIST" >&2
        exit 1
    fi
    echo "merged -> $out"
else
    echo "merge job $mid; watch with: squeue -j $jid,$mid"
fi
