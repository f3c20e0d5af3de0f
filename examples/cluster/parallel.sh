#!/usr/bin/env bash
# A sweep spread over local cores (or, with --sshlogin, over machines) by GNU parallel, then
# merged: the merged cells.csv is byte for byte the cells.csv of one unsharded run.
#
#   examples/cluster/parallel.sh SWEEP.toml OUT [SHARDS] [JOBS]
#
# runs `sightline sweep --config SWEEP.toml --out OUT/shards/I --shard I/SHARDS` for
# I = 1..SHARDS, JOBS at a time, then `sightline sweep merge OUT/shards/* --out OUT/merged`.
# SIGHTLINE (default: `sightline` on PATH) is the binary.
set -euo pipefail
sweep_file=${1:?usage: parallel.sh SWEEP.toml OUT [SHARDS] [JOBS]}
out=${2:?usage: parallel.sh SWEEP.toml OUT [SHARDS] [JOBS]}
shards=${3:-4}
jobs=${4:-2}
bin=${SIGHTLINE:-sightline}
mkdir -p "$out/shards"
# Each shard runs its cells on all cores by default; with JOBS shards at once, give each
# nproc/JOBS threads (rayon), so the machine is not oversubscribed. Results do not depend on it.
threads=$(( $(nproc) / jobs )); [ "$threads" -ge 1 ] || threads=1
seq 1 "$shards" | RAYON_NUM_THREADS=$threads parallel --halt now,fail=1 -j "$jobs" \
    "$bin" sweep --config "$sweep_file" --out "$out/shards/{}" --shard "{}/$shards" --force
"$bin" sweep merge "$out"/shards/* --out "$out/merged" --force
