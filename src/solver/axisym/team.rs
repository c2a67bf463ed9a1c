//! A two-thread fork-join for the sweeps of one run: the helper thread spins while it
//! waits, so a split of ~50 µs of work costs a cache-line hand-over instead of a
//! thread wake-up. The helper and the caller race to claim the second half: a helper
//! the VM has not scheduled leaves it to the caller, which then runs both halves in
//! turn (as one thread would) instead of waiting for the helper to wake.
//!
//! Why not rayon: its idle workers go to sleep, and every `join` of a sweep then
//! waits for a wake-up. Measured on the reference case: splitting each sweep's rows with
//! `rayon::join` made the run slower (21.7 s against 16.9 s). The helper here burns its
//! core while the run lasts, so it is for a single run on an otherwise idle machine
//! (the CLI); the service runs cases side by side instead.

use std::cell::UnsafeCell;
use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;

type Job<'a> = dyn Fn() + Sync + 'a;

/// Spins of an idle helper between yields of its time slice.
const SPINS_BEFORE_YIELD: u32 = 1 << 14;

struct Shared {
    /// Jobs posted so far.
    posted: AtomicU64,
    /// The last job the helper finished (a ticket).
    finished: AtomicU64,
    /// The last job claimed, by the helper or by the caller (a ticket): the job with
    /// ticket `t` is claimed by whoever moves this from `t − 1` to `t`.
    claimed: AtomicU64,
    /// The job being posted, its lifetime erased. Written by the caller only while no
    /// job is outstanding (`finished == posted`), read by the helper only while one is.
    job: UnsafeCell<Option<*const Job<'static>>>,
    /// A job panicked on the helper.
    panicked: AtomicBool,
    stop: AtomicBool,
}

// SAFETY: `job` is the only non-Sync field; the protocol above, with the Release store
// of `posted` after writing it and the Acquire load of `finished` before writing it
// again, orders every access to it.
unsafe impl Sync for Shared {}
// SAFETY: the raw pointer in `job` is only dereferenced under the same protocol.
unsafe impl Send for Shared {}

/// The caller's thread and one spinning helper thread.
pub struct Team {
    shared: Arc<Shared>,
    helper: Option<JoinHandle<()>>,
    /// Held for the whole of a `join`: two threads sharing the team (clones of a
    /// chamber) take turns instead of racing on the job slot.
    exclusive: Mutex<()>,
}

impl std::fmt::Debug for Team {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Team(2 threads)")
    }
}

impl Team {
    /// Start the helper thread; `None` on a single core (the two would take turns) or
    /// if the system will not give a thread.
    pub fn new() -> Option<Team> {
        if std::thread::available_parallelism().map_or(1, |n| n.get()) < 2 {
            return None;
        }
        let shared = Arc::new(Shared {
            posted: AtomicU64::new(0),
            finished: AtomicU64::new(0),
            claimed: AtomicU64::new(0),
            job: UnsafeCell::new(None),
            panicked: AtomicBool::new(false),
            stop: AtomicBool::new(false),
        });
        let theirs = Arc::clone(&shared);
        let helper = std::thread::Builder::new()
            .name("catapult-sweep".into())
            .spawn(move || helper_loop(&theirs))
            .ok()?;
        Some(Team {
            shared,
            helper: Some(helper),
            exclusive: Mutex::new(()),
        })
    }

    /// Run `a` on this thread and `b` on the helper, and return both results once both
    /// are done (also when `a` panics: the panic is resumed after `b` has finished).
    /// If the helper has not claimed `b` by the time `a` is done, this thread runs `b`
    /// itself.
    pub fn join<RA, RB>(&self, a: impl FnOnce() -> RA, b: impl FnOnce() -> RB + Send) -> (RA, RB)
    where
        RB: Send,
    {
        let _turn = self
            .exclusive
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        let task = Mutex::new(Some(b));
        let result: Mutex<Option<RB>> = Mutex::new(None);
        let job = || {
            let b = task.lock().unwrap_or_else(PoisonError::into_inner).take();
            if let Some(b) = b {
                let r = b();
                *result.lock().unwrap_or_else(PoisonError::into_inner) = Some(r);
            }
        };
        let job: &Job<'_> = &job;
        // SAFETY: the pointer outlives its use: this function does not return (or
        // unwind) before either the helper has marked the job finished, or this thread
        // claimed it (the helper then never reads the pointer), below.
        let erased: *const Job<'static> =
            unsafe { std::mem::transmute::<&Job<'_>, &'static Job<'static>>(job) };
        let shared = &*self.shared;
        // SAFETY: no job is outstanding (every `join` holds `exclusive` and waits for,
        // or runs, its own job), so the helper is not reading the cell: it reads it only
        // after claiming an outstanding job.
        unsafe { *shared.job.get() = Some(erased) };
        let ticket = shared.posted.fetch_add(1, Ordering::Release) + 1;
        let ra = catch_unwind(AssertUnwindSafe(a));
        let mine = shared
            .claimed
            .compare_exchange(ticket - 1, ticket, Ordering::AcqRel, Ordering::Acquire)
            .is_ok();
        let b_panicked = if mine {
            catch_unwind(AssertUnwindSafe(job)).is_err()
        } else {
            spin_until(|| shared.finished.load(Ordering::Acquire) >= ticket);
            shared.panicked.swap(false, Ordering::AcqRel)
        };
        let ra = ra.unwrap_or_else(|panic| resume_unwind(panic));
        if b_panicked {
            panic!("a sweep panicked on the helper thread");
        }
        let rb = result
            .into_inner()
            .unwrap_or_else(PoisonError::into_inner)
            .expect("the job ran to its end: it did not panic");
        (ra, rb)
    }
}

/// Spin until `ready()`, yielding the time slice now and then (the other thread may
/// share this core).
fn spin_until(ready: impl Fn() -> bool) {
    let mut spins = 0u32;
    while !ready() {
        spins = spins.wrapping_add(1);
        if spins % SPINS_BEFORE_YIELD == 0 {
            std::thread::yield_now();
        } else {
            std::hint::spin_loop();
        }
    }
}

fn helper_loop(shared: &Shared) {
    let mut seen = 0u64;
    loop {
        spin_until(|| {
            shared.posted.load(Ordering::Acquire) != seen || shared.stop.load(Ordering::Acquire)
        });
        let ticket = shared.posted.load(Ordering::Acquire);
        if ticket == seen {
            return; // stopped with no job outstanding
        }
        seen = ticket;
        let claimed = shared
            .claimed
            .compare_exchange(ticket - 1, ticket, Ordering::AcqRel, Ordering::Acquire)
            .is_ok();
        if !claimed {
            continue; // the caller ran it
        }
        // SAFETY: we claimed the outstanding job `ticket`, so the caller wrote the cell
        // before its Release store of `posted` (loaded above with Acquire), and keeps
        // the job alive until we store `finished` below.
        let job = unsafe { *shared.job.get() };
        if let Some(job) = job {
            // SAFETY: see above: the referent lives until `finished` is stored.
            let job = unsafe { &*job };
            if catch_unwind(AssertUnwindSafe(job)).is_err() {
                shared.panicked.store(true, Ordering::Release);
            }
        }
        shared.finished.store(ticket, Ordering::Release);
    }
}

impl Drop for Team {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        if let Some(helper) = self.helper.take() {
            let _ = helper.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A team, or `None` on a single core (the only case where there is none).
    fn team_or_single_core() -> Option<Team> {
        let team = Team::new();
        if team.is_none() {
            assert_eq!(
                std::thread::available_parallelism().map_or(1, |n| n.get()),
                1
            );
        }
        team
    }

    /// Both halves run, on two threads, with borrowed data; many joins in a row.
    #[test]
    fn join_runs_both_sides_with_borrowed_data() {
        let Some(team) = team_or_single_core() else {
            return;
        };
        let mut data = vec![0u64; 1000];
        let mut on_helper = 0;
        for round in 1..=2000u64 {
            let (lo, hi) = data.split_at_mut(500);
            let caller = std::thread::current().id();
            let b_started = AtomicBool::new(false);
            let (a, b) = team.join(
                || {
                    lo.iter_mut().for_each(|x| *x += round);
                    // Give the helper time to claim `b` (it may not be scheduled at
                    // all: then this thread runs `b` after the wait).
                    let deadline = std::time::Instant::now() + std::time::Duration::from_millis(20);
                    while !b_started.load(Ordering::Acquire) && std::time::Instant::now() < deadline
                    {
                        std::hint::spin_loop();
                    }
                    std::thread::current().id()
                },
                || {
                    b_started.store(true, Ordering::Release);
                    hi.iter_mut().for_each(|x| *x += 2 * round);
                    std::thread::current().id()
                },
            );
            assert_eq!(a, caller);
            on_helper += usize::from(b != caller);
        }
        // The second half falls to the caller only when the helper was not scheduled
        // within 20 ms; over 2000 joins it must mostly have run on the helper.
        assert!(on_helper > 1000, "the helper ran {on_helper} of 2000 jobs");
        let total: u64 = (1..=2000u64).sum();
        assert!(data[..500].iter().all(|&x| x == total));
        assert!(data[500..].iter().all(|&x| x == 2 * total));
    }

    /// A panic on either side reaches the caller after both sides are done.
    #[test]
    fn panics_reach_the_caller() {
        let Some(team) = team_or_single_core() else {
            return;
        };
        let on_helper = catch_unwind(AssertUnwindSafe(|| team.join(|| 1, || panic!("b"))));
        assert!(on_helper.is_err());
        let on_caller = catch_unwind(AssertUnwindSafe(|| team.join(|| panic!("a"), || 2)));
        assert!(on_caller.is_err());
        // The team still works.
        assert_eq!(team.join(|| 3, || 4), (3, 4));
    }
}
