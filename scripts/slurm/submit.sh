#!/usr/bin/env bash
# Submits a sharded fastcal database build to SLURM (docs/cluster.md): an array of N
# shard tasks and a merge job that starts only if every task succeeded.
#
# Usage: submit.sh N OUT_DIR [sbatch options for the shards...] -- BUILD OPTIONS...
#   e.g. submit.sh 64 /shared/fastcal --partition=compute --cpus-per-task=4 --mem-per-cpu=1G \
#          --time=01:00:00 -- --layout default --temperatures-c -10:5:40
# Prints the two job ids ("ARRAY_ID MERGE_ID"). FASTCAL names the program (default:
# fastcal on PATH); the shard and merge scripts are the ones beside this one.
set -euo pipefail
[ $# -ge 2 ] || { sed -n '2,10p' "$0" >&2; exit 2; }
n=$1 out_dir=$2
shift 2
[[ "$n" =~ ^[1-9][0-9]*$ ]] || { echo "submit.sh: N must be a positive integer (got '$n')" >&2; exit 2; }
sbatch_opts=()
while [ $# -gt 0 ] && [ "$1" != "--" ]; do sbatch_opts+=("$1"); shift; done
[ "${1:-}" = "--" ] && shift
here=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$out_dir"
out_dir=$(cd "$out_dir" && pwd)
export FASTCAL=${FASTCAL:-$(command -v fastcal || echo fastcal)} FASTCAL_OUT_DIR=$out_dir FASTCAL_SHARDS=$n FASTCAL_BUILD_ARGS="$*"
array=$(sbatch --parsable --export=ALL --array=1-"$n" --output="$out_dir/shard_%a.log" "${sbatch_opts[@]}" "$here/shard.sbatch")
array=${array%%;*}
merge=$(sbatch --parsable --export=ALL --dependency=afterok:"$array" --kill-on-invalid-dep=yes --output="$out_dir/merge.log" \
  "$here/merge.sbatch")
echo "$array ${merge%%;*}"
