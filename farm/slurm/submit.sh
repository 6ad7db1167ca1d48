#!/usr/bin/env bash
# Submits a soltex render to Slurm: a job array of SHARDS render tasks, then the stitch job
# that depends on it (afterok, killed if the array fails).
#
#   farm/slurm/submit.sh [--wait] SHARDS SCENE OUT [FLAG…]
#
# FLAG… are the render's (--frames, --tiles, --size, --aa, --set, --lib); both jobs get them.
# sbatch options for both jobs go in SBATCH_ARGS (e.g. SBATCH_ARGS="-p render -c 8"); SOLTEX
# names the executable. Without --wait it prints the two job ids and returns. With --wait it
# returns when the stitch job ends or is cancelled, and exits 0 only if every render task and
# the stitch succeeded; otherwise it prints each failed task and exits with the highest soltex
# exit code among them (2: a scene or usage error, do not resubmit; 1 or 3: resubmit the same
# command — finished work is skipped).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
wait=
if [ "${1:-}" = --wait ]; then wait=1; shift; fi
if [ $# -lt 3 ] || ! [[ $1 =~ ^[1-9][0-9]*$ ]]; then
    echo "usage: $0 [--wait] SHARDS SCENE OUT [FLAG…]" >&2
    exit 2
fi
shards=$1 scene=$2 out=$3
shift 3
read -r -a extra <<<"${SBATCH_ARGS:-}"
render=$(sbatch --parsable "${extra[@]}" --array="1-$shards" \
    "$here/soltex-array.sbatch" "$scene" "$out" "$@")
render=${render%%;*}
echo "render: job array $render (1-$shards)"
stitch_args=("${extra[@]}" --dependency="afterok:$render" --kill-on-invalid-dep=yes)
if [ -z "$wait" ]; then
    stitch=$(sbatch --parsable "${stitch_args[@]}" "$here/soltex-stitch.sbatch" "$scene" "$out" "$@")
    echo "stitch: job ${stitch%%;*}"
    exit 0
fi
# sbatch --wait returns 0 for a job cancelled because its dependency failed, so the outcome is
# read from the jobs' records, not from sbatch's exit code.
stitch_out=$(sbatch --parsable --wait "${stitch_args[@]}" "$here/soltex-stitch.sbatch" \
    "$scene" "$out" "$@") || true
stitch=${stitch_out%%;*}
stitch=${stitch##*$'\n'}
echo "stitch: job $stitch"
worst=0
while read -r line; do
    id=$(grep -o '^JobId=[^ ]*' <<<"$line" | cut -d= -f2)
    array=$(grep -o ' ArrayJobId=[^ ]*' <<<"$line" | cut -d= -f2 || true)
    task=$(grep -o ' ArrayTaskId=[^ ]*' <<<"$line" | cut -d= -f2 || true)
    if [ -n "$array" ]; then id=${array}_$task; fi
    state=$(grep -o 'JobState=[^ ]*' <<<"$line" | cut -d= -f2)
    code=$(grep -o ' ExitCode=[0-9]*:[0-9]*' <<<"$line" | cut -d= -f2)
    if [ "$state" != COMPLETED ]; then
        echo "failed: job $id: $state, exit $code" >&2
        status=${code%%:*}
        [ "$status" -gt 0 ] || status=1
        [ "$status" -le "$worst" ] || worst=$status
    fi
done < <(scontrol -o show job "$render"; scontrol -o show job "$stitch")
exit "$worst"
