//! What a render's schedule was, for the 2-thread scaling analysis (issue 15): per band its
//! worker, thread CPU time, wall interval and the deterministic measures of its work (rows,
//! binned surfaces, bin entries, fragments); the serial stages of `render` (memory check and
//! view, texture tables, set-up, frame buffer and claim order, the end) in the caller's CPU
//! time and wall time; and the speed-up bound of the schedule actually run,
//! `(serial + Σ bands) / (serial + busiest worker)`, with the same bound simulated for other
//! claim orders and worker counts from the recorded per-band costs ([`simulate`]).
//! Recording is on only when [`crate::RenderOptions::schedule`] is given; knows nothing about
//! how a band is drawn, and changes no pixel.
//!
//! Thread CPU time (`CLOCK_THREAD_CPUTIME_ID`) does not count the time a thread waits for a
//! core, so on a loaded machine the per-band costs, and the bounds made of them, are those of
//! the work itself; wall times (the idle time of a worker, its start) are the machine's.

use std::fmt::Write as _;
use std::sync::Mutex;

/// One band as it was drawn.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BandRecord {
    pub band: usize,
    /// Its position in the claim order.
    pub claim: usize,
    /// The worker that drew it (0, 1, … in the order the workers started).
    pub worker: usize,
    /// Its rows `[y0, y1)`.
    pub rows: (u32, u32),
    /// Surfaces binned in it (`Setup::band_surfaces`, a group counted whole): the claim key.
    pub surfaces: usize,
    /// Its bin's entries (groups and single surfaces): the claim key before session 8.
    pub entries: usize,
    /// Fragments made, summed over its tiles.
    pub fragments: u64,
    /// The worker thread's CPU time spent on it.
    pub cpu_ns: u64,
    /// Wall interval, from the start of the parallel loop.
    pub start_ns: u64,
    pub end_ns: u64,
}

/// The serial stages of `render`, each as (caller's thread CPU ns, wall ns).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Serial {
    /// Memory check, view, region.
    pub admit: (u64, u64),
    /// `tables::prepare` (its z-slices run on the pool: the caller's share only in CPU).
    pub tables: (u64, u64),
    /// `setup::build` (its projection chunks run on the pool: the caller's share in CPU).
    pub setup: (u64, u64),
    /// The frame buffer, its band chunks and the claim order.
    pub frame: (u64, u64),
    /// The parallel loop, wall only (the CPU is in the bands).
    pub bands_wall: u64,
    /// After the loop to the return.
    pub finish: (u64, u64),
}

impl Serial {
    /// CPU time of every serial stage (the caller's).
    pub fn cpu_ns(&self) -> u64 {
        self.admit.0 + self.tables.0 + self.setup.0 + self.frame.0 + self.finish.0
    }
}

/// A render's schedule (see the module doc); give it in [`crate::RenderOptions::schedule`].
/// It holds the last render's: each render clears it first.
#[derive(Debug, Default)]
pub struct Schedule {
    pub(crate) log: Mutex<Log>,
}

#[derive(Debug, Default, Clone)]
pub(crate) struct Log {
    pub(crate) workers: usize,
    pub(crate) bands: Vec<BandRecord>,
    pub(crate) serial: Serial,
}

impl Schedule {
    /// The bands in the order they were claimed.
    pub fn bands(&self) -> Vec<BandRecord> {
        let mut b = self.lock().bands.clone();
        b.sort_by_key(|r| r.claim);
        b
    }

    pub fn serial(&self) -> Serial {
        self.lock().serial
    }

    /// Workers that drew at least one band.
    pub fn workers(&self) -> usize {
        self.lock().workers
    }

    pub(crate) fn lock(&self) -> std::sync::MutexGuard<'_, Log> {
        self.log.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Per worker: (bands, busy CPU ns, busy wall ns, first start ns, last end ns).
    pub fn per_worker(&self) -> Vec<(usize, u64, u64, u64, u64)> {
        let log = self.lock();
        let mut w = vec![(0, 0, 0, u64::MAX, 0); log.workers];
        for r in &log.bands {
            let s = &mut w[r.worker];
            s.0 += 1;
            s.1 += r.cpu_ns;
            s.2 += r.end_ns.saturating_sub(r.start_ns);
            s.3 = s.3.min(r.start_ns);
            s.4 = s.4.max(r.end_ns);
        }
        w
    }

    /// `(serial + Σ band CPU) / (serial + the busiest worker's band CPU)`: the speed-up of the
    /// schedule actually run, if a band cost on one worker what it cost here.
    pub fn bound(&self) -> f64 {
        let serial = self.serial().cpu_ns() as f64;
        let w = self.per_worker();
        let sum: u64 = w.iter().map(|w| w.1).sum();
        let max = w.iter().map(|w| w.1).max().unwrap_or(0);
        (serial + sum as f64) / (serial + max as f64).max(1.0)
    }

    /// One line: bands, workers, the bands' and the serial stages' CPU, the busiest worker's
    /// and the bound of the schedule run (`soltex render -v`).
    pub fn summary(&self) -> String {
        let bands = self.bands();
        let w = self.per_worker();
        format!(
            "{} bands on {} workers, bands {:.3} s (largest {:.2} ms), serial {:.2} ms, busiest worker {:.3} s: bound {:.2}",
            bands.len(),
            w.len(),
            bands.iter().map(|b| b.cpu_ns).sum::<u64>() as f64 * 1e-9,
            bands.iter().map(|b| b.cpu_ns).max().unwrap_or(0) as f64 * 1e-6,
            self.serial().cpu_ns() as f64 * 1e-6,
            w.iter().map(|w| w.1).max().unwrap_or(0) as f64 * 1e-9,
            self.bound()
        )
    }

    /// A report of the schedule: serial stages, workers, bands (when `bands`), the bound run
    /// and the bounds simulated for `workers` workers from these per-band costs.
    pub fn report(&self, bands: bool, workers: usize) -> String {
        let ms = |ns: u64| ns as f64 * 1e-6;
        let mut out = String::new();
        let s = self.serial();
        let recs = self.bands();
        let _ = writeln!(
            out,
            "serial (caller CPU / wall ms): admit {:.3}/{:.3}, tables {:.3}/{:.3}, setup {:.3}/{:.3}, frame {:.3}/{:.3}, finish {:.3}/{:.3}; bands loop wall {:.3} ms",
            ms(s.admit.0),
            ms(s.admit.1),
            ms(s.tables.0),
            ms(s.tables.1),
            ms(s.setup.0),
            ms(s.setup.1),
            ms(s.frame.0),
            ms(s.frame.1),
            ms(s.finish.0),
            ms(s.finish.1),
            ms(s.bands_wall)
        );
        for (i, (n, cpu, wall, first, last)) in self.per_worker().iter().enumerate() {
            let _ = writeln!(
                out,
                "worker {i}: {n} bands, CPU {:.3} ms, busy wall {:.3} ms, idle wall {:.3} ms (first band at {:.3} ms, last done at {:.3} ms)",
                ms(*cpu),
                ms(*wall),
                ms(s.bands_wall.saturating_sub(*wall)),
                ms(*first),
                ms(*last)
            );
        }
        if bands {
            let _ = writeln!(
                out,
                "claim band rows surfaces entries fragments worker cpu_ms start_ms end_ms"
            );
            for r in &recs {
                let _ = writeln!(
                    out,
                    "{} {} {}-{} {} {} {} {} {:.3} {:.3} {:.3}",
                    r.claim,
                    r.band,
                    r.rows.0,
                    r.rows.1,
                    r.surfaces,
                    r.entries,
                    r.fragments,
                    r.worker,
                    ms(r.cpu_ns),
                    ms(r.start_ns),
                    ms(r.end_ns)
                );
            }
        }
        let sum: u64 = recs.iter().map(|r| r.cpu_ns).sum();
        let serial = s.cpu_ns();
        let _ = writeln!(
            out,
            "bands CPU {:.3} ms in {} bands (largest {:.3} ms), serial CPU {:.3} ms; bound of the schedule run: {:.3}",
            ms(sum),
            recs.len(),
            ms(recs.iter().map(|r| r.cpu_ns).max().unwrap_or(0)),
            ms(serial),
            self.bound()
        );
        let by = |key: &dyn Fn(&BandRecord) -> u64| -> Vec<u64> {
            let mut v = recs.clone();
            v.sort_by_key(|r| (std::cmp::Reverse(key(r)), r.band));
            v.iter().map(|r| r.cpu_ns).collect()
        };
        let mut index = recs.clone();
        index.sort_by_key(|r| r.band);
        let orders: [(&str, Vec<u64>); 5] = [
            ("claim order run", recs.iter().map(|r| r.cpu_ns).collect()),
            ("by surfaces", by(&|r| r.surfaces as u64)),
            ("by bin entries", by(&|r| r.entries as u64)),
            ("band index", index.iter().map(|r| r.cpu_ns).collect()),
            ("by measured cost (LPT)", by(&|r| r.cpu_ns)),
        ];
        let _ = write!(out, "simulated {workers}-worker bounds:");
        for (name, costs) in &orders {
            let span = simulate(costs, workers);
            let _ = write!(
                out,
                " {name} {:.3};",
                (serial + sum) as f64 / (serial + span).max(1) as f64
            );
        }
        let _ = writeln!(out);
        out
    }
}

/// The makespan of `workers` workers claiming items of costs `costs` in that order, each
/// taking the next item as soon as it is free (the pool's counter).
pub fn simulate(costs: &[u64], workers: usize) -> u64 {
    let mut free = vec![0u64; workers.max(1)];
    for &c in costs {
        let w = (0..free.len()).min_by_key(|&w| (free[w], w)).unwrap_or(0);
        free[w] += c;
    }
    free.into_iter().max().unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn simulate_is_greedy_list_scheduling() {
        assert_eq!(simulate(&[], 2), 0);
        assert_eq!(simulate(&[5], 2), 5);
        // 3 | 3, then 2 goes to the first free (worker 0), then 2 to worker 1.
        assert_eq!(simulate(&[3, 3, 2, 2], 2), 5);
        // Longest last: 1, 1 then 4 on worker 0 at time 1 → 5.
        assert_eq!(simulate(&[1, 1, 4], 2), 5);
        assert_eq!(simulate(&[4, 1, 1], 2), 4);
        assert_eq!(simulate(&[4, 1, 1], 1), 6);
    }

    #[test]
    fn every_band_is_recorded_once_and_the_frame_is_the_same() {
        let scene = crate::tests::sphere_scene(97, 61, 2);
        let plain = crate::render(&scene, None, &crate::RenderOptions::default()).unwrap();
        // One schedule for every render: each render's records replace the last one's.
        let sched = Schedule::default();
        for (threads, rows) in [(3, Some(7)), (1, None), (2, None)] {
            let opts = crate::RenderOptions {
                threads,
                band_rows: rows,
                schedule: Some(&sched),
                ..crate::RenderOptions::default()
            };
            assert!(crate::render(&scene, None, &opts).unwrap() == plain);
            let bands = sched.bands();
            let rows = rows.unwrap_or(16);
            assert_eq!(bands.len(), 61usize.div_ceil(rows as usize));
            let mut seen: Vec<usize> = bands.iter().map(|b| b.band).collect();
            seen.sort_unstable();
            assert_eq!(seen, (0..bands.len()).collect::<Vec<_>>());
            for (p, b) in bands.iter().enumerate() {
                assert_eq!(b.claim, p);
                assert_eq!(
                    b.rows,
                    (b.band as u32 * rows, ((b.band as u32 + 1) * rows).min(61))
                );
                assert!(b.worker < sched.workers() && sched.workers() <= threads);
                assert!(b.start_ns <= b.end_ns);
            }
            // Claimed busiest first, by binned surfaces.
            assert!(bands.windows(2).all(|w| w[0].surfaces >= w[1].surfaces));
            assert!(bands.iter().map(|b| b.fragments).sum::<u64>() > 0);
            let per: u64 = sched.per_worker().iter().map(|w| w.1).sum();
            assert_eq!(per, bands.iter().map(|b| b.cpu_ns).sum::<u64>());
            let bound = sched.bound();
            assert!((1.0..=threads as f64 + 1e-9).contains(&bound), "{bound}");
            assert!(sched.report(true, 2).contains("simulated 2-worker bounds"));
            assert!(
                sched
                    .summary()
                    .starts_with(&format!("{} bands on ", bands.len()))
            );
        }
    }
}
