//! A small persistent thread pool for the update's fine-grained parallel phases.
//!
//! Why not rayon: one minibatch of the default configuration is about 75 us of work on
//! one core, split into four parallel phases. A phase must start and end in well under a
//! microsecond for two threads to pay off, and rayon's `broadcast` and `scope` wake
//! sleeping workers through its job queues and latches. This pool keeps its workers
//! spinning on one shared counter for a short while after each phase (then parks them, so
//! that an idle run does not burn a core), and the caller takes part in every phase.
//! Each phase has a fixed number of parts that any thread may claim: on a machine shared
//! with other work, a worker that is not scheduled holds up no part it has not taken. `trainer bench` measures both ([`Pool::run`] against rayon's `broadcast`).
//!
//! Determinism does not depend on the pool: every phase splits its work by outputs (see
//! [`part`]), each output computed by one thread exactly as one thread computes it, so
//! the bits do not depend on the number of threads or on their timing.

use std::marker::PhantomData;
use std::ops::Range;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long an idle worker spins for the next phase before it parks: longer than the
/// serial parts of a minibatch (gathering, losses, the gradient norm), much shorter than
/// a rollout.
const SPIN: Duration = Duration::from_micros(100);

/// The job of one phase: a reference to the caller's closure, lifetime erased (see
/// [`Pool::run`] for why that is sound).
type Job = &'static (dyn Fn(usize) + Sync);

struct Shared {
    /// The current phase in the high 32 bits, its next unclaimed part in the low 32.
    /// Only the caller changes the phase; anyone claims parts.
    claim: AtomicU64,
    /// The current phase's job: a pointer to a [`Job`] on the caller's stack.
    job: AtomicPtr<Job>,
    /// Parts of the current phase finished.
    done: AtomicUsize,
    /// Parts of every phase (the pool's threads).
    parts: usize,
    /// A part's job panicked in the current phase.
    panicked: AtomicBool,
    shutdown: AtomicBool,
    /// Parked workers (guards the wake-up against a lost notification).
    sleepers: Mutex<usize>,
    wake: Condvar,
}

const PART_MASK: u64 = 0xffff_ffff;

impl Shared {
    /// Claims the next part of phase `phase`: its index and the phase's job, or `None`
    /// when the phase has moved on or every part is taken.
    fn claim(&self, phase: u64) -> Option<(usize, *mut Job)> {
        let mut cur = self.claim.load(Ordering::Acquire);
        loop {
            let next = (cur & PART_MASK) as usize;
            if cur >> 32 != phase || next >= self.parts {
                return None;
            }
            // Read before the claim: a successful claim proves the phase, and so this
            // job, was still current (the caller swaps jobs only after every part is
            // done, and this part was not yet claimed).
            let job = self.job.load(Ordering::Acquire);
            match self.claim.compare_exchange_weak(
                cur,
                cur + 1,
                Ordering::AcqRel,
                Ordering::Acquire,
            ) {
                Ok(_) => return Some((next, job)),
                Err(c) => cur = c,
            }
        }
    }

    /// Runs every part of `phase` that is still unclaimed.
    fn work(&self, phase: u64) {
        while let Some((part, job)) = self.claim(phase) {
            // SAFETY: the caller keeps the job alive until every part is done, and this
            // part is not done yet (see `claim` and `Pool::run`).
            let job: Job = unsafe { *job };
            if catch_unwind(AssertUnwindSafe(|| job(part))).is_err() {
                self.panicked.store(true, Ordering::Relaxed);
            }
            self.done.fetch_add(1, Ordering::Release);
        }
    }

    fn wake_all(&self) {
        let sleepers = self.sleepers.lock().unwrap_or_else(|e| e.into_inner());
        if *sleepers > 0 {
            self.wake.notify_all();
        }
    }
}

/// A pool of `threads - 1` workers; the caller takes part in every phase.
pub struct Pool {
    threads: usize,
    shared: Arc<Shared>,
    workers: Vec<JoinHandle<()>>,
}

impl std::fmt::Debug for Pool {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pool")
            .field("threads", &self.threads)
            .finish()
    }
}

impl Default for Pool {
    /// One thread: no workers, every phase runs on the caller.
    fn default() -> Self {
        Pool::new(1)
    }
}

impl Clone for Pool {
    /// A new pool of the same size (the workers belong to one pool).
    fn clone(&self) -> Self {
        Pool::new(self.threads)
    }
}

impl Pool {
    /// A pool of `threads` threads in all (the caller and `threads - 1` workers); 0 counts
    /// as 1. Every phase has `threads` parts, whoever runs them.
    pub fn new(threads: usize) -> Self {
        let threads = threads.clamp(1, PART_MASK as usize);
        let shared = Arc::new(Shared {
            claim: AtomicU64::new(threads as u64),
            job: AtomicPtr::new(std::ptr::null_mut()),
            done: AtomicUsize::new(0),
            parts: threads,
            panicked: AtomicBool::new(false),
            shutdown: AtomicBool::new(false),
            sleepers: Mutex::new(0),
            wake: Condvar::new(),
        });
        // A worker that cannot be spawned only means that the others (and the caller)
        // run more of the parts.
        let workers = (1..threads)
            .filter_map(|index| {
                let s = Arc::clone(&shared);
                std::thread::Builder::new()
                    .name(format!("swarmnav-pool-{index}"))
                    .spawn(move || worker(&s))
                    .ok()
            })
            .collect();
        Pool {
            threads,
            shared,
            workers,
        }
    }

    /// Parts of every phase: the threads of the pool, the caller included.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// Runs `f(t)` for every part `t` in `0..threads()` and returns when all have
    /// returned. Parts are claimed by whichever thread comes first, the caller included,
    /// so a worker that the machine has not scheduled delays nothing but the part it
    /// took. A panic in any part is raised here.
    pub fn run<F: Fn(usize) + Sync>(&mut self, f: F) {
        if self.threads == 1 {
            f(0);
            return;
        }
        let s = &*self.shared;
        let f_ref: &(dyn Fn(usize) + Sync) = &f;
        // SAFETY: only the lifetime is changed. A part's job is dereferenced only by the
        // thread that claimed the part, before it counts the part done, and this
        // function does not return (nor unwind: every part's panic is caught) before
        // every part is done, so `f` outlives every use. `&mut self` rules out a second
        // phase starting from inside `f`.
        let job: Job = unsafe { std::mem::transmute::<&(dyn Fn(usize) + Sync), Job>(f_ref) };
        let job_ptr = &job as *const Job as *mut Job;
        let phase = (s.claim.load(Ordering::Relaxed) >> 32) + 1;
        s.job.store(job_ptr, Ordering::Relaxed);
        s.panicked.store(false, Ordering::Relaxed);
        s.done.store(0, Ordering::Relaxed);
        // Publishes the job, the reset counters and the phase together.
        s.claim.store(phase << 32, Ordering::Release);
        s.wake_all();
        s.work(phase);
        let mut spins = 0u32;
        while s.done.load(Ordering::Acquire) != s.parts {
            spins = spins.saturating_add(1);
            if spins < 1 << 12 {
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
        s.job.store(std::ptr::null_mut(), Ordering::Relaxed);
        if s.panicked.load(Ordering::Acquire) {
            panic!("a part of a phase of the update's pool panicked");
        }
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        let s = &*self.shared;
        s.shutdown.store(true, Ordering::Relaxed);
        // A new phase with no part to claim wakes every worker, which then sees shutdown.
        let phase = (s.claim.load(Ordering::Relaxed) >> 32) + 1;
        s.claim
            .store((phase << 32) | s.parts as u64, Ordering::Release);
        {
            let _sleepers = s.sleepers.lock().unwrap_or_else(|e| e.into_inner());
            s.wake.notify_all();
        }
        for w in self.workers.drain(..) {
            let _ = w.join();
        }
    }
}

/// A worker's loop: wait for a new phase (spin, then park), run the parts still
/// unclaimed.
fn worker(s: &Shared) {
    let mut seen = 0u64;
    loop {
        let start = Instant::now();
        let mut spins = 0u32;
        loop {
            let phase = s.claim.load(Ordering::Acquire) >> 32;
            if phase != seen {
                seen = phase;
                break;
            }
            spins = spins.wrapping_add(1);
            if !spins.is_multiple_of(64) || start.elapsed() < SPIN {
                std::hint::spin_loop();
                continue;
            }
            let mut sleepers = s.sleepers.lock().unwrap_or_else(|e| e.into_inner());
            *sleepers += 1;
            while s.claim.load(Ordering::Acquire) >> 32 == seen {
                sleepers = s.wake.wait(sleepers).unwrap_or_else(|e| e.into_inner());
            }
            *sleepers -= 1;
            seen = s.claim.load(Ordering::Acquire) >> 32;
            break;
        }
        if s.shutdown.load(Ordering::Relaxed) {
            return;
        }
        s.work(seen);
    }
}

/// Part `t` of `0..n` split into `parts` contiguous ranges whose sizes differ by at most
/// one. The ranges of distinct `t` are disjoint and together cover `0..n`.
pub fn part(n: usize, parts: usize, t: usize) -> Range<usize> {
    let parts = parts.max(1);
    let t = t.min(parts);
    (n * t / parts)..(n * (t + 1).min(parts) / parts)
}

/// A mutable slice shared by the threads of one [`Pool::run`] phase, each writing its own
/// disjoint range (as [`part`] gives them) and none reading what another writes in the
/// same phase.
pub(crate) struct SharedSlice<'a, T> {
    ptr: *mut T,
    len: usize,
    _borrow: PhantomData<&'a mut [T]>,
}

// SAFETY: the slice is only reached through `range_mut` and `get`, whose contracts rule
// out concurrent conflicting access; T: Send + Sync makes handing elements across threads
// sound.
unsafe impl<T: Send + Sync> Sync for SharedSlice<'_, T> {}
unsafe impl<T: Send + Sync> Send for SharedSlice<'_, T> {}

impl<'a, T> SharedSlice<'a, T> {
    /// Shares `slice` for the duration of its borrow.
    pub(crate) fn new(slice: &'a mut [T]) -> Self {
        SharedSlice {
            ptr: slice.as_mut_ptr(),
            len: slice.len(),
            _borrow: PhantomData,
        }
    }

    /// Length of the whole slice.
    pub(crate) fn len(&self) -> usize {
        self.len
    }

    /// The elements `r` (clamped to the slice), mutable.
    ///
    /// # Safety
    /// No other reference to any element of `r` may exist while the result lives: within
    /// one phase, the threads must ask for disjoint ranges and not [`SharedSlice::get`]
    /// them.
    #[allow(clippy::mut_from_ref)]
    pub(crate) unsafe fn range_mut(&self, r: Range<usize>) -> &mut [T] {
        let end = r.end.min(self.len);
        let start = r.start.min(end);
        // SAFETY: in bounds, and exclusive by the caller's contract.
        unsafe { std::slice::from_raw_parts_mut(self.ptr.add(start), end - start) }
    }

    /// The elements `r` (clamped to the slice), read-only.
    ///
    /// # Safety
    /// No thread may write any element of `r` while the result lives.
    pub(crate) unsafe fn range(&self, r: Range<usize>) -> &[T] {
        let end = r.end.min(self.len);
        let start = r.start.min(end);
        // SAFETY: in bounds, and not written concurrently by the caller's contract.
        unsafe { std::slice::from_raw_parts(self.ptr.add(start), end - start) }
    }

    /// The whole slice, read-only.
    ///
    /// # Safety
    /// No thread may write any element while the result lives (for instance: read in a
    /// phase what earlier phases wrote).
    pub(crate) unsafe fn get(&self) -> &[T] {
        // SAFETY: in bounds, and not written concurrently by the caller's contract.
        unsafe { std::slice::from_raw_parts(self.ptr, self.len) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_are_disjoint_and_cover_the_range() {
        for n in [0usize, 1, 2, 7, 64, 65, 2048] {
            for parts in 1..=5 {
                let mut next = 0;
                for t in 0..parts {
                    let r = part(n, parts, t);
                    assert_eq!(r.start, next, "n={n} parts={parts} t={t}");
                    assert!(r.len() <= n / parts + 1);
                    next = r.end;
                }
                assert_eq!(next, n);
            }
        }
        assert_eq!(part(10, 3, 0), 0..3);
        assert_eq!(part(10, 3, 1), 3..6);
        assert_eq!(part(10, 3, 2), 6..10);
    }

    #[test]
    fn every_part_of_every_phase_runs_once() {
        for threads in 1..=4 {
            let mut pool = Pool::new(threads);
            assert_eq!(pool.threads(), threads);
            let mut out = vec![0u64; 1000];
            for phase in 1..=200u64 {
                let shared = SharedSlice::new(&mut out);
                let nt = pool.threads();
                pool.run(|t| {
                    // SAFETY: part(.., t) ranges are disjoint.
                    let mine = unsafe { shared.range_mut(part(shared.len(), nt, t)) };
                    for v in mine {
                        *v += phase;
                    }
                });
                if phase % 50 == 0 {
                    // Let the workers park, then wake them again.
                    std::thread::sleep(Duration::from_millis(1));
                }
            }
            assert!(out.iter().all(|v| *v == 200 * 201 / 2), "{threads} threads");
        }
    }

    #[test]
    fn a_panicking_job_is_reported_to_the_caller_and_the_pool_still_works() {
        let mut pool = Pool::new(3);
        let caught = catch_unwind(AssertUnwindSafe(|| {
            pool.run(|t| {
                if t == 2 {
                    panic!("boom");
                }
            })
        }));
        assert!(caught.is_err());
        let count = AtomicUsize::new(0);
        pool.run(|_| {
            count.fetch_add(1, Ordering::Relaxed);
        });
        assert_eq!(count.load(Ordering::Relaxed), 3);
    }
}
