#!/bin/bash
# An experiment spread over a Slurm job array (not run here: no Slurm on these machines).
# Task I of the array runs shard I/N of the experiment's (algorithm, run) pairs, pair k going to
# shard k mod N, each with the seed it has in the whole experiment; its results land in
# $OUT/shard-I/. The report of the whole experiment reads the shards' parent folder.
#
# From the repository's root, with `cargo build --release --locked --bin sgim` done on a
# filesystem every node sees (the configs' paths are relative to it):
#
#   job=$(sbatch --parsable examples/cluster/slurm-experiment.sh)
#   sbatch --dependency=afterok:$job --wrap "target/release/sgim report results/paper"
#
# N is the array's size: --array=0-(N-1), numbered from 0 as --shard numbers shards. More
# shards than pairs is an error (the paper's protocol has 5 algorithms x 10 runs = 50 pairs).
# Each task runs its pairs in parallel on the cores Slurm gives it (the experiment file's
# `threads = 0`: one run per available core).
#SBATCH --job-name=sgim-experiment
#SBATCH --array=0-9
#SBATCH --cpus-per-task=2
#SBATCH --mem=4G
#SBATCH --time=01:00:00
#SBATCH --output=slurm-%A_%a.log
set -euo pipefail

EXPERIMENT=${EXPERIMENT:-configs/experiments/paper-simulation.toml}
OUT=${OUT:-results/paper}

if [ "${SLURM_ARRAY_TASK_MIN:-}" != 0 ] || [ -z "${SLURM_ARRAY_TASK_COUNT:-}" ]; then
    echo "run as a job array numbered from 0: sbatch --array=0-(N-1) $0" >&2
    exit 2
fi
shard="$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT"
exec target/release/sgim experiment "$EXPERIMENT" --shard "$shard" \
    --out "$OUT/shard-$SLURM_ARRAY_TASK_ID" --no-record
