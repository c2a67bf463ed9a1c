//! A two-thread fork-join for the sweeps of one run: the helper thread spins while it
//! waits, so a split of ~50 µs of work costs a cache-line hand-over instead of a
//! thread wake-up. The helper and the caller race to claim the second half: a helper
//! the VM has not scheduled, or one still busy with an earlier job, leaves it to the
//! caller, which then runs both halves in turn (as one thread would) instead of waiting.
//!
//! Joins nest one way: inside `a` of a join the caller may join again (a chamber's
//! sweeps inside the coupling step whose other chamber runs on the helper). The inner
//! halves then fall to the caller while the helper is busy with the outer `b`, and to
//! the helper as soon as it is free, so the two threads share the work however unequal
//! the chambers are. A join called on the helper runs both sides in turn.
//!
//! Why not rayon: its idle workers go to sleep, and every `join` of a sweep then
//! waits for a wake-up. Measured on the reference case: splitting each sweep's rows with
//! `rayon::join` made the run slower (21.7 s against 16.9 s). The helper here burns its
//! core while the run lasts, so it is for a single run on an otherwise idle machine
//! (the CLI); the service runs cases side by side instead.

use std::cell::{Cell, RefCell};
use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;

type Job<'a> = dyn Fn() + Sync + 'a;

/// A posted job: a thin pointer to it fits an [`AtomicPtr`].
struct Posted<'a> {
    job: &'a Job<'a>,
}

/// Spins of an idle helper between yields of its time slice.
const SPINS_BEFORE_YIELD: u32 = 1 << 14;

thread_local! {
    /// This thread is a team's helper: its joins run both sides in turn.
    static ON_HELPER: Cell<bool> = const { Cell::new(false) };
    /// The team (its `Shared`'s address) whose `exclusive` lock this thread holds, so a
    /// nested join does not take it again.
    static HOLDING: Cell<usize> = const { Cell::new(0) };
    /// The tickets of this thread's outer jobs that it took back from the helper before
    /// posting an inner one: their joins run them themselves.
    static TAKEN_BACK: RefCell<Vec<u64>> = const { RefCell::new(Vec::new()) };
}

struct Shared {
    /// Jobs posted so far (the last job's ticket). Only the caller posts.
    posted: AtomicU64,
    /// The last job the helper finished (a ticket): it runs its jobs in ticket order.
    finished: AtomicU64,
    /// The last job claimed, by the helper or by the caller (a ticket): the job with
    /// ticket `t` is claimed by whoever moves this from `t − 1` to `t`. The caller
    /// posts a job only once every earlier one is claimed.
    claimed: AtomicU64,
    /// The job with ticket `posted`, valid while `claimed < posted`: the helper loads it
    /// before it claims the ticket, and uses it only if the claim succeeds.
    job: AtomicPtr<Posted<'static>>,
    /// The ticket of the last job that panicked on the helper (0 for none).
    panicked: AtomicU64,
    stop: AtomicBool,
}

/// The caller's thread and one spinning helper thread.
pub struct Team {
    shared: Arc<Shared>,
    helper: Option<JoinHandle<()>>,
    /// Held for the whole of an outermost `join`: two threads sharing the team (clones
    /// of a chamber) take turns instead of racing on the job slot.
    exclusive: Mutex<()>,
}

impl std::fmt::Debug for Team {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Team(2 threads)")
    }
}

/// Clears [`HOLDING`] when an outermost join ends (also by a panic).
struct Holding;

impl Drop for Holding {
    fn drop(&mut self) {
        HOLDING.with(|h| h.set(0));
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
            job: AtomicPtr::new(std::ptr::null_mut()),
            panicked: AtomicU64::new(0),
            stop: AtomicBool::new(false),
        });
        let theirs = Arc::clone(&shared);
        let helper = std::thread::Builder::new()
            .name("catapult-sweep".into())
            .spawn(move || {
                ON_HELPER.with(|h| h.set(true));
                helper_loop(&theirs)
            })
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
    /// itself. `a` may join again (see the module's notes); on the helper, `a` and `b`
    /// run in turn.
    pub fn join<RA, RB>(&self, a: impl FnOnce() -> RA, b: impl FnOnce() -> RB + Send) -> (RA, RB)
    where
        RB: Send,
    {
        if ON_HELPER.with(Cell::get) {
            return (a(), b());
        }
        let shared = &*self.shared;
        let key = shared as *const Shared as usize;
        let _turn = if HOLDING.with(Cell::get) == key {
            None // nested in one of this thread's joins on this team
        } else {
            let guard = self
                .exclusive
                .lock()
                .unwrap_or_else(PoisonError::into_inner);
            HOLDING.with(|h| h.set(key));
            Some((guard, Holding))
        };
        let task = Mutex::new(Some(b));
        let result: Mutex<Option<RB>> = Mutex::new(None);
        let job = || {
            let b = task.lock().unwrap_or_else(PoisonError::into_inner).take();
            if let Some(b) = b {
                let r = b();
                *result.lock().unwrap_or_else(PoisonError::into_inner) = Some(r);
            }
        };
        let posted = Posted { job: &job };
        // An outer join's job the helper has not claimed yet: take it back (the outer
        // join runs it), so that every earlier job is claimed before this one is posted.
        let outer = shared.posted.load(Ordering::Relaxed);
        if shared
            .claimed
            .compare_exchange(
                outer.wrapping_sub(1),
                outer,
                Ordering::AcqRel,
                Ordering::Acquire,
            )
            .is_ok()
        {
            TAKEN_BACK.with(|t| t.borrow_mut().push(outer));
        }
        // SAFETY (of the helper's use of the pointer): the referent outlives it: this
        // function does not return (or unwind) before either the helper has marked the
        // job finished, or this thread claimed it (the helper then never uses the
        // pointer), below.
        let erased = (&posted as *const Posted<'_>)
            .cast::<Posted<'static>>()
            .cast_mut();
        shared.job.store(erased, Ordering::Relaxed);
        let ticket = shared.posted.fetch_add(1, Ordering::Release) + 1;
        let ra = catch_unwind(AssertUnwindSafe(a));
        let mine = match shared.claimed.compare_exchange(
            ticket - 1,
            ticket,
            Ordering::AcqRel,
            Ordering::Acquire,
        ) {
            Ok(_) => true,
            Err(_) => TAKEN_BACK.with(|t| {
                let mut taken = t.borrow_mut();
                let found = taken.iter().position(|&k| k == ticket);
                found.map(|i| taken.swap_remove(i)).is_some()
            }),
        };
        let b_panicked = if mine {
            catch_unwind(AssertUnwindSafe(job)).is_err()
        } else {
            spin_until(|| shared.finished.load(Ordering::Acquire) >= ticket);
            shared.panicked.load(Ordering::Acquire) == ticket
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
        // Loaded before the claim: once `ticket` is claimed the caller may post the next
        // job. If the caller took `ticket` back and posted another job meanwhile, this
        // may be the newer job's pointer, but then the claim below fails.
        let job = shared.job.load(Ordering::Acquire);
        let claimed = shared
            .claimed
            .compare_exchange(ticket - 1, ticket, Ordering::AcqRel, Ordering::Acquire)
            .is_ok();
        if !claimed || job.is_null() {
            continue; // the caller ran it, or took it back
        }
        // SAFETY: we claimed the outstanding job `ticket`, whose pointer the caller
        // stored before its Release store of `posted` (loaded above with Acquire); the
        // caller keeps the job alive until we store `finished` below.
        let job = unsafe { &*job }.job;
        if catch_unwind(AssertUnwindSafe(job)).is_err() {
            shared.panicked.store(ticket, Ordering::Release);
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

    /// Joins nested in `a` run while the helper is busy with the outer `b`: their
    /// halves fall to the caller then, and every job runs once, whether the helper
    /// claimed the outer job first or the caller took it back.
    #[test]
    fn nested_joins_share_the_work_and_run_every_job_once() {
        let Some(team) = team_or_single_core() else {
            return;
        };
        let runs = AtomicU64::new(0);
        for round in 0..500u64 {
            let outer_b_ran_on = std::sync::Mutex::new(None);
            let (inner_sum, outer_b) = team.join(
                || {
                    // Half of the rounds nest at once (the helper may not have claimed
                    // the outer job yet), the others after a pause.
                    if round % 2 == 1 {
                        let until =
                            std::time::Instant::now() + std::time::Duration::from_micros(50);
                        while std::time::Instant::now() < until {
                            std::hint::spin_loop();
                        }
                    }
                    (0..20u64)
                        .map(|k| {
                            let (x, y) = team.join(
                                || k,
                                || {
                                    runs.fetch_add(1, Ordering::Relaxed);
                                    // Nested on the helper: runs in turn, inline.
                                    team.join(|| 2 * k, || 3 * k)
                                },
                            );
                            x + y.0 + y.1
                        })
                        .sum::<u64>()
                },
                || {
                    *outer_b_ran_on.lock().unwrap() = Some(std::thread::current().id());
                    let (p, q) = team.join(|| round, || round + 1);
                    p + q
                },
            );
            assert_eq!(inner_sum, 6 * (0..20u64).sum::<u64>());
            assert_eq!(outer_b, 2 * round + 1);
            assert!(outer_b_ran_on.lock().unwrap().is_some());
        }
        assert_eq!(runs.load(Ordering::Relaxed), 500 * 20);
        // The team still works for plain joins.
        assert_eq!(team.join(|| 5, || 6), (5, 6));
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
