#!/usr/bin/env bash
# One shard of a fastcal database build, as one task of a SLURM array (docs/cluster.md).
# Submitted by submit.sh as `sbatch --array=1-N shard.sbatch`; task k builds
# --shard k/N into $FASTCAL_OUT_DIR/shard_k_of_N.h5.
#
# Resumable: a requeued task (node failure, preemption, `scontrol requeue`) finds its
# journal and continues with --resume; a task whose shard is already complete (the
# database without a journal) does nothing. Environment (exported by submit.sh):
#   FASTCAL            the fastcal program (default: fastcal on PATH)
#   FASTCAL_OUT_DIR    where the shards go (shared by every node)
#   FASTCAL_BUILD_ARGS the layout and temperatures, e.g. "--layout small --temperatures-c 10:10:30"
#SBATCH --job-name=fastcal-shard
#SBATCH --requeue
#SBATCH --open-mode=append
set -euo pipefail
fastcal=${FASTCAL:-fastcal}
: "${FASTCAL_OUT_DIR:?FASTCAL_OUT_DIR is not set (submit with scripts/slurm/submit.sh)}"
: "${SLURM_ARRAY_TASK_ID:?not a SLURM array task (SLURM_ARRAY_TASK_ID is not set)}"
k=$SLURM_ARRAY_TASK_ID
n=${SLURM_ARRAY_TASK_COUNT:-$((SLURM_ARRAY_TASK_MAX - SLURM_ARRAY_TASK_MIN + 1))}
out=$FASTCAL_OUT_DIR/shard_${k}_of_${n}.h5
threads=${SLURM_CPUS_PER_TASK:-1}
echo "fastcal shard $k/$n on $(hostname) (job ${SLURM_JOB_ID:-?}, restart ${SLURM_RESTART_COUNT:-0}), $threads threads -> $out"
if [ -e "$out.journal" ]; then
  mode=(--resume)
  echo "resuming from $out.journal"
elif [ -e "$out" ]; then
  echo "$out is complete (no journal): nothing to do"
  exit 0
else
  mode=()
fi
# shellcheck disable=SC2086  # FASTCAL_BUILD_ARGS is a list of options
exec "$fastcal" build ${FASTCAL_BUILD_ARGS:-} --shard "$k/$n" --threads "$threads" --out "$out" "${mode[@]}"
