"""Tests of benches/compare.py's parsing and arithmetic (no build, no benchmark run).

Run by .ci/run: `python3 -m unittest discover -s benches -p 'test_*.py'` (well under a second).
"""

import json
import sys
import tempfile
import unittest
from pathlib import Path

sys.dont_write_bytecode = True  # no __pycache__ in benches/
sys.path.insert(0, str(Path(__file__).resolve().parent))
import compare  # noqa: E402

# A criterion 0.8 estimates.json as written for a bench of this repository (texfn's
# orange_bump/c_compiled_baseline), with the median changed per fixture below.
ESTIMATES = {
    "mean": {"confidence_interval": {"confidence_level": 0.95, "lower_bound": 6946.89,
             "upper_bound": 7522.21}, "point_estimate": 7215.58, "standard_error": 147.61},
    "median": {"confidence_interval": {"confidence_level": 0.95, "lower_bound": 6839.59,
               "upper_bound": 7118.48}, "point_estimate": 7016.713130446624,
               "standard_error": 108.92},
    "median_abs_dev": {"confidence_interval": {"confidence_level": 0.95, "lower_bound": 133.8,
                       "upper_bound": 816.8}, "point_estimate": 371.19, "standard_error": 193.6},
    "slope": {"confidence_interval": {"confidence_level": 0.95, "lower_bound": 7069.42,
              "upper_bound": 7734.87}, "point_estimate": 7380.34, "standard_error": 171.04},
    "std_dev": {"confidence_interval": {"confidence_level": 0.95, "lower_bound": 394.8,
                "upper_bound": 859.09}, "point_estimate": 677.74, "standard_error": 119.45},
}


def write_bench(home, full_id, folder, median, baseline_median=None):
    """One benchmark's folder as criterion leaves it: new/ and (optionally) base/."""
    for sub, value in (("new", median), ("base", baseline_median)):
        if value is None:
            continue
        d = Path(home) / folder / sub
        d.mkdir(parents=True)
        (d / "benchmark.json").write_text(json.dumps({
            "group_id": full_id, "function_id": None, "value_str": None, "throughput": None,
            "full_id": full_id, "directory_name": folder, "title": full_id}))
        est = json.loads(json.dumps(ESTIMATES))
        est["median"]["point_estimate"] = value
        (d / "estimates.json").write_text(json.dumps(est))
        # Three samples of 2, 4 and 6 iterations; the second is the fastest per iteration.
        (d / "sample.json").write_text(json.dumps({
            "sampling_mode": "Linear", "iters": [2.0, 4.0, 6.0],
            "times": [2 * value * 1.1, 4 * value * 0.9, 6 * value]}))


class ReadMedians(unittest.TestCase):
    def test_reads_new_and_takes_the_id_from_benchmark_json(self):
        with tempfile.TemporaryDirectory() as home:
            write_bench(home, "anchor-orange/767x575/aa1/plain/t2",
                        "anchor-orange_767x575_aa1_plain_t2", 12.5e6, baseline_median=99e6)
            write_bench(home, "sphere4M/1280x1024/aa4/t2", "sphere4M_1280x1024_aa4_t2", 2.5e9)
            (Path(home) / "report").mkdir()  # criterion's HTML folder: no benchmark.json
            got = compare.read_stats(home)
        self.assertEqual(sorted(got), ["anchor-orange/767x575/aa1/plain/t2",
                                       "sphere4M/1280x1024/aa4/t2"])
        self.assertEqual(got["anchor-orange/767x575/aa1/plain/t2"]["median"], 12.5e6)
        self.assertAlmostEqual(got["anchor-orange/767x575/aa1/plain/t2"]["min"], 12.5e6 * 0.9)
        self.assertEqual(got["sphere4M/1280x1024/aa4/t2"]["median"], 2.5e9)

    def test_real_estimates_median(self):
        with tempfile.TemporaryDirectory() as home:
            write_bench(home, "orange_bump/c_compiled_baseline",
                        "orange_bump/c_compiled_baseline", 7016.713130446624)
            (Path(home) / "orange_bump/c_compiled_baseline/new/sample.json").unlink()
            got = compare.read_stats(home)
        self.assertEqual(got, {"orange_bump/c_compiled_baseline": {
            "median": 7016.713130446624, "min": None}})

    def test_empty_home_reads_nothing(self):
        with tempfile.TemporaryDirectory() as home:
            self.assertEqual(compare.read_stats(home), {})


class CargoMessages(unittest.TestCase):
    def test_picks_the_bench_executables(self):
        lines = [
            json.dumps({"reason": "compiler-artifact", "target": {"kind": ["lib"],
                        "name": "soltex_raster"}, "executable": None}),
            json.dumps({"reason": "compiler-artifact", "target": {"kind": ["bench"],
                        "name": "frame"}, "executable": "/t/release/deps/frame-1a2b"}),
            json.dumps({"reason": "compiler-artifact", "target": {"kind": ["bench"],
                        "name": "dense"}, "executable": "/t/release/deps/dense-3c4d"}),
            json.dumps({"reason": "build-finished", "success": True}),
            "   Compiling soltex-benches v0.1.0",
        ]
        self.assertEqual(compare.bench_executables(lines, ["frame"]),
                         {"frame": "/t/release/deps/frame-1a2b"})
        with self.assertRaises(compare.Failure):
            compare.bench_executables(lines, ["frame", "texfn"])


def st(median, fastest=None):
    return {"median": median, "min": fastest}


class Summary(unittest.TestCase):
    def test_ratios_per_round_and_their_median(self):
        rounds = [
            {"old": {"a/1280": st(100.0), "a/767": st(10.0)},
             "new": {"a/1280": st(90.0), "a/767": st(11.0)}},
            {"old": {"a/1280": st(120.0), "a/767": st(10.0)},
             "new": {"a/1280": st(96.0), "a/767": st(9.0)}},
            {"old": {"a/1280": st(80.0), "a/767": st(12.0)}, "new": {"a/1280": st(76.0)}},
        ]
        rows = compare.summarise(rounds)
        self.assertEqual([r["id"] for r in rows], ["a/767", "a/1280"])  # natural order
        a767, a1280 = rows
        self.assertEqual(a1280["old"], 100.0)
        self.assertEqual(a1280["new"], 90.0)
        self.assertEqual(a1280["ratios"], [0.9, 0.8, 0.95])
        self.assertEqual(a1280["ratio"], 0.9)
        # A row missing from one side in a round counts in no ratio of that round.
        self.assertEqual(a767["ratios"], [1.1, 0.9, None])
        self.assertAlmostEqual(a767["ratio"], 1.0)
        self.assertEqual(a767["old"], 10.0)
        self.assertEqual(a767["new"], 10.0)
        # Without sample.json there is no fastest sample: no ratio, not a zero.
        self.assertEqual(compare.summarise(rounds, "min")[0]["ratio"], None)

    def test_markdown_table(self):
        rows = compare.summarise([{"old": {"x/aa1": st(2.5e6)}, "new": {"x/aa1": st(2.0e6)}}])
        text = compare.markdown(rows, "a875e92", "main")
        self.assertEqual(text.splitlines()[2], "| x/aa1 | 2.5 ms | 2 ms | 0.800 | **0.800** |")

    def test_report_of_a_result_json(self):
        result = {
            "command": "python3 benches/compare.py a875e92 main", "started": "2026-12-20 22:00",
            "ended": "2026-12-20 22:07", "old": "a875e92", "new": "main = 1234567",
            "rounds": [
                {"old": {"x": st(4e6, 3e6)}, "new": {"x": st(3e6, 3e6)},
                 "wall": {"old": 60.0, "new": 60.0}, "cpu": {"old": 90.0, "new": 90.0},
                 "load": {"old": 1.25, "new": 1.5}},
                {"old": {"x": st(5e6, 4e6)}, "new": {"x": st(4e6, 2e6)},
                 "wall": {"old": 60.0, "new": 60.0}, "cpu": {"old": 90.0, "new": 90.0},
                 "load": {"old": 1.0, "new": 2.0}},
            ],
        }
        text = compare.report(result)
        self.assertIn("2 round(s) (alternate order), 2026-12-20 22:00–2026-12-20 22:07 UTC, 4.0 min of runs "
                      "(6.0 min of CPU)", text)
        self.assertIn("r1 1.2 / 1.5; r2 1.0 / 2.0", text)
        self.assertIn("| x | 4.5 ms | 3.5 ms | 0.750, 0.800 | **0.775** |", text)
        self.assertIn("| what | fastest old (a875e92) | fastest new (main = 1234567) |", text)
        self.assertIn("| x | 3.5 ms | 2.5 ms | 1.000, 0.500 | **0.750** |", text)

    def test_report_reads_the_runs_folders_again(self):
        with tempfile.TemporaryDirectory() as rundir:
            rundir = Path(rundir)
            for side, median in (("old", 20e6), ("new", 15e6)):
                write_bench(rundir / f"{side}-r1" / "frame", "a/767x575/aa1/plain/t2",
                            "a_767x575_aa1_plain_t2", median)
            result = {"command": "c", "started": "s", "ended": "e", "old": "o", "new": "n",
                      "rounds": [{"old": {}, "new": {}, "wall": {"old": 1, "new": 1},
                                  "load": {"old": 1, "new": 1}}]}
            text = compare.report(result, rundir)
        self.assertIn("| a/767x575/aa1/plain/t2 | 20 ms | 15 ms | 0.750 | **0.750** |", text)
        self.assertIn("| a/767x575/aa1/plain/t2 | 18 ms | 13.5 ms | 0.750 | **0.750** |", text)
        self.assertNotIn("min of CPU", text)

    def test_abba_order(self):
        self.assertEqual([compare.order(r, "abba") for r in (1, 2, 3)],
                         [("old", "new"), ("new", "old"), ("old", "new")])
        self.assertEqual([compare.order(r, "alternate") for r in (1, 2)],
                         [("old", "new"), ("old", "new")])

    def test_times(self):
        self.assertEqual(compare.fmt_time(12_345_678.0), "12.3 ms")
        self.assertEqual(compare.fmt_time(2.41e9), "2.41 s")
        self.assertEqual(compare.fmt_time(143_400_000.0), "143 ms")
        self.assertEqual(compare.fmt_time(7016.7), "7.02 µs")
        self.assertEqual(compare.fmt_time(None), "—")


if __name__ == "__main__":
    unittest.main()
