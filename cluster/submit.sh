#!/bin/bash
# Submits a night as a Slurm array of N shards and its merge as a job that starts when all of
# them have succeeded (docs/cluster.md). Prints the merge job's id.
#   cluster/submit.sh PIPELINE.toml N OUT [extra sbatch options...]
# OUT must be on a file system every node sees; the products end in OUT/night.
set -euo pipefail
if [ $# -lt 3 ]; then
    echo "usage: $0 PIPELINE.toml N OUT [sbatch options...]" >&2
    exit 2
fi
pipeline=$(realpath "$1")
n=$2
out=$(realpath -m "$3")
shift 3
here=$(dirname "$(realpath "$0")")
mkdir -p "$out"
env=ALL,PIPELINE="$pipeline",OUT="$out",SHARDS="$n"
array=$(sbatch --parsable --chdir="$out" --array=1-"$n" --export="$env" "$@" "$here/shard.sbatch")
sbatch --parsable --chdir="$out" --dependency=afterok:"${array%%;*}" --kill-on-invalid-dep=yes \
    --export="$env" "$@" "$here/merge.sbatch"
