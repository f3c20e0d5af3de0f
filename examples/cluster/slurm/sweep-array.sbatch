#!/usr/bin/env bash
# One shard of a sweep per array task. Submit with submit.sh (which also queues the merge), or:
#
#   sbatch --array=1-8 --export=ALL,SWEEP=$PWD/examples/sweeps/blob-speed.toml,OUT=$PWD/out/blob-speed \
#       examples/cluster/slurm/sweep-array.sbatch
#
# Task I of an array of N runs `sightline sweep --shard I/N` (Slurm's task ids are 1-based, as
# the shard index); N is SLURM_ARRAY_TASK_COUNT, so the array size alone decides the split.
#SBATCH --job-name=sightline-sweep
#SBATCH --cpus-per-task=2
#SBATCH --mem=4G
#SBATCH --time=02:00:00
#SBATCH --output=sightline-sweep-%A_%a.out
set -euo pipefail
: "${SWEEP:?set SWEEP to the sweep file}" "${OUT:?set OUT to the output directory}"
I=${SLURM_ARRAY_TASK_ID:?run as an array job (sbatch --array=1-N)}
N=${SLURM_ARRAY_TASK_COUNT:?run as an array job (sbatch --array=1-N)}
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}
mkdir -p "$OUT/shards"
"${SIGHTLINE:-sightline}" sweep --config "$SWEEP" --out "$OUT/shards/$I" --shard "$I/$N" --force
