//! Two lanes of work for one measurement: the calling thread and one worker thread started once
//! and kept for the life of the chain. [`Lanes::join`] runs two closures side by side and returns
//! when both are done, like `std::thread::scope` with two threads, but without starting a thread
//! (or allocating) per call: the device loop stays allocation-free.
//!
//! With one lane (a board capped to one thread) `join` runs the two closures one after the other
//! on the caller: same code, same results.
//!
//! The three `unsafe` blocks below are the price of handing a borrowed closure to a thread that
//! outlives it; each has its SAFETY argument, and all three rest on one invariant: `join` does
//! not return or unwind before the worker has reported `done`. The safe equivalent,
//! `std::thread::scope` with one spawned thread per call, costs 4 Rust heap allocations and about
//! 75 µs per call here (against none and 4–23 µs for this; a 20,000-call loop on the shared
//! 2-core machine), and the device loop's zero-allocation test would fail.

use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;

/// A job handed to the worker: a closure on the caller's stack, valid until `join` returns.
struct Job(*mut (dyn FnMut() + Send + 'static));

// SAFETY: the pointee is `Send` (the bound on `join`'s closure); the pointer itself is only
// dereferenced by the worker while `join`, which owns the closure, waits for it.
unsafe impl Send for Job {}

#[derive(Default)]
struct State {
    job: Option<Job>,
    done: bool,
    panicked: bool,
    quit: bool,
}

#[derive(Default)]
struct Shared {
    state: Mutex<State>,
    wake: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        // The lock is never held while user code runs, so it cannot be poisoned by a job's panic.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The worker lane (if any) of a chain.
pub struct Lanes {
    worker: Option<(Arc<Shared>, JoinHandle<()>)>,
}

impl Lanes {
    /// `n` lanes: 2 starts the worker thread, anything else runs everything on the caller.
    /// A worker that cannot be started leaves one lane (logged).
    pub fn new(n: usize) -> Lanes {
        if n < 2 {
            return Lanes { worker: None };
        }
        let shared = Arc::new(Shared::default());
        let theirs = Arc::clone(&shared);
        match std::thread::Builder::new().name("icesight-lane".into()).spawn(move || work(&theirs)) {
            Ok(handle) => Lanes { worker: Some((shared, handle)) },
            Err(e) => {
                tracing::warn!("second lane not started ({e}): measuring on one thread");
                Lanes { worker: None }
            }
        }
    }

    /// Lanes for a thread cap as the board's `opencv_threads` gives it: 2 for a cap of 2 or
    /// more, or for -1 (all cores) on a machine with at least two; else 1.
    pub fn for_threads(threads: i32) -> usize {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        match threads {
            n if n >= 2 => 2,
            -1 if cores >= 2 => 2,
            _ => 1,
        }
    }

    /// Lanes running (1 or 2).
    pub fn count(&self) -> usize {
        if self.worker.is_some() {
            2
        } else {
            1
        }
    }

    /// Runs `a` on the worker and `b` on the calling thread, returning `b`'s result once both
    /// have finished. A panic in either is re-raised here after both are done.
    pub fn join<A, B, R>(&self, a: A, b: B) -> R
    where
        A: FnOnce() + Send,
        B: FnOnce() -> R,
    {
        let Some((shared, _)) = &self.worker else {
            a();
            return b();
        };
        let mut a = Some(a);
        let mut call = move || {
            if let Some(a) = a.take() {
                a()
            }
        };
        let job: &mut (dyn FnMut() + Send + '_) = &mut call;
        // SAFETY: only the lifetime is erased. The worker calls the job and reports `done`; this
        // function does not return (nor unwind: `b` runs under catch_unwind) before it has seen
        // `done`, so `call` outlives every use of the pointer.
        let job: *mut (dyn FnMut() + Send + 'static) = unsafe { std::mem::transmute(job) };
        {
            let mut s = shared.lock();
            s.job = Some(Job(job));
            s.done = false;
            s.panicked = false;
        }
        shared.wake.notify_all();
        let ours = catch_unwind(AssertUnwindSafe(b));
        let mut s = shared.lock();
        while !s.done {
            s = shared.wake.wait(s).unwrap_or_else(|e| e.into_inner());
        }
        let theirs_panicked = s.panicked;
        drop(s);
        match ours {
            Err(payload) => resume_unwind(payload),
            // The worker's panic, carried to the caller as `std::thread::scope` would carry it:
            // a bug in the chain, not an input (inputs are errors there).
            #[allow(clippy::panic)]
            Ok(_) if theirs_panicked => panic!("the worker lane panicked"),
            Ok(r) => r,
        }
    }
}

impl Drop for Lanes {
    fn drop(&mut self) {
        if let Some((shared, handle)) = self.worker.take() {
            shared.lock().quit = true;
            shared.wake.notify_all();
            let _ = handle.join();
        }
    }
}

fn work(shared: &Shared) {
    loop {
        let mut s = shared.lock();
        let job = loop {
            if s.quit {
                return;
            }
            if let Some(job) = s.job.take() {
                break job;
            }
            s = shared.wake.wait(s).unwrap_or_else(|e| e.into_inner());
        };
        drop(s);
        // SAFETY: `job.0` points at `join`'s closure, which is `Send` and stays alive (on the
        // stack of `join`, which waits for `done`, even when its own closure panics) until
        // `done` is reported below; nothing else calls it meanwhile (the job was taken out of
        // the state under the lock, once).
        let panicked = catch_unwind(AssertUnwindSafe(|| unsafe { (*job.0)() })).is_err();
        let mut s = shared.lock();
        s.done = true;
        s.panicked = panicked;
        drop(s);
        shared.wake.notify_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn both_closures_run_side_by_side_and_borrow_the_callers_data() {
        for n in [1, 2] {
            let lanes = Lanes::new(n);
            assert_eq!(lanes.count(), n);
            let (mut left, mut right) = (vec![0u32; 1000], vec![0u32; 1000]);
            for round in 0..50u32 {
                let r = lanes.join(|| left.iter_mut().for_each(|v| *v += round), || {
                    right.iter_mut().for_each(|v| *v += 2 * round);
                    round
                });
                assert_eq!(r, round);
            }
            assert!(left.iter().all(|&v| v == 1225) && right.iter().all(|&v| v == 2450));
        }
    }

    #[test]
    fn the_worker_is_another_thread_and_both_run_at_once() {
        let lanes = Lanes::new(2);
        let here = std::thread::current().id();
        let (mut there, meet) = (None, AtomicUsize::new(0));
        // Each side waits for the other to arrive: only concurrent execution gets past this.
        let rendezvous = || {
            meet.fetch_add(1, Ordering::SeqCst);
            let t = std::time::Instant::now();
            while meet.load(Ordering::SeqCst) < 2 {
                assert!(t.elapsed().as_secs() < 10, "the lanes did not run at the same time");
                std::hint::spin_loop();
            }
        };
        lanes.join(|| {
            there = Some(std::thread::current().id());
            rendezvous()
        }, rendezvous);
        assert!(there.is_some_and(|t| t != here));
    }

    #[test]
    fn a_panic_on_either_lane_reaches_the_caller_after_both_finished() {
        let lanes = Lanes::new(2);
        let finished = AtomicUsize::new(0);
        let r = catch_unwind(AssertUnwindSafe(|| lanes.join(|| panic!("worker"), || finished.fetch_add(1, Ordering::SeqCst))));
        assert!(r.is_err());
        let r = catch_unwind(AssertUnwindSafe(|| {
            lanes.join(
                || {
                    std::thread::sleep(std::time::Duration::from_millis(50));
                    finished.fetch_add(1, Ordering::SeqCst);
                },
                || panic!("caller"),
            )
        }));
        assert!(r.is_err());
        assert_eq!(finished.load(Ordering::SeqCst), 2, "join returned before the worker finished");
        // The lanes still work afterwards.
        assert_eq!(lanes.join(|| (), || 7), 7);
    }
}
