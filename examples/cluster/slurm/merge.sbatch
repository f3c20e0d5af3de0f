#!/usr/bin/env bash
# The merge after every shard of sweep-array.sbatch succeeded (queued by submit.sh with
# --dependency=afterok:ARRAY_JOB_ID): `sightline sweep merge OUT/shards/* --out OUT/merged`.
#SBATCH --job-name=sightline-merge
#SBATCH --cpus-per-task=1
#SBATCH --mem=2G
#SBATCH --time=00:20:00
#SBATCH --output=sightline-merge-%j.out
set -euo pipefail
: "${OUT:?set OUT to the output directory}"
"${SIGHTLINE:-sightline}" sweep merge "$OUT"/shards/* --out "$OUT/merged" --force
