#!/bin/bash
# The night's run-level products (premium, report, the top-level tables) from its N shards,
# once every task of the array has succeeded. submit.sh sets OUT and SHARDS.
#SBATCH --job-name=astroplate-merge
#SBATCH --cpus-per-task=2
#SBATCH --mem=2G
#SBATCH --time=00:30:00
#SBATCH --output=astroplate-merge-%j.out
set -euo pipefail
: "${OUT:?set by submit.sh}" "${SHARDS:?set by submit.sh}"
shards=()
for k in $(seq 1 "$SHARDS"); do shards+=("$OUT/shard-$k"); done
exec "${ASTROPLATE:-astroplate}" merge "${shards[@]}" --out "$OUT/night" \
    --threads "${SLURM_CPUS_PER_TASK:-1}" --force
