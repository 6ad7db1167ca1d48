#!/usr/bin/env python3
"""Criterion before/after, interleaved: two revisions' bench executables run alternately.

On a shared or noisy machine criterion medians move by 20 % between runs, so a median of
"before" measured on Monday against "after" measured on Tuesday says little. This script
builds the criterion bench executables of two git revisions (or takes two already-built
ones), runs them alternately on a criterion filter (by default old, new, new, old, old,
new, ... for N rounds: a load that rises or falls during the whole run then favours
neither side; `--order alternate` for old, new, old, new),
each run with its own CRITERION_HOME so that nothing is compared with or overwritten by
another run, reads every run's medians from criterion's `new/estimates.json` files and prints
a markdown table: median old, median new, new/old per round, the median of those ratios.

Usage (from anywhere in the repository):

    python3 benches/compare.py a875e92 main                # issue 15's rows, 3 rounds
    python3 benches/compare.py OLD NEW --rounds 5 --filter '^anchor-orange/767x575/'
    python3 benches/compare.py OLD NEW --bench dense --filter 'sphere1M/.*/t2'
    python3 benches/compare.py --report target/bench-compare/runs/<stamp>   # print again

OLD and NEW are git revisions, or paths to bench executables (`--bench` is then taken from
the file name, `frame-1a2b...` -> `frame`), or directories holding executables named after
their bench (the `bin/<commit>/` folders this script fills).

Layout under --work (default: <repository>/target/bench-compare):
  src/<commit>/    the revision's tree (`git archive`), kept: the executables read scenes
                   and shaders through the CARGO_MANIFEST_DIR compiled into them
  target/          one cargo target directory shared by every revision (dependencies are
                   built once; the workspace crates are rebuilt per revision, see build())
  bin/<commit>/    the revision's bench executables, copied out of target/ after its build
  runs/<stamp>/    one CRITERION_HOME per run (<side>-r<round>/<bench>/), the runs' output
                   (*.log), result.json and result.md

Builds and runs are started under `nice -n 10` (--nice), so other jobs keep the machine.
"""

import argparse
import json
import os
import re
import resource
import shlex
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

# Issue 15's "Done when" rows of benches/frame.rs: the llvmpipe anchor's orange, plain and
# textured (direct), at antialiasing 1/2/4 and both sizes, and the 4M-triangle frame.
ISSUE15_FILTER = r"^(anchor-orange/.*|sphere4M/1280x1024/aa4/t2)$"


class Failure(Exception):
    """An error that ends the script with a message and exit status 1 (no traceback)."""


def run_checked(cmd, **kw):
    """Runs `cmd`, returning its stdout; raises Failure with its stderr's tail if it fails."""
    proc = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if proc.returncode != 0:
        tail = "\n".join(proc.stderr.strip().splitlines()[-20:])
        raise Failure(f"`{' '.join(map(str, cmd))}` failed ({proc.returncode}):\n{tail}")
    return proc.stdout


# ---------------------------------------------------------------------------------------------
# Reading criterion's output


def read_stats(criterion_home):
    """{full id: {"median": ns, "min": ns}} of every benchmark under one CRITERION_HOME.

    Criterion writes `<dir>/new/benchmark.json` (the id, `full_id`), `<dir>/new/
    estimates.json` (`median.point_estimate`: the median time per iteration, ns) and `<dir>/
    new/sample.json` (each sample's `iters` and total `times`, ns) for each benchmark of the
    run, and copies `new/` to the baseline's folder (`base/` or `--save-baseline`'s name);
    only `new/` is read. The folder names are the ids made file-name-safe (`/` -> `_`), so
    the id comes from benchmark.json, not from the path. "min" is the fastest sample's time
    per iteration (None without sample.json): on a loaded machine the lower envelope moves
    less than the median.
    """
    stats = {}
    for bench_json in sorted(Path(criterion_home).rglob("benchmark.json")):
        new = bench_json.parent
        if new.name != "new":
            continue
        full_id = json.loads(bench_json.read_text())["full_id"]
        estimates = json.loads((new / "estimates.json").read_text())
        fastest = None
        if (new / "sample.json").is_file():
            sample = json.loads((new / "sample.json").read_text())
            fastest = min(t / n for t, n in zip(sample["times"], sample["iters"]))
        if full_id in stats:
            raise Failure(f"two benchmarks named {full_id!r} under {criterion_home}")
        stats[full_id] = {"median": float(estimates["median"]["point_estimate"]), "min": fastest}
    return stats


def collect(home, benches):
    """read_stats of one run's benches (home/<bench>/), ids prefixed when there are several."""
    stats = {}
    for bench in benches:
        found = read_stats(home / bench)
        stats.update({f"{bench}: {k}" if len(benches) > 1 else k: v for k, v in found.items()})
    return stats


def bench_executables(cargo_json_lines, benches):
    """{bench name: executable path} from `cargo bench --no-run --message-format=json`."""
    found = {}
    for line in cargo_json_lines:
        line = line.strip()
        if not line.startswith("{"):
            continue
        msg = json.loads(line)
        if msg.get("reason") != "compiler-artifact" or not msg.get("executable"):
            continue
        target = msg.get("target", {})
        if "bench" in target.get("kind", []) and target.get("name") in benches:
            found[target["name"]] = msg["executable"]
    missing = [b for b in benches if b not in found]
    if missing:
        raise Failure(f"cargo built no bench executable named {', '.join(missing)}")
    return found


# ---------------------------------------------------------------------------------------------
# The table


def fmt_time(ns):
    """A criterion time in ns as the benches/README.md tables write them (3 digits or so)."""
    if ns is None:
        return "—"
    for unit, scale in (("s", 1e9), ("ms", 1e6), ("µs", 1e3)):
        if ns >= scale:
            value = ns / scale
            return f"{value:.3g} {unit}" if value < 100 else f"{value:.0f} {unit}"
    return f"{ns:.3g} ns"


def summarise(rounds, stat="median"):
    """Rows of the comparison from the per-round statistics.

    `rounds` is a list, one entry per round, of {"old": {id: stats}, "new": {id: stats}}
    (stats as read_stats gives them); `stat` is "median" or "min". Returns a list of dicts
    (id, old, new, ratios, ratio): `old`/`new` are the medians over the rounds of each side's
    `stat`, `ratios` new/old of each round (None where one side has no such row in that
    round), `ratio` the median of the rounds' ratios.
    """
    ids = sorted({i for r in rounds for side in ("old", "new") for i in r[side]}, key=natural)
    rows = []
    for full_id in ids:
        olds = [(r["old"].get(full_id) or {}).get(stat) for r in rounds]
        news = [(r["new"].get(full_id) or {}).get(stat) for r in rounds]
        ratios = [n / o if (o and n is not None) else None for o, n in zip(olds, news)]
        known = [x for x in ratios if x is not None]
        rows.append(
            {
                "id": full_id,
                "old": median_or_none(olds),
                "new": median_or_none(news),
                "ratios": ratios,
                "ratio": statistics.median(known) if known else None,
            }
        )
    return rows


def natural(full_id):
    """Sort key putting `767x575` before `1280x1024` and `aa2` before `aa16`."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", full_id)]


def median_or_none(values):
    known = [v for v in values if v is not None]
    return statistics.median(known) if known else None


def markdown(rows, old_label, new_label, stat="median"):
    what = {"median": "median", "min": "fastest"}[stat]
    lines = [
        f"| what | {what} old ({old_label}) | {what} new ({new_label}) "
        "| new/old per round | median of ratios |",
        "|---|---|---|---|---|",
    ]
    for row in rows:
        per_round = ", ".join("—" if x is None else f"{x:.3f}" for x in row["ratios"])
        ratio = "—" if row["ratio"] is None else f"**{row['ratio']:.3f}**"
        lines.append(
            f"| {row['id']} | {fmt_time(row['old'])} | {fmt_time(row['new'])} "
            f"| {per_round} | {ratio} |"
        )
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# Building


def repo_root():
    here = Path(__file__).resolve().parent
    return Path(run_checked(["git", "-C", str(here), "rev-parse", "--show-toplevel"]).strip())


def resolve(repo, spec, benches):
    """(label, {bench: executable}, cwd, commit or None) for one side, without building."""
    path = Path(spec)
    if path.is_file():
        name = path.name.split("-")[0]
        return str(path), {name: path.resolve()}, Path.cwd(), None
    if path.is_dir():
        exes = {b: (path / b).resolve() for b in benches}
        missing = [b for b, e in exes.items() if not e.is_file()]
        if missing:
            raise Failure(f"{path} holds no executable named {', '.join(missing)}")
        src = path / "source.txt"
        cwd = Path(src.read_text().strip()) / "benches" if src.is_file() else Path.cwd()
        return str(path), exes, cwd, None
    try:
        commit = run_checked(
            ["git", "-C", str(repo), "rev-parse", "--verify", "--quiet", spec + "^{commit}"]
        ).strip()
    except Failure:
        raise Failure(f"{spec!r} is neither a file, a folder nor a git revision") from None
    return spec, None, None, commit


def build(repo, work, commit, benches, nice):
    """The revision's bench executables, built once and kept in work/bin/<commit>/.

    Every revision is built from its own tree (work/src/<commit>) into one shared target
    directory: the registry dependencies are compiled once for all. The workspace crates of
    two revisions get the same artifact names there (cargo hashes a path dependency by its
    path relative to the workspace root), so the tree is extracted afresh before each build
    (`tar -m`: every file dated now, newer than any artifact, so cargo rebuilds the workspace
    crates instead of taking the other revision's), and the executables are copied out
    before the next build overwrites them.
    """
    bindir = work / "bin" / commit
    src = work / "src" / commit
    if all((bindir / b).is_file() for b in benches) and (src / "Cargo.toml").is_file():
        print(f"{commit[:10]}: using {bindir}", file=sys.stderr)
        return {b: bindir / b for b in benches}, src / "benches"
    if src.exists():
        shutil.rmtree(src)
    src.mkdir(parents=True)
    archive = subprocess.Popen(
        ["git", "-C", str(repo), "archive", "--format=tar", commit], stdout=subprocess.PIPE
    )
    run_checked(["tar", "-x", "-m", "-C", str(src)], stdin=archive.stdout)
    if archive.wait() != 0:
        raise Failure(f"git archive {commit} failed")
    cmd = ["nice", "-n", str(nice), "cargo", "bench", "--locked", "--no-run"]
    cmd += ["--message-format=json-render-diagnostics"]
    for b in benches:
        cmd += ["--bench", b]
    env = dict(os.environ, CARGO_TARGET_DIR=str(work / "target"))
    print(f"{commit[:10]}: building {', '.join(benches)} in {src}", file=sys.stderr)
    t0 = time.monotonic()
    proc = subprocess.run(cmd, cwd=src, env=env, stdout=subprocess.PIPE, text=True)
    if proc.returncode != 0:
        raise Failure(f"cargo bench --no-run failed at {commit} (messages above)")
    exes = bench_executables(proc.stdout.splitlines(), benches)
    bindir.mkdir(parents=True, exist_ok=True)
    for b, exe in exes.items():
        shutil.copy2(exe, bindir / b)
    (bindir / "source.txt").write_text(f"{src}\n")
    print(f"{commit[:10]}: built in {time.monotonic() - t0:.0f} s", file=sys.stderr)
    return {b: bindir / b for b in benches}, src / "benches"


# ---------------------------------------------------------------------------------------------
# Running


def criterion_args(args):
    out = ["--bench", "--noplot"]
    out += ["--warm-up-time", str(args.warm_up_time)]
    out += ["--measurement-time", str(args.measurement_time)]
    out += ["--sample-size", str(args.sample_size)]
    out += ["--nresamples", str(args.nresamples)]
    return out + [args.filter]


def run_side(side, exes, cwd, rundir, rnd, args):
    """One run of one side's executables: ({id: ns}, wall s, CPU s, load at its start)."""
    home = rundir / f"{side}-r{rnd}"
    load = os.getloadavg()[0]
    t0 = time.monotonic()
    cpu0 = children_cpu()
    for bench, exe in exes.items():
        log = home.with_name(f"{home.name}-{bench}.log")
        cmd = ["nice", "-n", str(args.nice), str(exe)] + criterion_args(args)
        env = dict(os.environ, CRITERION_HOME=str(home / bench))
        with open(log, "w") as out:
            code = subprocess.call(cmd, cwd=cwd, env=env, stdout=out, stderr=subprocess.STDOUT)
        if code != 0:
            tail = "\n".join(log.read_text().strip().splitlines()[-20:])
            raise Failure(f"{side} round {rnd}: {exe} exited with {code} ({log}):\n{tail}")
        if not read_stats(home / bench):
            raise Failure(f"{side} round {rnd}: {exe} ran no benchmark matching {args.filter!r}")
    medians = collect(home, list(exes))
    wall = time.monotonic() - t0
    cpu = children_cpu() - cpu0
    print(f"round {rnd} {side}: {len(medians)} rows, {wall:.0f} s wall, {cpu:.0f} s CPU, "
          f"load {load:.1f}", file=sys.stderr)
    return medians, wall, cpu, load


def children_cpu():
    """User + system CPU seconds of the finished child processes (the bench runs)."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def order(rnd, how):
    if how == "abba" and rnd % 2 == 0:
        return ("new", "old")
    return ("old", "new")


def report(result, rundir=None):
    """The markdown of a run: a line on how it ran, the medians' table, the fastest samples'.

    With `rundir`, each run's statistics are read again from its CRITERION_HOME there.
    """
    if rundir is not None:
        benches = result.get("benches", ["frame"])
        for k, r in enumerate(result["rounds"], 1):
            for side in ("old", "new"):
                if (rundir / f"{side}-r{k}").is_dir():
                    r[side] = collect(rundir / f"{side}-r{k}", benches)
    loads = "; ".join(
        f"r{i + 1} " + " / ".join(f"{r['load'][s]:.1f}" for s in ("old", "new"))
        for i, r in enumerate(result["rounds"])
    )
    walls = sum(r["wall"][s] for r in result["rounds"] for s in ("old", "new"))
    cpu = ""
    if all("cpu" in r for r in result["rounds"]):
        cpus = sum(r["cpu"][s] for r in result["rounds"] for s in ("old", "new"))
        cpu = f" ({cpus / 60:.1f} min of CPU)"
    head = (
        f"`{result['command']}` — {len(result['rounds'])} round(s) "
        f"({result.get('order', 'alternate')} order), "
        f"{result['started']}–{result['ended']} UTC, {walls / 60:.1f} min of runs{cpu}; "
        f"load average (1 min) at each run's start, old / new: {loads}. Criterion "
        f"medians per iteration; the ratios pair each round's old and new run."
    )
    text = head + "\n\n" + markdown(summarise(result["rounds"]), result["old"], result["new"])
    fastest = summarise(result["rounds"], "min")
    if any(row["ratio"] is not None for row in fastest):
        text += (
            "\n\nThe same runs' fastest samples (criterion's sample.json, the least time per "
            "iteration of a run's samples):\n\n"
            + markdown(fastest, result["old"], result["new"], "min")
        )
    return text + "\n"


def utc():
    return time.strftime("%Y-%m-%d %H:%M", time.gmtime())


def main(argv):
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        epilog="Layout, OLD/NEW forms and examples: the docstring at the top of this file.",
    )
    p.add_argument("old", nargs="?", help="git revision, bench executable or folder of them")
    p.add_argument("new", nargs="?", help="the same for the new side")
    p.add_argument("--bench", action="append", help="bench target (repeatable; default frame)")
    p.add_argument("--filter", default=ISSUE15_FILTER,
                   help="criterion's regex on the ids (default: issue 15's rows of frame.rs)")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--order", choices=["abba", "alternate"], default="abba",
                   help="abba (default): new first in even rounds; alternate: old first always")
    p.add_argument("--warm-up-time", type=float, default=0.3, help="s (criterion option)")
    p.add_argument("--measurement-time", type=float, default=1.0, help="s (criterion option)")
    p.add_argument("--sample-size", type=int, default=10, help="criterion's, at least 10")
    p.add_argument("--nresamples", type=int, default=10000,
                   help="criterion's bootstrap resamples (the median itself does not use them)")
    p.add_argument("--nice", type=int, default=10)
    p.add_argument("--work", type=Path, help="default <repository>/target/bench-compare")
    p.add_argument("--build-only", action="store_true")
    p.add_argument("--report", type=Path, metavar="RUNDIR",
                   help="print the table of an earlier run (its result.json) and stop")
    args = p.parse_args(argv)

    if args.report:
        result = json.loads((args.report / "result.json").read_text())
        print(report(result, args.report), end="")
        return 0
    if not args.old or not args.new:
        p.error("OLD and NEW are needed (or --report RUNDIR)")
    if args.sample_size < 10:
        p.error("criterion needs --sample-size of at least 10")
    if args.rounds < 1:
        p.error("--rounds must be at least 1")
    benches = args.bench or ["frame"]
    repo = repo_root()
    work = (args.work or repo / "target" / "bench-compare").resolve()

    sides = {}
    for side, spec in (("old", args.old), ("new", args.new)):
        label, exes, cwd, commit = resolve(repo, spec, benches)
        if commit:
            exes, cwd = build(repo, work, commit, benches, args.nice)
            label = f"{spec} = {commit[:7]}" if not commit.startswith(spec) else commit[:7]
        sides[side] = (label, exes, cwd)
    benches = list(sides["old"][1])
    if sorted(benches) != sorted(sides["new"][1]):
        raise Failure(f"old has benches {benches}, new {list(sides['new'][1])}")
    if args.build_only:
        for side, (label, exes, _) in sides.items():
            print(f"{side} ({label}): " + ", ".join(str(e) for e in exes.values()))
        return 0

    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    rundir = work / "runs" / stamp
    rundir.mkdir(parents=True)
    command = "python3 benches/compare.py " + shlex.join(argv)
    result = {"command": command, "started": utc(), "old": sides["old"][0],
              "new": sides["new"][0], "benches": benches, "order": args.order, "rounds": []}
    print(f"runs in {rundir}", file=sys.stderr)
    for rnd in range(1, args.rounds + 1):
        entry = {"old": {}, "new": {}, "wall": {}, "cpu": {}, "load": {}}
        for side in order(rnd, args.order):
            _, exes, cwd = sides[side]
            medians, wall, cpu, load = run_side(side, exes, cwd, rundir, rnd, args)
            entry[side] = medians
            entry["wall"][side], entry["cpu"][side], entry["load"][side] = wall, cpu, load
        result["rounds"].append(entry)
        result["ended"] = utc()
        (rundir / "result.json").write_text(json.dumps(result, indent=1) + "\n")
    text = report(result)
    (rundir / "result.md").write_text(text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except Failure as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(1)
