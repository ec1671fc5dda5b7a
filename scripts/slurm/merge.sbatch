#!/usr/bin/env bash
# The merge of a SLURM array's shards (docs/cluster.md), run after every shard task
# succeeded (`--dependency=afterok:<array job>`, submit.sh). Joins
# $FASTCAL_OUT_DIR/shard_*_of_N.h5 into $FASTCAL_OUT_DIR/$FASTCAL_MERGED (default
# merged.h5) and verifies it: `fastcal merge` refuses a missing shard, a shard of
# another build or overlapping shards; then `fastcal info` must report the database
# complete. Exit non-zero (and no merged file) on any failure.
#SBATCH --job-name=fastcal-merge
set -euo pipefail
fastcal=${FASTCAL:-fastcal}
: "${FASTCAL_OUT_DIR:?FASTCAL_OUT_DIR is not set (submit with scripts/slurm/submit.sh)}"
: "${FASTCAL_SHARDS:?FASTCAL_SHARDS (the number of shards) is not set}"
merged=$FASTCAL_OUT_DIR/${FASTCAL_MERGED:-merged.h5}
inputs=()
for k in $(seq 1 "$FASTCAL_SHARDS"); do
  f=$FASTCAL_OUT_DIR/shard_${k}_of_${FASTCAL_SHARDS}.h5
  [ -e "$f" ] || { echo "merge: shard $k/$FASTCAL_SHARDS is missing ($f)" >&2; exit 1; }
  [ ! -e "$f.journal" ] || { echo "merge: shard $k/$FASTCAL_SHARDS is unfinished ($f.journal exists)" >&2; exit 1; }
  inputs+=(--db "$f")
done
"$fastcal" merge "${inputs[@]}" --out "$merged"
"$fastcal" info --db "$merged" | tee "$merged.info"
grep -q "^entries .*(complete[;)]" "$merged.info" || { echo "merge: $merged is not complete" >&2; exit 1; }
echo "merged $FASTCAL_SHARDS shards into $merged"
