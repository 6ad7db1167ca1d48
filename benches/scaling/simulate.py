#!/usr/bin/env python3
"""2-worker speed-up bounds from per-band instruction counts (band_costs.sh's output).

For each claim order (by binned surfaces: the render's; by bin entries: before session 8;
band index; by the measured cost, LPT; by fragments) the makespan of two workers that each
take the next band as soon as they are free, and the bound (serial + sum) / (serial +
makespan), with `render`'s serial instructions all serial; last, the render's order with the
set-up's projection split in two chunks, as it is at 2 threads (half of `serial_pre`).
usage: simulate.py COSTS.txt...
"""
import sys


def makespan(costs, workers=2):
    free = [0] * workers
    for c in costs:
        i = min(range(workers), key=lambda k: (free[k], k))
        free[i] += c
    return max(free)


def analyse(path):
    lines = [l for l in open(path).read().split('\n') if l.strip()]
    h = lines[0].split()
    pre, between, finish = int(h[1]), int(h[3]), int(h[5])
    rows = [list(map(int, l.split())) for l in lines[1:]]
    cost = {r[0]: r[4] for r in rows}
    key = {'surfaces': {r[0]: r[1] for r in rows}, 'entries': {r[0]: r[2] for r in rows},
           'fragments': {r[0]: r[3] for r in rows}, 'cost': cost}
    bands = sorted(cost)
    total = sum(cost.values())
    serial = pre + between + finish
    out = []
    for name in ['surfaces', 'entries', 'index', 'cost', 'fragments']:
        order = bands if name == 'index' else sorted(bands, key=lambda b: (-key[name][b], b))
        out.append(f"{name} {(serial + total) / (serial + makespan([cost[b] for b in order])):.3f}")
    run = sorted(bands, key=lambda b: (-key['surfaces'][b], b))
    split = (serial + total) / (pre / 2 + between + finish + makespan([cost[b] for b in run]))
    print(f"{path}: {len(bands)} bands, bands {total / 1e6:.1f} M, largest {max(cost.values()) / 1e6:.2f} M, "
          f"serial {serial / 1e6:.2f} M ({100 * serial / (total + serial):.1f} %): "
          f"Amdahl {(serial + total) / (serial + total / 2):.3f}; by order: " + ', '.join(out)
          + f"; the render's order, set-up split in two: {split:.3f}")


for p in sys.argv[1:]:
    analyse(p)
