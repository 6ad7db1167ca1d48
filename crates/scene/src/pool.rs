//! The one worker pool: indexed work items claimed from a shared counter by scoped threads
//! (the raster's bands and bump-table slices, the triangle setup's chunks, `batch`'s
//! scenes). Knows nothing about what the work is; deadlines, progress and timing are the
//! caller's, inside its closure (which runs on the worker thread, so per-thread CPU clocks
//! measure the work).
//!
//! **Determinism:** which thread runs an item never shows in the result. [`try_for_each`]
//! reports the error of the *lowest* failing index whatever the thread count: a worker checks
//! for an earlier failure before it claims, and an item once claimed is always finished, so
//! every index below a failing one has been claimed and run. [`map`] returns its results in
//! index order.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// The worker count for a request: `0` means one per core.
pub fn threads(requested: usize) -> usize {
    if requested == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        requested
    }
}

/// Runs `work(&mut state, i)` for each `i` in `0..n` on up to `threads` workers (`0`: one per
/// core; never more than `n`; one runs on the calling thread, no thread spawned). Each worker
/// makes its own `state` with `init` (scratch buffers, a budget charge). After the first
/// error no new item is claimed; the error returned is that of the lowest failing index
/// (module doc), so it does not depend on the thread count.
pub fn try_for_each<S, E: Send>(
    n: usize,
    threads: usize,
    init: impl Fn() -> S + Sync,
    work: impl Fn(&mut S, usize) -> Result<(), E> + Sync,
) -> Result<(), E> {
    let workers = self::threads(threads).clamp(1, n.max(1));
    let next = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let first: Mutex<Option<(usize, E)>> = Mutex::new(None);
    let worker = || {
        let mut state = init();
        loop {
            // Checked before claiming: a claimed item is always finished (module doc).
            if failed.load(Ordering::Relaxed) {
                break;
            }
            let i = next.fetch_add(1, Ordering::Relaxed);
            if i >= n {
                break;
            }
            if let Err(e) = work(&mut state, i) {
                failed.store(true, Ordering::Relaxed);
                let mut slot = first.lock().unwrap_or_else(|p| p.into_inner());
                if slot.as_ref().is_none_or(|(j, _)| i < *j) {
                    *slot = Some((i, e));
                }
                break;
            }
        }
    };
    if workers == 1 {
        worker();
    } else {
        std::thread::scope(|s| {
            for _ in 0..workers {
                s.spawn(worker);
            }
        });
    }
    match first.into_inner().unwrap_or_else(|p| p.into_inner()) {
        Some((_, e)) => Err(e),
        None => Ok(()),
    }
}

/// `f(i)` for each `i` in `0..n` on up to `threads` workers (as [`try_for_each`]), the results
/// in index order.
pub fn map<R: Send>(n: usize, threads: usize, f: impl Fn(usize) -> R + Sync) -> Vec<R> {
    let done: Mutex<Vec<(usize, R)>> = Mutex::new(Vec::with_capacity(n));
    let r: Result<(), std::convert::Infallible> = try_for_each(
        n,
        threads,
        || (),
        |(), i| {
            let v = f(i);
            done.lock().unwrap_or_else(|p| p.into_inner()).push((i, v));
            Ok(())
        },
    );
    let Ok(()) = r;
    let mut done = done.into_inner().unwrap_or_else(|p| p.into_inner());
    done.sort_unstable_by_key(|(i, _)| *i);
    done.into_iter().map(|(_, v)| v).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicU64;

    #[test]
    fn map_keeps_index_order_for_any_thread_count() {
        for threads in [1, 2, 3, 8, 40] {
            let v = map(37, threads, |i| i * i);
            assert_eq!(v, (0..37).map(|i| i * i).collect::<Vec<_>>(), "{threads}");
        }
        assert!(map(0, 4, |i| i).is_empty());
    }

    #[test]
    fn every_item_runs_once_and_state_is_per_worker() {
        for threads in [1, 2, 5] {
            let hits: Vec<AtomicU64> = (0..100).map(|_| AtomicU64::new(0)).collect();
            let inits = AtomicUsize::new(0);
            let r: Result<(), ()> = try_for_each(
                hits.len(),
                threads,
                || {
                    inits.fetch_add(1, Ordering::Relaxed);
                    0usize
                },
                |count, i| {
                    *count += 1;
                    hits[i].fetch_add(1, Ordering::Relaxed);
                    Ok(())
                },
            );
            assert_eq!(r, Ok(()));
            assert!(hits.iter().all(|h| h.load(Ordering::Relaxed) == 1));
            assert!(inits.load(Ordering::Relaxed) <= threads);
        }
    }

    #[test]
    fn the_lowest_failing_index_wins_whatever_the_threads() {
        // Items 13, 40 and 77 fail; the later ones fail fast, the first one slowly, so on
        // several threads a higher index fails first in time.
        for threads in [1, 2, 4, 7] {
            for _ in 0..20 {
                let r = try_for_each(
                    100,
                    threads,
                    || (),
                    |(), i| {
                        if i == 13 {
                            std::thread::sleep(std::time::Duration::from_millis(2));
                        }
                        if [13, 40, 77].contains(&i) {
                            Err(i)
                        } else {
                            Ok(())
                        }
                    },
                );
                assert_eq!(r, Err(13), "{threads} threads");
            }
        }
    }
}
