#!/bin/bash
# One task of a Slurm job array rendering a soltex job: task K of the array renders shard K/N of
# the job's work units (frames × tiles, frame-major), N being the size of the array.
#
#   sbatch --array=1-8 -c 4 farm/slurm/soltex-array.sbatch SCENE OUT [FLAG…]
#
# OUT is the frame pattern (out/frame-####.png); FLAG… are soltex render's own: --frames SPEC,
# --tiles N|CxR, --size WxH, --aa N, --set NAME=VALUE, --lib DIR. The task adds --shard,
# --skip-existing and --threads (the CPUs Slurm gave it). SOLTEX names the executable
# (default: soltex on PATH). soltex's exit code is the task's: 1 an I/O or runtime failure
# worth resubmitting, 2 a scene or usage error that no retry fixes, 3 a render error.
#
# Slurm does not retry a failed index by itself: resubmit the same command. --skip-existing
# makes every shard skip the units already on disk with the right fingerprint, so only what is
# missing renders. Resubmit the whole array (--array=1-N, the same N): the shard boundaries
# depend on N. To run only some indices (--array=3,7), export SOLTEX_SHARDS=N.
#SBATCH --job-name=soltex-render
#SBATCH --cpus-per-task=1
#SBATCH --output=soltex-render-%A_%a.log
set -euo pipefail
if [ -z "${SLURM_ARRAY_TASK_ID:-}" ]; then
    echo "soltex-array.sbatch: not an array task; submit it with sbatch --array=1-N" >&2
    exit 2
fi
if [ $# -lt 2 ]; then
    echo "usage: sbatch --array=1-N soltex-array.sbatch SCENE OUT [FLAG…]" >&2
    exit 2
fi
shards=${SOLTEX_SHARDS:-}
if [ -z "$shards" ]; then
    if [ "$SLURM_ARRAY_TASK_MIN" != 1 ] || [ "$SLURM_ARRAY_TASK_MAX" != "$SLURM_ARRAY_TASK_COUNT" ]; then
        echo "soltex-array.sbatch: the array is not 1-N (min $SLURM_ARRAY_TASK_MIN, max" \
            "$SLURM_ARRAY_TASK_MAX, $SLURM_ARRAY_TASK_COUNT tasks); export SOLTEX_SHARDS=N" >&2
        exit 2
    fi
    shards=$SLURM_ARRAY_TASK_COUNT
fi
scene=$1 out=$2
shift 2
mkdir -p -- "$(dirname -- "$out")"
exec "${SOLTEX:-soltex}" render "$scene" -o "$out" "$@" \
    --shard "$SLURM_ARRAY_TASK_ID/$shards" \
    --skip-existing \
    --threads "${SLURM_CPUS_PER_TASK:-1}"
