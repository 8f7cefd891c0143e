#!/usr/bin/env bash
# One band of a farm render: the job script of a Slurm array (docs/farm.md), also
# usable by hand or from GNU parallel.
#
#   sbatch --array=0-$((N-1)) farm/render-band.sh SCENE N PARTS_DIR [render options…]
#   farm/render-band.sh SCENE N PARTS_DIR [render options…] K     (without Slurm: K last)
#
# Renders band K of N (K = $SLURM_ARRAY_TASK_ID under Slurm) of SCENE to
# PARTS_DIR/part-K.exr with `scanrender render --band K/N`, on the cores Slurm gave
# the task. Paths are relative to the repository (Slurm runs the job in the
# directory sbatch was called from, $SLURM_SUBMIT_DIR; run sbatch from the
# repository root), and the binary is the repository's release build.
#SBATCH --job-name=scanrender-band
#SBATCH --cpus-per-task=1
#SBATCH --output=slurm-%A_%a.out
set -euo pipefail
if [ -n "${SLURM_SUBMIT_DIR:-}" ]; then cd "$SLURM_SUBMIT_DIR"; else cd "$(dirname "$0")/.."; fi
scene=$1 n=$2 parts=$3
shift 3
if [ -n "${SLURM_ARRAY_TASK_ID:-}" ]; then
  k=$SLURM_ARRAY_TASK_ID
else
  k=${*: -1}
  set -- "${@:1:$#-1}"
fi
mkdir -p "$parts"
# --resume: a task that is requeued (node failure, preemption) continues its band.
exec target/release/scanrender render "$scene" --band "$k/$n" --resume --quiet \
  --threads "${SLURM_CPUS_PER_TASK:-1}" -o "$parts/part-$k.exr" "$@"
