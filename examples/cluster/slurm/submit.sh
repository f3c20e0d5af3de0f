#!/usr/bin/env bash
# Queue a sweep as a Slurm array of N shards and its merge as a job that starts only when every
# shard succeeded:
#
#   examples/cluster/slurm/submit.sh SWEEP.toml OUT N
#
# which runs
#
#   jid=$(sbatch --parsable --array=1-N --export=ALL,SWEEP=...,OUT=... sweep-array.sbatch)
#   sbatch --dependency=afterok:$jid --export=ALL,OUT=... merge.sbatch
set -euo pipefail
sweep_file=$(realpath "${1:?usage: submit.sh SWEEP.toml OUT N}")
out=$(realpath -m "${2:?usage: submit.sh SWEEP.toml OUT N}")
n=${3:?usage: submit.sh SWEEP.toml OUT N}
here=$(dirname "$(realpath "$0")")
jid=$(sbatch --parsable --array="1-$n" --export="ALL,SWEEP=$sweep_file,OUT=$out" \
    "$here/sweep-array.sbatch")
jid=${jid%%;*}
sbatch --dependency="afterok:$jid" --export="ALL,OUT=$out" "$here/merge.sbatch"
echo "queued array job $jid ($n shards) and its merge into $out/merged"
