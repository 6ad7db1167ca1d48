#!/bin/bash
# The instructions of each band of one 1-thread render (callgrind: a dump before and after
# each `Ctx::band`), in claim order, beside the band's binned surfaces, bin entries and
# fragments, and the serial instructions of `render` (before the first band: the inclusive
# count of `render` in the first dump; between bands; after the last).
#
# usage: benches/scaling/band_costs.sh OUTDIR SCENE.stx [schedule example options: --size WxH --aa N ...]
# prints: "serial_pre N between N finish N", then one line per band:
#         "band surfaces entries fragments instructions"
# then feed the file to benches/scaling/simulate.py.
# Build first: cargo build --release -p soltex-raster --example schedule
set -e
out=$1; shift
here=$(cd "$(dirname "$0")/../.." && pwd)
mkdir -p "$out"; rm -f "$out"/cg.*
valgrind --tool=callgrind --dump-before='soltex_raster::Ctx::band' --dump-after='soltex_raster::Ctx::band' \
  --dump-after='soltex_raster::render' --callgrind-out-file="$out/cg.%p" \
  "$here/target/release/examples/schedule" "$@" --frames 1 --threads 1 --bands > "$out/stdout.txt" 2> "$out/stderr.txt"
first=$(ls "$out"/cg.*.1)
pre=$(callgrind_annotate --inclusive=yes "$first" 2>/dev/null | grep -m1 "lib.rs:soltex_raster::render " | awk '{gsub(",","",$1); print $1}')
python3 - "$out" "$pre" <<'PY'
import sys, glob, re
d, pre = sys.argv[1], int(sys.argv[2])
fs = sorted(glob.glob(d + '/cg.*.*'), key=lambda f: int(f.rsplit('.', 1)[1]))
seq = []
for f in fs:
    t = open(f).read()
    seq.append((re.search(r'Trigger: (\S+)', t).group(1), int(re.search(r'^totals: (\d+)', t, re.M).group(1))))
bands, between, finish = [], 0, 0
for i, (trig, tot) in enumerate(seq):
    if i == 0:
        continue
    if 'after=soltex_raster::Ctx::band' in trig:
        bands.append(tot)
    elif 'before=soltex_raster::Ctx::band' in trig:
        between += tot
    elif 'after=soltex_raster::render' in trig:
        finish = tot
        break
rows = [l.split() for l in open(d + '/stdout.txt') if re.match(r'^\d+ \d+ \d+-\d+ ', l)]
print('serial_pre', pre, 'between', between, 'finish', finish)
for r, c in zip(rows, bands):
    print(r[1], r[3], r[4], r[5], c)
PY
