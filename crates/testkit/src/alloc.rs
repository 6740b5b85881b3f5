//! A counting global allocator for the tests that prove a hot call allocates nothing.
//!
//! Install [`CountingAllocator`] as the test binary's global allocator, then compare
//! [`allocations`] before and after the call, or wrap the call in [`count`]. The count is per
//! thread: the test harness's main thread allocates when it starts waiting for a slow test (on a
//! loaded machine), and a global count would see that.
//!
//! A test of several threads it does not own (the daemon's ingest and worker) counts every thread
//! instead, between [`count_all_threads`]`(true)` and `(false)`, read with [`all_thread_allocations`];
//! such a test needs a test binary of its own, or the harness's other tests are counted too.
//!
//! ```
//! use robodiag_testkit::{CountingAllocator, count};
//!
//! #[global_allocator]
//! static GLOBAL: CountingAllocator = CountingAllocator;
//!
//! let mut buf = vec![0.0_f64; 16];
//! let ((), n) = count(|| buf.iter_mut().for_each(|x| *x += 1.0));
//! assert_eq!(n, 0);
//! let (v, n) = count(|| vec![1u8; 64]);
//! assert_eq!((v.len(), n), (64, 1));
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

thread_local! {
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}

static ALL_THREADS_ON: AtomicBool = AtomicBool::new(false);
static ALL_THREADS: AtomicU64 = AtomicU64::new(0);

fn bump() {
    // `try_with`: the slot may be gone while a thread is being torn down.
    let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
    if ALL_THREADS_ON.load(Ordering::Relaxed) {
        ALL_THREADS.fetch_add(1, Ordering::Relaxed);
    }
}

/// Starts (`true`) or stops (`false`) counting the allocations of every thread of the process.
pub fn count_all_threads(on: bool) {
    ALL_THREADS_ON.store(on, Ordering::SeqCst);
}

/// Allocations of every thread made while [`count_all_threads`] was on.
pub fn all_thread_allocations() -> u64 {
    ALL_THREADS.load(Ordering::SeqCst)
}

/// The system allocator, counting every `alloc`, `alloc_zeroed` and `realloc` of the calling thread.
#[derive(Debug, Clone, Copy, Default)]
pub struct CountingAllocator;

// SAFETY: every call forwards to the system allocator with the caller's arguments unchanged; the
// only additions are a thread-local counter, which allocates nothing (a `const` initialised `Cell`),
// and a process-wide atomic counter.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        bump();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        bump();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        bump();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Allocations made by the calling thread so far (0 unless [`CountingAllocator`] is the global
/// allocator).
pub fn allocations() -> usize {
    ALLOCS.with(Cell::get)
}

/// Runs `f` and returns its result with the number of allocations it made on this thread.
pub fn count<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let before = allocations();
    let r = f();
    (r, allocations() - before)
}
