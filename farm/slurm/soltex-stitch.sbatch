#!/bin/bash
# The stitch job of a tiled soltex render: assembles every frame from its tiles, once the render
# array is done. Submit it as a dependent job, with the render's own flags:
#
#   jid=$(sbatch --parsable --array=1-8 farm/slurm/soltex-array.sbatch SCENE OUT FLAG…)
#   sbatch --dependency=afterok:$jid --kill-on-invalid-dep=yes \
#       farm/slurm/soltex-stitch.sbatch SCENE OUT FLAG…
#
# FLAG… must be the render's (--frames, --tiles, --size, --aa, --set, --lib): they give the
# fingerprint every tile must carry. A frame already assembled is skipped; the tiles of each
# assembled frame are removed. If a render task fails, Slurm cancels this job
# (DependencyNeverSatisfied) instead of leaving it pending forever.
#SBATCH --job-name=soltex-stitch
#SBATCH --cpus-per-task=1
#SBATCH --output=soltex-stitch-%j.log
set -euo pipefail
if [ $# -lt 2 ]; then
    echo "usage: sbatch soltex-stitch.sbatch SCENE OUT [FLAG…]" >&2
    exit 2
fi
scene=$1 out=$2
shift 2
exec "${SOLTEX:-soltex}" stitch "$scene" -o "$out" "$@" --skip-existing --remove-tiles
