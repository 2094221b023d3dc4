#!/bin/bash
# One task of a night's array job: task K of N reduces the K-th block of the frames into
# $OUT/shard-K (per-frame products only). submit.sh sets PIPELINE, OUT and SHARDS.
#SBATCH --job-name=astroplate-shard
#SBATCH --cpus-per-task=2
#SBATCH --mem=2G
#SBATCH --time=02:00:00
#SBATCH --requeue
#SBATCH --output=astroplate-shard-%A_%a.out
set -euo pipefail
: "${PIPELINE:?set by submit.sh}" "${OUT:?set by submit.sh}" "${SHARDS:?set by submit.sh}"
K=${SLURM_ARRAY_TASK_ID:?not an array task}
# --resume: a task that was preempted or requeued keeps the frames it had finished.
exec "${ASTROPLATE:-astroplate}" run "$PIPELINE" --shard "$K/$SHARDS" \
    --out "$OUT/shard-$K" --threads "${SLURM_CPUS_PER_TASK:-1}" --resume
