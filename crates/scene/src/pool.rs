//! The one worker pool: indexed work items claimed from a shared counter by the caller and rayon's threads
//! (the raster's bands and bump-table slices, the triangle setup's chunks, `batch`'s
//! scenes). Knows nothing about what the work is; deadlines, progress and timing are the
//! caller's, inside its closure (which runs on the worker thread, so per-thread CPU clocks
//! measure the work).
//!
//! **Determinism:** which thread runs an item never shows in the result. [`try_for_each`]
//! reports the error of the *lowest* failing index whatever the thread count, and
//! [`try_for_each_in`] whatever the order the items are claimed in: after a failure no item
//! above the lowest failed index is run, every item below it still is (an item once claimed
//! is always finished), so the lowest index that fails is always run and always reported.
//! [`map`] returns its results in index order.
//!
//! **Threads:** one worker is the calling thread; the others are jobs on rayon's global
//! pool, whose threads are kept between calls (a frame of a few milliseconds makes two or
//! three calls, and spawning and joining a thread per call cost 0.17–0.24 ms on the 2-core
//! machine, plus a new thread's page faults: benches/llvmpipe.md, session 7). So at most
//! one worker per core besides the caller runs at once, whatever `threads` asks; which
//! thread runs an item never shows in the result (above).

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The worker count for a request: `0` means one per core.
pub fn threads(requested: usize) -> usize {
    if requested == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        requested
    }
}

/// Runs `work(&mut state, i)` for each `i` in `0..n` on up to `threads` workers (`0`: one per
/// core; never more than `n`). One worker is the calling thread and the others are jobs on
/// rayon's pool (with one worker there are none): the caller would otherwise only wait. Each worker
/// makes its own `state` with `init` (scratch buffers, a budget charge). After the first
/// error no new item is claimed; the error returned is that of the lowest failing index
/// (module doc), so it does not depend on the thread count.
pub fn try_for_each<S, E: Send>(
    n: usize,
    threads: usize,
    init: impl Fn() -> S + Sync,
    work: impl Fn(&mut S, usize) -> Result<(), E> + Sync,
) -> Result<(), E> {
    run(n, |p| p, threads, init, work)
}

/// [`try_for_each`] over the items `order` lists (each of `0..order.len()` once), claimed in
/// that order: the caller puts first the items that take longest, so that the last ones
/// claimed are short and no worker waits long for the others at the end. The error returned
/// is still that of the lowest failing *index*, whatever the order and the thread count
/// (module doc).
pub fn try_for_each_in<S, E: Send>(
    order: &[usize],
    threads: usize,
    init: impl Fn() -> S + Sync,
    work: impl Fn(&mut S, usize) -> Result<(), E> + Sync,
) -> Result<(), E> {
    run(order.len(), |p| order[p], threads, init, work)
}

/// The pool: positions `0..n` claimed from a counter, `item(position)` run.
fn run<S, E: Send>(
    n: usize,
    item: impl Fn(usize) -> usize + Sync,
    threads: usize,
    init: impl Fn() -> S + Sync,
    work: impl Fn(&mut S, usize) -> Result<(), E> + Sync,
) -> Result<(), E> {
    let workers = self::threads(threads).clamp(1, n.max(1));
    let next = AtomicUsize::new(0);
    // The lowest index that failed so far (usize::MAX: none).
    let lowest = AtomicUsize::new(usize::MAX);
    let first: Mutex<Option<(usize, E)>> = Mutex::new(None);
    let worker = || {
        let mut state = init();
        loop {
            let p = next.fetch_add(1, Ordering::Relaxed);
            if p >= n {
                break;
            }
            let i = item(p);
            // Above a failed index nothing runs; below it everything does (module doc).
            if i > lowest.load(Ordering::Relaxed) {
                continue;
            }
            if let Err(e) = work(&mut state, i) {
                lowest.fetch_min(i, Ordering::Relaxed);
                let mut slot = first.lock().unwrap_or_else(|p| p.into_inner());
                if slot.as_ref().is_none_or(|(j, _)| i < *j) {
                    *slot = Some((i, e));
                }
            }
        }
    };
    if workers == 1 {
        worker();
    } else {
        // The other workers are jobs on rayon's pool, whose threads are kept between calls;
        // the scope returns (or resumes a worker's panic) once every one has finished.
        rayon::in_place_scope(|s| {
            for _ in 1..workers {
                s.spawn(|_| worker());
            }
            worker();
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
    fn in_any_claim_order_every_item_runs_once_and_the_lowest_failing_index_wins() {
        let n = 60;
        let orders: [Vec<usize>; 3] = [
            (0..n).rev().collect(),
            (0..n).map(|p| (p * 7) % n).collect(),
            (0..n).collect(),
        ];
        for order in &orders {
            for threads in [1, 2, 5] {
                let hits: Vec<AtomicU64> = (0..n).map(|_| AtomicU64::new(0)).collect();
                let r: Result<(), ()> = try_for_each_in(
                    order,
                    threads,
                    || (),
                    |(), i| {
                        hits[i].fetch_add(1, Ordering::Relaxed);
                        Ok(())
                    },
                );
                assert_eq!(r, Ok(()));
                assert!(hits.iter().all(|h| h.load(Ordering::Relaxed) == 1));
                // Reverse order: the high failing indices are claimed (and fail) first.
                for _ in 0..10 {
                    let r = try_for_each_in(
                        order,
                        threads,
                        || (),
                        |(), i| {
                            if [13, 40, 57].contains(&i) {
                                Err(i)
                            } else {
                                Ok(())
                            }
                        },
                    );
                    assert_eq!(r, Err(13), "{threads} threads, order {:?}", &order[..3]);
                }
            }
        }
        // One worker, exactly: in index order nothing above the failed index runs; in reverse
        // order everything below the first failure still runs, and its lower failure wins.
        for (order, expect) in [
            (&orders[2], (0..=20).collect::<Vec<_>>()),
            (&orders[0], (0..n).collect()),
        ] {
            let ran: Vec<AtomicU64> = (0..n).map(|_| AtomicU64::new(0)).collect();
            let r = try_for_each_in(
                order,
                1,
                || (),
                |(), i| {
                    ran[i].fetch_add(1, Ordering::Relaxed);
                    if i == 50 || i == 20 { Err(i) } else { Ok(()) }
                },
            );
            assert_eq!(r, Err(20));
            let ran: Vec<usize> = (0..n)
                .filter(|&i| ran[i].load(Ordering::Relaxed) == 1)
                .collect();
            assert_eq!(ran, expect);
        }
    }

    #[test]
    fn the_calling_thread_is_one_of_the_workers() {
        // With one item per worker and each item waiting until every worker has claimed
        // one, all `threads` workers run at once; one of them is the caller.
        for threads in [1, 2, 3] {
            let me = std::thread::current().id();
            let claimed = AtomicUsize::new(0);
            let ran_here = AtomicUsize::new(0);
            let r: Result<(), ()> = try_for_each(
                threads,
                threads,
                || (),
                |(), _| {
                    claimed.fetch_add(1, Ordering::SeqCst);
                    while claimed.load(Ordering::SeqCst) < threads {
                        std::thread::yield_now();
                    }
                    if std::thread::current().id() == me {
                        ran_here.fetch_add(1, Ordering::SeqCst);
                    }
                    Ok(())
                },
            );
            assert_eq!(r, Ok(()));
            assert_eq!(ran_here.load(Ordering::SeqCst), 1, "{threads} threads");
        }
    }

    #[test]
    fn a_helper_panic_reaches_the_caller_and_the_pool_still_works() {
        // A panic in a helper's item is the caller's, after every worker has stopped.
        let ran = AtomicUsize::new(0);
        let me = std::thread::current().id();
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            let _: Result<(), ()> = try_for_each(
                64,
                2,
                || (),
                |(), _| {
                    ran.fetch_add(1, Ordering::SeqCst);
                    if std::thread::current().id() != me {
                        panic!("helper item");
                    }
                    std::thread::sleep(std::time::Duration::from_micros(200));
                    Ok(())
                },
            );
        }));
        // Either a helper took an item and panicked, or the caller ran all 64.
        match r {
            Err(p) => assert_eq!(p.downcast_ref::<&str>(), Some(&"helper item")),
            Ok(()) => assert_eq!(ran.load(Ordering::SeqCst), 64),
        }
        // The pool still works afterwards.
        assert_eq!(map(5, 2, |i| i + 1), vec![1, 2, 3, 4, 5]);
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
