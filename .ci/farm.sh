#!/usr/bin/env bash
# Farm checks (issue #13): the job templates and scripts of farm/ run by the real runners —
# openjd-cli (PyPI, in a venv), a single-node Slurm and GNU parallel (Debian packages, installed
# here if missing) — each output compared byte for byte with one soltex process rendering the
# same job, plus a resume, a killed-and-rerun job and a failing scene.
#
#   bash .ci/farm.sh            # after cargo build --release; SOLTEX=path overrides the binary
#
# Needs root (apt-get, the Slurm daemons run as root). Every runner call is bounded by timeout;
# every daemon started here is stopped by its PID on exit. Prints `farm: N passed, M failed`
# last and exits non-zero if anything failed. FARM_KEEP=1 keeps the work folder.
set -uo pipefail
cd "$(dirname "$0")/.." || exit 1
root=$PWD
soltex=${SOLTEX:-$root/target/release/soltex}
scene=$root/scenes/anim/orange-turn.stx
size=120x90        # small frames: the point is the plumbing, not the pixels
frames=1-6
work=$(mktemp -d "${TMPDIR:-/tmp}/soltex-farm.XXXXXX")
passed=0
failed=0
daemons=()         # pid files of the daemons started here

say() { echo "farm: $*"; }
show_log() { echo "--- $1 (last lines)" >&2; tail -n "${2:-15}" "$1" >&2; }
ok() { passed=$((passed + 1)); say "ok - $1"; }
bad() { failed=$((failed + 1)); say "FAILED - $1"; }
# check NAME COMMAND…: runs a check function, counting it; returns its status.
check() {
    local name=$1
    shift
    if "$@"; then ok "$name"; else bad "$name"; return 1; fi
}
finish() {
    say "$passed passed, $failed failed"
    [ "$failed" -eq 0 ]
    exit $?
}
# Stops the daemons by the PIDs they recorded, waiting for each to go.
stop_daemons() {
    local f pid i
    for f in "${daemons[@]}"; do
        [ -s "$f" ] || continue
        pid=$(cat "$f")
        kill "$pid" 2>/dev/null || continue
        for i in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.2; done
        kill -KILL "$pid" 2>/dev/null || true
    done
    daemons=()
}
cleanup() {
    stop_daemons
    if [ -n "${FARM_KEEP:-}" ]; then say "work folder kept: $work"; else rm -rf "$work"; fi
}
trap cleanup EXIT
trap 'bad "terminated by a signal"; finish' TERM INT
# fatal MESSAGE: a failure that stops every later check.
fatal() {
    bad "$1"
    finish
}

# ---- setup ----------------------------------------------------------------------------------
[ "$(id -u)" -eq 0 ] || fatal "must run as root (apt-get, Slurm daemons)"
[ -x "$soltex" ] || fatal "no soltex binary at $soltex (run cargo build --release first)"
"$soltex" render --help | grep -q -- --shard ||
    fatal "$soltex has no --shard: not a build with the farm flags"
[ -f "$scene" ] || fatal "no example scene $scene"

apt_install() {
    export DEBIAN_FRONTEND=noninteractive
    { timeout 300 apt-get update -qq && timeout 600 apt-get install -y -qq "$@"; } \
        >"$work/apt.log" 2>&1 || { show_log "$work/apt.log" 30; return 1; }
}
missing=()
for c in sbatch slurmctld slurmd munged mungekey parallel; do
    command -v "$c" >/dev/null || missing+=("$c")
done
if [ ${#missing[@]} -gt 0 ]; then
    say "installing Slurm, munge and GNU parallel (missing: ${missing[*]})"
    apt_install slurmctld slurmd slurm-client munge parallel || fatal "apt-get install of the runners"
fi

venv=$root/target/farm/venv
ojd=$venv/bin/openjd
if ! "$ojd" --version 2>/dev/null | grep -q '0\.8\.0'; then
    rm -rf "$venv"
    mkdir -p "$(dirname "$venv")"
    if ! { command -v python3 >/dev/null && python3 -m venv "$venv"; }; then
        rm -rf "$venv"
        apt_install python3 python3-venv && /usr/bin/python3 -m venv "$venv" ||
            fatal "python3 -m venv"
    fi
    timeout 300 "$venv/bin/pip" install -q --disable-pip-version-check openjd-cli==0.8.0 ||
        fatal "pip install openjd-cli==0.8.0"
fi
py=$venv/bin/python
say "soltex $("$soltex" --version), $("$ojd" --version 2>&1), $(slurmctld -V), $(parallel --version | head -1)"

# ---- helpers --------------------------------------------------------------------------------
nframes=6
frame() { printf '%s/frame-%04d.png' "$1" "$2"; }
# count DIR REGEX: how many names in DIR (dot files too) match REGEX; every name here is ours.
# shellcheck disable=SC2010
count() { ls -A "$1" 2>/dev/null | grep -c -E "$2"; }
# same_frames DIR [any]: DIR holds the reference's frames, byte for byte, and no tile (unless
# `any`).
same_frames() {
    local dir=$1 i
    for i in $(seq "$nframes"); do
        cmp "$(frame "$ref" "$i")" "$(frame "$dir" "$i")" || return 1
    done
    if [ "${2:-}" != any ] && [ "$(count "$dir" '^frame-.*\.tile-')" -gt 0 ]; then
        echo "$(count "$dir" '^frame-.*\.tile-') tiles left in $dir" >&2
        return 1
    fi
}
# stamp DIR [REGEX]: one line per file (matching REGEX): name, inode and modification time (a
# rewrite changes both: soltex writes a new file and renames it).
stamp() { (cd "$1" && stat -c '%n %i %y' -- *) | grep -E "^${2:-}" | sort; }
# openjd_run TEMPLATE LOG PARAM…: openjd run, bounded, its log kept in LOG.
openjd_run() {
    local template=$1 log=$2
    shift 2
    timeout -k 10 240 "$ojd" run "$template" "$@" >"$log" 2>&1
}

render_template=$root/farm/openjd/render/template.yaml
batch_template=$root/farm/openjd/batch/template.yaml
render_params=(-p "Scene=$scene" -p "Frames=$frames" -p "Size=$size" -p "Soltex=$soltex")

# ---- the reference: one process renders the whole job -----------------------------------------
ref=$work/ref
mkdir -p "$ref"
timeout 300 "$soltex" render "$scene" -o "$ref/frame-####.png" --frames "$frames" --size "$size" -q ||
    fatal "reference render of $scene"
[ "$(ls "$ref" | wc -l)" -eq "$nframes" ] || fatal "the reference render wrote $(ls "$ref" | wc -l) files, not $nframes"
say "reference: $nframes frames of $scene at $size"

# ---- OpenJD ---------------------------------------------------------------------------------
check "openjd check farm/openjd/render/template.yaml" "$ojd" check "$render_template"
check "openjd check farm/openjd/batch/template.yaml" "$ojd" check "$batch_template"

openjd_render() {
    local out=$work/openjd
    openjd_run "$render_template" "$work/openjd.log" "${render_params[@]}" -p "OutputDir=$out" \
        -p FramesPerTask=4 -p TileColumns=2 -p TileRows=2 || { show_log "$work/openjd.log"; return 1; }
    # 6 frames in chunks of 4 (openjd balances them: 1-3, 4-6) × a 2x2 grid, then 2 stitch
    # chunks; soltex says (--progress openjd) it rendered each of the 4 tiles of every frame.
    local chunks k n
    chunks=$(grep -c 'Frame(CHUNK\[INT\]) = ' "$work/openjd.log")
    [ "$chunks" -eq 10 ] || { echo "expected 8 render + 2 stitch tasks, saw $chunks" >&2; return 1; }
    for k in 1 2 3 4; do
        n=$(grep -c -E "openjd_status: frame [0-9]+: rendering .*\.tile-$k-of-4\.png" "$work/openjd.log")
        [ "$n" -eq "$nframes" ] ||
            { echo "tile $k of the 2x2 grid was rendered for $n frames, not $nframes" >&2; return 1; }
    done
    same_frames "$out"
}
check "openjd run: render template, chunked frames × 2x2 tiles, stitched = reference" openjd_render

openjd_batch() {
    local dir=$work/batch-scenes out=$work/openjd-batch one=$work/batch-ref
    mkdir -p "$dir"
    cp "$root"/scenes/photos/photo0[1-5].stx "$dir"/
    timeout 300 "$soltex" batch "$dir" -o "$one" --size 64x48 -q >/dev/null || return 1
    openjd_run "$batch_template" "$work/openjd-batch.log" -p "SceneDir=$dir" -p "OutputDir=$out" \
        -p Shards=3 -p Size=64x48 -p "Soltex=$soltex" || { show_log "$work/openjd-batch.log"; return 1; }
    diff <(ls "$one") <(ls "$out") || return 1
    local f
    for f in "$one"/*; do cmp "$f" "$out/${f##*/}" || return 1; done
}
check "openjd run: batch template, 3 shards + contact sheet = one soltex batch" openjd_batch

# Killed halfway (SIGINT, as Ctrl-C), then run again: the same frames. A single SIGINT goes to
# openjd itself (timeout would signal its whole process group, and openjd-cli 0.8.0 can hang on
# a second interrupt during its cancel).
openjd_killed() {
    local out=$work/openjd-killed log=$work/openjd-killed.log pid i n
    "$ojd" run "$render_template" "${render_params[@]}" -p "OutputDir=$out" -p FramesPerTask=1 \
        -p TileRows=3 >"$log" 2>&1 &
    pid=$!
    for i in $(seq 600); do
        n=$(count "$out" '^frame-.*\.tile-')
        [ "$n" -ge 9 ] && break   # half of the 18 render tasks
        kill -0 "$pid" 2>/dev/null || break
        sleep 0.1
    done
    kill -INT "$pid" 2>/dev/null
    for i in $(seq 300); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    if kill -0 "$pid" 2>/dev/null; then
        kill -KILL "$pid"
        echo "openjd run did not stop within 30 s of SIGINT" >&2
        return 1
    fi
    wait "$pid" && { echo "the killed openjd run exited 0: it was not killed halfway" >&2; return 1; }
    local done_at_kill tiles_at_kill skipped
    done_at_kill=$(count "$out" '^frame-[0-9]+\.png$')
    tiles_at_kill=$(count "$out" '^frame-.*\.tile-')
    [ "$done_at_kill" -lt "$nframes" ] || { echo "all frames were done before the kill" >&2; return 1; }
    say "killed openjd run with $tiles_at_kill tiles and $done_at_kill frames on disk," \
        "$(count "$out" '^\..*\.tmp-') temporary files left by the killed task"
    openjd_run "$render_template" "$log.2" "${render_params[@]}" -p "OutputDir=$out" \
        -p FramesPerTask=1 -p TileRows=3 || { show_log "$log.2"; return 1; }
    # soltex's own word (--progress openjd) that the units on disk were not rendered again.
    skipped=$(grep -c 'openjd_status: .* is up to date' "$log.2")
    [ "$skipped" -ge "$tiles_at_kill" ] ||
        { echo "the rerun skipped $skipped units, fewer than the $tiles_at_kill tiles on disk" >&2; return 1; }
    same_frames "$out"
}
check "openjd run killed halfway, rerun: same frames as the reference" openjd_killed

# ---- Slurm (single node) ----------------------------------------------------------------------
# Two free TCP ports on the loopback for slurmctld and slurmd.
free_ports() {
    "$py" - <<'EOF'
import socket
socks = [socket.socket() for _ in range(2)]
for s in socks:
    s.bind(("127.0.0.1", 0))
print(*(s.getsockname()[1] for s in socks))
EOF
}
start_slurm() {
    local s=$work/slurm-daemons host ports
    mkdir -p "$s/state" "$s/spool" "$s/munge"
    chmod 700 "$s/munge"
    host=$(hostname -s)
    read -r -a ports < <(free_ports)
    mungekey --create --keyfile="$s/munge/munge.key" || return 1
    cat >"$s/slurm.conf" <<EOF
ClusterName=soltexfarm
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=${ports[0]}
SlurmdPort=${ports[1]}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$s/munge/munge.socket
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SwitchType=switch/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
StateSaveLocation=$s/state
SlurmdSpoolDir=$s/spool
SlurmctldPidFile=$s/slurmctld.pid
SlurmdPidFile=$s/slurmd.pid
SlurmctldLogFile=$s/slurmctld.log
SlurmdLogFile=$s/slurmd.log
NodeName=$host NodeAddr=127.0.0.1 CPUs=$(nproc) State=UNKNOWN
PartitionName=farm Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
    export SLURM_CONF=$s/slurm.conf
    daemons+=("$s/munge/munged.pid")
    munged --force --key-file="$s/munge/munge.key" --socket="$s/munge/munge.socket" \
        --pid-file="$s/munge/munged.pid" --log-file="$s/munge/munged.log" \
        --seed-file="$s/munge/munged.seed" || return 1
    daemons+=("$s/slurmctld.pid")
    slurmctld -i -f "$SLURM_CONF" || return 1
    daemons+=("$s/slurmd.pid")
    slurmd -f "$SLURM_CONF" || return 1
    local i
    for i in $(seq 60); do
        [ "$(timeout 10 sinfo -h -o %T 2>/dev/null)" = idle ] && return 0
        sleep 0.5
    done
    echo "the Slurm node is not idle after 30 s: $(sinfo 2>&1)" >&2
    show_log "$s/slurmctld.log"
    show_log "$s/slurmd.log"
    return 1
}
slurm_render() {
    local out=$work/slurm-out
    (cd "$work" && SOLTEX=$soltex timeout -k 10 240 "$root/farm/slurm/submit.sh" --wait 4 \
        "$scene" "$out/frame-####.png" --frames "$frames" --tiles 3x2 --size "$size") ||
        { tail -n 5 "$work"/soltex-*.log >&2; return 1; }
    same_frames "$out"
}
slurm_bad() {
    local out=$work/slurm-bad code=0
    (cd "$work" && SOLTEX=$soltex timeout -k 10 240 "$root/farm/slurm/submit.sh" --wait 2 \
        "$bad_scene" "$out/frame-####.png" --tiles 2 >"$work/slurm-bad.log" 2>&1) || code=$?
    cat "$work/slurm-bad.log" >&2
    [ "$code" -eq 2 ] || { echo "submit.sh exited $code, not 2" >&2; return 1; }
    grep -q 'CANCELLED' "$work/slurm-bad.log" || { echo "the stitch job was not cancelled" >&2; return 1; }
    grep -q 'broken.stx:3:9: error' "$work"/soltex-render-*.log ||
        { echo "no task log shows the located scene error" >&2; return 1; }
    [ ! -e "$out" ] || [ -z "$(ls -A "$out")" ] || { echo "files left in $out" >&2; return 1; }
}

# A scene with a syntax error: soltex exits 2, and no runner may report success.
bad_scene=$work/bad/broken.stx
mkdir -p "$work/bad"
printf 'begin\n  image;\n  draw (;\nend.\n' >"$bad_scene"
soltex_bad_code() { "$soltex" check "$bad_scene" 2>/dev/null; [ $? -eq 2 ]; }
check "the failing scene is a scene error (soltex check exits 2)" soltex_bad_code

if start_slurm; then
    ok "single-node Slurm up (munged, slurmctld -i, slurmd)"
    check "Slurm: array of 4 shards + dependent stitch (sbatch --wait) = reference" slurm_render
    check "Slurm: failing scene: submit.sh exits 2, the stitch job is cancelled" slurm_bad
else
    bad "single-node Slurm up (munged, slurmctld -i, slurmd)"
fi
stop_daemons

# ---- GNU parallel, resume -----------------------------------------------------------------------
par=$work/parallel
mkdir -p "$par" "$work/par-bad"
# par_render JOBLOG: the render of the job as 5 shards, 2 at a time.
par_render() {
    seq 5 | timeout -k 10 240 parallel --will-cite --joblog "$1" -j 2 "$soltex" render "$scene" \
        -o "$par/frame-####.png" --frames "$frames" --tiles 3x2 --size "$size" --shard '{#}/5' \
        --skip-existing --threads 1 -q
}
par_stitch() {
    timeout -k 10 120 "$soltex" stitch "$scene" -o "$par/frame-####.png" --frames "$frames" \
        --tiles 3x2 --size "$size" --skip-existing --remove-tiles
}
# joblog_ok LOG N: N jobs, all exit 0.
joblog_ok() {
    awk -v n="$2" 'NR > 1 { jobs++; if ($7 != 0 || $8 != 0) bad++ }
        END { if (jobs != n || bad) { print "joblog: " jobs " jobs, " bad+0 " failed" > "/dev/stderr"; exit 1 } }' "$1"
}
parallel_render() {
    par_render "$work/par1.log" && joblog_ok "$work/par1.log" 5 || return 1
    local tiles
    tiles=$(count "$par" '^frame-.*\.tile-')
    [ "$tiles" -eq $((nframes * 6)) ] || { echo "expected $((nframes * 6)) tiles, found $tiles" >&2; return 1; }
}
# A tile deleted before the stitch: only it renders again.
parallel_resume_tile() {
    local gone=frame-0002.tile-4-of-6.png before after
    rm "$par/$gone"
    before=$(stamp "$par")
    par_render "$work/par2.log" && joblog_ok "$work/par2.log" 5 || return 1
    [ -f "$par/$gone" ] || { echo "$gone was not rendered again" >&2; return 1; }
    after=$(stamp "$par" | grep -v -F "$gone ")
    [ "$before" = "$after" ] || { echo "other files were rewritten:" >&2; diff <(echo "$before") <(echo "$after") >&2; return 1; }
}
parallel_stitch() { par_stitch && same_frames "$par"; }
# Two frames deleted after the stitch: only their tiles render, only they are stitched, the
# other frames stay as they were.
retiled=
parallel_resume_frames() {
    local before after
    rm "$(frame "$par" 3)" "$(frame "$par" 5)"
    local missing
    missing=$("$soltex" frames "$scene" --missing -o "$par/frame-####.png" --frames "$frames" \
        --size "$size") || return 1
    [ "$missing" = "3,5" ] || { echo "soltex frames --missing printed '$missing', not '3,5'" >&2; return 1; }
    before=$(stamp "$par" 'frame-[0-9]+\.png ')
    par_render "$work/par3.log" && joblog_ok "$work/par3.log" 5 || return 1
    # shellcheck disable=SC2010
    retiled=$(ls "$par" | grep '^frame-.*\.tile-' | sed 's/\.tile-.*//' | sort -u | tr '\n' ' ')
    par_stitch || return 1
    after=$(stamp "$par" 'frame-[0-9]+\.png ' | grep -v -e '^frame-0003\.png ' -e '^frame-0005\.png ')
    [ "$before" = "$after" ] || { echo "other frames were rewritten:" >&2; diff <(echo "$before") <(echo "$after") >&2; return 1; }
    same_frames "$par" any
}
# render --skip-existing skips a tile whose frame is already stitched (on disk, same
# fingerprint): the rerun above rendered tiles of the two deleted frames only.
parallel_resume_tiles_of_frames() {
    [ "$retiled" = "frame-0003 frame-0005 " ] || { echo "tiles rendered again for: $retiled" >&2; return 1; }
    same_frames "$par"
}
parallel_bad() {
    local code=0
    seq 2 | timeout -k 10 60 parallel --will-cite --joblog "$work/par-bad.log" -j 2 "$soltex" render \
        "$bad_scene" -o "$work/par-bad/frame-####.png" --shard '{#}/2' --skip-existing -q \
        2>"$work/par-bad.err" || code=$?
    [ "$code" -ne 0 ] || { echo "parallel exited 0" >&2; return 1; }
    awk 'NR > 1 && $7 != 2 { bad++ } END { exit bad ? 1 : 0 }' "$work/par-bad.log" ||
        { cat "$work/par-bad.log" >&2; return 1; }
    grep -q 'broken.stx:3:9: error' "$work/par-bad.err" || { cat "$work/par-bad.err" >&2; return 1; }
}
check "GNU parallel: 5 shards with --joblog, every job exit 0, 36 tiles" parallel_render &&
    check "resume: a deleted tile is the only unit rendered again" parallel_resume_tile &&
    check "soltex stitch of the parallel shards = reference" parallel_stitch &&
    check "resume: frames --missing names two deleted frames; rendered again = reference, the others untouched" \
        parallel_resume_frames &&
    check "resume: no tile rendered again for a frame already on disk" parallel_resume_tiles_of_frames
check "GNU parallel: failing scene: non-zero exit, every job exit 2 in the joblog, located error" parallel_bad

openjd_bad() {
    local code=0
    openjd_run "$render_template" "$work/openjd-bad.log" -p "Scene=$bad_scene" \
        -p "OutputDir=$work/openjd-bad" -p Frames=1-2 -p "Soltex=$soltex" || code=$?
    [ "$code" -ne 0 ] || { echo "openjd run exited 0" >&2; return 1; }
    grep -q 'exited with code: 2 ' "$work/openjd-bad.log" &&
        grep -q 'broken.stx:3:9: error' "$work/openjd-bad.log" || { show_log "$work/openjd-bad.log" 30; return 1; }
}
check "openjd run: failing scene: non-zero exit, the task's soltex exit 2" openjd_bad

finish
