//! [`Budget`]: the one resource budget of a run — the bytes it may hold at once
//! (`--max-memory`), the moment it must have finished by (`--timeout`) — shared by the script
//! (arrays, frames, strings, figures and their copies), the renderer (frame buffers, setup
//! tables, fragment lists as they grow, texture tables) and the texture functions.
//!
//! Bytes are charged *before* an allocation is made and released when it is freed; a charge
//! that would pass the limit is refused with an [`OverBudget`] saying how much was asked for,
//! how much is in use and what the limit is, so the caller can report it where it happened
//! (the statement, or the `image`). Charging is one atomic compare-and-swap loop: the budget
//! is shared by every render thread without a lock. The deadline is checked cooperatively
//! ([`Budget::check_time`]) by the script's tick, the raster's band loop and the texture
//! passes. The same checks honour [`Budget::cancel`]: a caller that no longer wants the result
//! (`soltex serve`, when a newer request arrives) stops the run at its next check. Knows nothing
//! about what is charged.

use std::fmt;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// The bytes a run may hold and the time it may take.
#[derive(Debug)]
pub struct Budget {
    limit: u64,
    used: AtomicU64,
    /// The largest `used` ever reached (for tests and `-v`).
    peak: AtomicU64,
    deadline: Option<(Instant, Duration)>,
    /// Set by [`Budget::cancel`]: every later [`Budget::check_time`] fails.
    cancelled: AtomicBool,
}

/// A charge refused: `requested` more bytes were asked for while `in_use` of `limit` were held.
/// Displayed as a predicate ("needs 2.0 GiB more, but …"): the caller says what needed it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OverBudget {
    pub requested: u64,
    pub in_use: u64,
    pub limit: u64,
}

impl fmt::Display for OverBudget {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "needs {} more, but {} of the {} allowed (--max-memory) are in use",
            show_bytes(self.requested),
            show_bytes(self.in_use),
            show_bytes(self.limit)
        )
    }
}

impl std::error::Error for OverBudget {}

/// The deadline passed: the run was given `seconds`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TimedOut {
    pub seconds: f64,
}

impl fmt::Display for TimedOut {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "the time limit of {} s (--timeout) was passed",
            self.seconds
        )
    }
}

impl std::error::Error for TimedOut {}

/// `1536` → `1.5 KiB`: a byte count as a person reads it.
pub fn show_bytes(b: u64) -> String {
    const UNITS: [&str; 5] = ["bytes", "KiB", "MiB", "GiB", "TiB"];
    let mut x = b as f64;
    let mut u = 0;
    while x >= 1024.0 && u + 1 < UNITS.len() {
        x /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{b} bytes")
    } else if x < 10.0 {
        format!("{x:.1} {}", UNITS[u])
    } else {
        format!("{x:.0} {}", UNITS[u])
    }
}

impl Budget {
    /// A budget of `limit` bytes and no deadline.
    pub const fn new(limit: u64) -> Budget {
        Budget {
            limit,
            used: AtomicU64::new(0),
            peak: AtomicU64::new(0),
            deadline: None,
            cancelled: AtomicBool::new(false),
        }
    }

    /// No practical limit (1 TiB, no deadline): for tests and library callers that set none.
    pub fn unlimited() -> Budget {
        Budget::new(1 << 40)
    }

    /// The same budget with a deadline `timeout` from now.
    pub fn with_timeout(mut self, timeout: Option<Duration>) -> Budget {
        self.deadline = timeout.map(|t| (Instant::now() + t, t));
        self
    }

    pub fn limit(&self) -> u64 {
        self.limit
    }

    /// Bytes charged and not yet released.
    pub fn used(&self) -> u64 {
        self.used.load(Ordering::Relaxed)
    }

    /// The most bytes ever held at once.
    pub fn peak(&self) -> u64 {
        self.peak.load(Ordering::Relaxed)
    }

    /// Whether `bytes` more would fit now (nothing is charged).
    pub fn check(&self, bytes: u64) -> Result<(), OverBudget> {
        let in_use = self.used();
        if in_use.saturating_add(bytes) > self.limit {
            return Err(self.refuse(bytes, in_use));
        }
        Ok(())
    }

    fn refuse(&self, requested: u64, in_use: u64) -> OverBudget {
        OverBudget {
            requested,
            in_use,
            limit: self.limit,
        }
    }

    /// Charges `bytes`, to be given back with [`Budget::release`], or refuses.
    pub fn try_charge(&self, bytes: u64) -> Result<(), OverBudget> {
        let mut cur = self.used.load(Ordering::Relaxed);
        loop {
            let new = cur.saturating_add(bytes);
            if new > self.limit {
                return Err(self.refuse(bytes, cur));
            }
            match self
                .used
                .compare_exchange_weak(cur, new, Ordering::Relaxed, Ordering::Relaxed)
            {
                Ok(_) => {
                    self.peak.fetch_max(new, Ordering::Relaxed);
                    return Ok(());
                }
                Err(now) => cur = now,
            }
        }
    }

    /// Gives back bytes charged earlier (never below zero).
    pub fn release(&self, bytes: u64) {
        let _ = self
            .used
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |u| {
                Some(u.saturating_sub(bytes))
            });
    }

    /// Charges `bytes` for as long as the returned guard lives.
    pub fn charge(&self, bytes: u64) -> Result<Charge<'_>, OverBudget> {
        self.try_charge(bytes)?;
        Ok(Charge {
            budget: self,
            bytes,
        })
    }

    /// Whether the deadline has passed (or the run was cancelled: then `seconds` is the time
    /// given, 0 without a deadline, and the caller that cancelled knows to ignore the error).
    pub fn check_time(&self) -> Result<(), TimedOut> {
        if self.is_cancelled() {
            return Err(TimedOut {
                seconds: self.deadline.map_or(0.0, |(_, given)| given.as_secs_f64()),
            });
        }
        match self.deadline {
            Some((at, given)) if Instant::now() >= at => Err(TimedOut {
                seconds: given.as_secs_f64(),
            }),
            _ => Ok(()),
        }
    }

    pub fn has_deadline(&self) -> bool {
        self.deadline.is_some()
    }

    /// Stops the run that holds this budget at its next time check (the script's tick, each
    /// band of a render, the texture passes), as a passed deadline would.
    pub fn cancel(&self) {
        self.cancelled.store(true, Ordering::Relaxed);
    }

    /// Whether [`Budget::cancel`] was called.
    pub fn is_cancelled(&self) -> bool {
        self.cancelled.load(Ordering::Relaxed)
    }
}

impl Default for Budget {
    fn default() -> Budget {
        Budget::unlimited()
    }
}

/// Bytes held from a [`Budget`] until dropped; it may grow ([`Charge::grow_to`]).
#[derive(Debug)]
pub struct Charge<'a> {
    budget: &'a Budget,
    bytes: u64,
}

impl Charge<'_> {
    /// Holds at least `total` bytes, charging the difference (never shrinks).
    pub fn grow_to(&mut self, total: u64) -> Result<(), OverBudget> {
        if total > self.bytes {
            self.budget.try_charge(total - self.bytes)?;
            self.bytes = total;
        }
        Ok(())
    }

    pub fn bytes(&self) -> u64 {
        self.bytes
    }
}

impl Drop for Charge<'_> {
    fn drop(&mut self) {
        self.budget.release(self.bytes);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn charges_are_refused_past_the_limit_and_released() {
        let b = Budget::new(1000);
        let g = b.charge(600).unwrap();
        let e = b.try_charge(500).unwrap_err();
        assert_eq!(
            e,
            OverBudget {
                requested: 500,
                in_use: 600,
                limit: 1000
            }
        );
        assert!(e.to_string().contains("--max-memory"), "{e}");
        drop(g);
        assert_eq!(b.used(), 0);
        b.try_charge(1000).unwrap();
        assert_eq!(b.peak(), 1000);
        b.release(2000);
        assert_eq!(b.used(), 0);
    }

    #[test]
    fn a_guard_grows_and_gives_everything_back() {
        let b = Budget::new(100);
        {
            let mut g = b.charge(10).unwrap();
            g.grow_to(50).unwrap();
            g.grow_to(20).unwrap();
            assert_eq!(b.used(), 50);
            assert!(g.grow_to(101).is_err());
            assert_eq!(b.used(), 50);
        }
        assert_eq!(b.used(), 0);
    }

    #[test]
    fn a_cancelled_budget_fails_its_time_checks() {
        let b = Budget::unlimited();
        assert!(b.check_time().is_ok());
        b.cancel();
        assert!(b.is_cancelled());
        assert!(b.check_time().is_err());
    }

    #[test]
    fn charges_from_many_threads_never_pass_the_limit() {
        let b = Budget::new(10_000);
        let granted = AtomicU64::new(0);
        std::thread::scope(|s| {
            for _ in 0..4 {
                s.spawn(|| {
                    for _ in 0..10_000 {
                        if b.try_charge(7).is_ok() {
                            granted.fetch_add(7, Ordering::Relaxed);
                        }
                    }
                });
            }
        });
        assert_eq!(granted.load(Ordering::Relaxed), b.used());
        assert!(b.used() <= 10_000 && b.used() > 10_000 - 7);
    }

    #[test]
    fn the_deadline_passes() {
        let b = Budget::unlimited().with_timeout(Some(Duration::ZERO));
        let e = b.check_time().unwrap_err();
        assert_eq!(
            e.to_string(),
            "the time limit of 0 s (--timeout) was passed"
        );
        assert!(Budget::unlimited().check_time().is_ok());
    }

    #[test]
    fn bytes_read_as_people_read_them() {
        assert_eq!(show_bytes(512), "512 bytes");
        assert_eq!(show_bytes(1536), "1.5 KiB");
        assert_eq!(show_bytes(64 << 20), "64 MiB");
        assert_eq!(show_bytes(3 << 30), "3.0 GiB");
    }
}
