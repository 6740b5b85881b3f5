//! A lock-free single-producer single-consumer ring buffer (rtrb is the model and the benchmark).
//!
//! - [`ring`] makes a [`Producer`] and a [`Consumer`] sharing a fixed buffer allocated once.
//! - The read position (`head`) and the write position (`tail`) live on their own cache lines; each side keeps a
//!   cached copy of the other side's position and only reloads it (one `Acquire` load) when the cache says the
//!   ring is full (producer) or empty (consumer).
//! - [`Producer::push`] hands the item back when full ([`PushError::Full`]); [`Producer::push_slice`] and
//!   [`Consumer::pop_slice`] move `Copy` data in bulk (at most two `memcpy`s).
//! - [`Producer::is_abandoned`] / [`Consumer::is_abandoned`]: the other side has been dropped.
//!
//! Positions run in `0..2·capacity` so that "full" (distance = capacity) and "empty" (distance 0) differ.
//!
//! Verification: loom model tests in `tests/loom_ring.rs`
//! (`RUSTFLAGS="--cfg loom" LOOM_MAX_PREEMPTIONS=2 CARGO_TARGET_DIR=target/loom cargo test -p robodiag-ring
//! --release --test loom_ring`; a separate target dir because the cfg changes every crate), and the ring's tests
//! under Miri: `cargo +nightly miri test -p robodiag-ring --test ring` (and `--doc` for the example).
//!
//! ```
//! use robodiag_ring::{ring, PushError};
//! let (mut tx, mut rx) = ring::<f32>(4)?;
//! assert_eq!(tx.push_slice(&[1.0, 2.0, 3.0]), 3);
//! tx.push(4.0).unwrap();
//! assert_eq!(tx.push(5.0), Err(PushError::Full(5.0)));
//! let mut out = [0.0; 8];
//! assert_eq!(rx.pop_slice(&mut out), 4);
//! assert_eq!(&out[..4], &[1.0, 2.0, 3.0, 4.0]);
//! drop(tx);
//! assert!(rx.is_abandoned());
//! # Ok::<(), robodiag_ring::RingError>(())
//! ```

mod sync;

use core::mem::MaybeUninit;

use crate::sync::{Arc, AtomicBool, AtomicUsize, CachePadded, Ordering, UnsafeCell};

/// Errors from [`ring`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum RingError {
    /// Capacity 0, or so large that `2 · capacity` overflows.
    #[error("ring capacity {capacity} is invalid; expected 1..={max}")]
    Capacity {
        /// Requested capacity.
        capacity: usize,
        /// Largest allowed.
        max: usize,
    },
}

/// A failed push: the ring was full; the item comes back.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PushError<T> {
    /// The ring is full.
    #[error("ring is full")]
    Full(T),
}

/// A failed pop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PopError {
    /// The ring is empty.
    #[error("ring is empty")]
    Empty,
}

struct Shared<T> {
    head: CachePadded<AtomicUsize>,
    tail: CachePadded<AtomicUsize>,
    abandoned: CachePadded<AtomicBool>,
    cap: usize,
    buf: Box<[UnsafeCell<MaybeUninit<T>>]>,
}

// SAFETY: the slots are only touched by the one producer (between tail and head + cap) and the one consumer
// (between head and tail), with Release/Acquire on the positions ordering the accesses; values of `T` cross
// threads, hence `T: Send`.
unsafe impl<T: Send> Sync for Shared<T> {}
// SAFETY: as above; the shared buffer owns `T`s, moving it between threads moves `T`s.
unsafe impl<T: Send> Send for Shared<T> {}

impl<T> Shared<T> {
    #[inline]
    fn distance(&self, from: usize, to: usize) -> usize {
        if to >= from {
            to - from
        } else {
            to + 2 * self.cap - from
        }
    }
    #[inline]
    fn advance(&self, pos: usize, by: usize) -> usize {
        let p = pos + by;
        if p >= 2 * self.cap {
            p - 2 * self.cap
        } else {
            p
        }
    }
    #[inline]
    fn slot(&self, pos: usize) -> usize {
        if pos >= self.cap { pos - self.cap } else { pos }
    }
}

impl<T> Drop for Shared<T> {
    fn drop(&mut self) {
        // Both sides are gone: drop what is still queued.
        let mut head = self.head.load(Ordering::Relaxed);
        let tail = self.tail.load(Ordering::Relaxed);
        while head != tail {
            let s = self.slot(head);
            // SAFETY: slots between head and tail were written by the producer and not yet read; we have `&mut
            // self`, so no one else can touch them.
            self.buf[s].with_mut(|p| unsafe { (*p).assume_init_drop() });
            head = self.advance(head, 1);
        }
    }
}

/// The writing end.
pub struct Producer<T> {
    shared: Arc<Shared<T>>,
    tail: usize,
    head_cache: usize,
}

/// The reading end.
pub struct Consumer<T> {
    shared: Arc<Shared<T>>,
    head: usize,
    tail_cache: usize,
}

impl<T> core::fmt::Debug for Producer<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Producer")
            .field("capacity", &self.shared.cap)
            .finish()
    }
}
impl<T> core::fmt::Debug for Consumer<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Consumer")
            .field("capacity", &self.shared.cap)
            .finish()
    }
}

/// Makes a ring of `capacity` items (allocated once, here).
///
/// # Errors
///
/// [`RingError::Capacity`] for 0 or a capacity above `usize::MAX / 4`.
pub fn ring<T>(capacity: usize) -> Result<(Producer<T>, Consumer<T>), RingError> {
    let max = usize::MAX / 4;
    if capacity == 0 || capacity > max {
        return Err(RingError::Capacity { capacity, max });
    }
    let buf = (0..capacity)
        .map(|_| UnsafeCell::new(MaybeUninit::uninit()))
        .collect();
    let shared = Arc::new(Shared {
        head: CachePadded(AtomicUsize::new(0)),
        tail: CachePadded(AtomicUsize::new(0)),
        abandoned: CachePadded(AtomicBool::new(false)),
        cap: capacity,
        buf,
    });
    Ok((
        Producer {
            shared: shared.clone(),
            tail: 0,
            head_cache: 0,
        },
        Consumer {
            shared,
            head: 0,
            tail_cache: 0,
        },
    ))
}

impl<T> Producer<T> {
    /// The ring's capacity.
    pub fn capacity(&self) -> usize {
        self.shared.cap
    }

    /// Free slots right now (reloads the consumer's position).
    pub fn slots(&mut self) -> usize {
        self.head_cache = self.shared.head.load(Ordering::Acquire);
        self.shared.cap - self.shared.distance(self.head_cache, self.tail)
    }

    /// Free slots, reloading the consumer's position only when the cache shows fewer than `want`.
    #[inline]
    fn free(&mut self, want: usize) -> usize {
        let sh = &*self.shared;
        let mut free = sh.cap - sh.distance(self.head_cache, self.tail);
        if free < want {
            self.head_cache = sh.head.load(Ordering::Acquire);
            free = sh.cap - sh.distance(self.head_cache, self.tail);
        }
        free
    }

    /// Pushes one item, or hands it back in [`PushError::Full`].
    ///
    /// # Errors
    ///
    /// [`PushError::Full`] when the ring is full.
    #[inline]
    pub fn push(&mut self, value: T) -> Result<(), PushError<T>> {
        if self.free(1) == 0 {
            return Err(PushError::Full(value));
        }
        let sh = &*self.shared;
        let s = sh.slot(self.tail);
        // SAFETY: slot `s` is between tail and head + cap, so the consumer does not read it until we publish the
        // new tail below (Release), and it holds no live value (it was read, or never written).
        sh.buf[s].with_mut(|p| unsafe { (*p).write(value) });
        self.tail = sh.advance(self.tail, 1);
        sh.tail.store(self.tail, Ordering::Release);
        Ok(())
    }

    /// Whether the consumer has been dropped.
    pub fn is_abandoned(&self) -> bool {
        self.shared.abandoned.load(Ordering::Acquire)
    }
}

impl<T: Copy> Producer<T> {
    /// Pushes as many items of `src` as fit (in order) and returns how many. Never blocks, never allocates.
    #[inline]
    pub fn push_slice(&mut self, src: &[T]) -> usize {
        let k = self.free(src.len()).min(src.len());
        if k == 0 {
            return 0;
        }
        let sh = &*self.shared;
        let s = sh.slot(self.tail);
        let first = k.min(sh.cap - s);
        copy_in(&sh.buf[s..s + first], &src[..first]);
        copy_in(&sh.buf[..k - first], &src[first..k]);
        self.tail = sh.advance(self.tail, k);
        sh.tail.store(self.tail, Ordering::Release);
        k
    }
}

impl<T> Consumer<T> {
    /// The ring's capacity.
    pub fn capacity(&self) -> usize {
        self.shared.cap
    }

    /// Items available right now (reloads the producer's position).
    pub fn slots(&mut self) -> usize {
        self.tail_cache = self.shared.tail.load(Ordering::Acquire);
        self.shared.distance(self.head, self.tail_cache)
    }

    #[inline]
    fn available(&mut self, want: usize) -> usize {
        let sh = &*self.shared;
        let mut n = sh.distance(self.head, self.tail_cache);
        if n < want {
            self.tail_cache = sh.tail.load(Ordering::Acquire);
            n = sh.distance(self.head, self.tail_cache);
        }
        n
    }

    /// Pops one item.
    ///
    /// # Errors
    ///
    /// [`PopError::Empty`] when nothing is queued.
    #[inline]
    pub fn pop(&mut self) -> Result<T, PopError> {
        if self.available(1) == 0 {
            return Err(PopError::Empty);
        }
        let sh = &*self.shared;
        let s = sh.slot(self.head);
        // SAFETY: slot `s` is between head and tail: the producer wrote it before publishing tail (we loaded tail
        // with Acquire), and will not write it again until we publish the new head below.
        let v = sh.buf[s].with(|p| unsafe { (*p).assume_init_read() });
        self.head = sh.advance(self.head, 1);
        sh.head.store(self.head, Ordering::Release);
        Ok(v)
    }

    /// Whether the producer has been dropped (items may still be queued).
    pub fn is_abandoned(&self) -> bool {
        self.shared.abandoned.load(Ordering::Acquire)
    }
}

impl<T: Copy> Consumer<T> {
    /// Pops up to `dst.len()` items into `dst` (in order) and returns how many. Never blocks, never allocates.
    #[inline]
    pub fn pop_slice(&mut self, dst: &mut [T]) -> usize {
        let k = self.available(dst.len()).min(dst.len());
        if k == 0 {
            return 0;
        }
        let sh = &*self.shared;
        let s = sh.slot(self.head);
        let first = k.min(sh.cap - s);
        copy_out(&sh.buf[s..s + first], &mut dst[..first]);
        copy_out(&sh.buf[..k - first], &mut dst[first..k]);
        self.head = sh.advance(self.head, k);
        sh.head.store(self.head, Ordering::Release);
        k
    }
}

impl<T> Drop for Producer<T> {
    fn drop(&mut self) {
        self.shared.abandoned.store(true, Ordering::Release);
    }
}

impl<T> Drop for Consumer<T> {
    fn drop(&mut self) {
        self.shared.abandoned.store(true, Ordering::Release);
    }
}

/// Copies `src` into the (free, producer-owned) `slots`.
#[inline]
fn copy_in<T: Copy>(slots: &[UnsafeCell<MaybeUninit<T>>], src: &[T]) {
    debug_assert_eq!(slots.len(), src.len());
    #[cfg(not(loom))]
    {
        if slots.is_empty() {
            return;
        }
        // The pointer comes from the whole slice (so its provenance covers every slot) and points into
        // `UnsafeCell`s, which permits writing through a shared borrow.
        let dst = slots.as_ptr().cast::<T>().cast_mut();
        // SAFETY: `UnsafeCell<MaybeUninit<T>>` (ours is `repr(transparent)` over core's) has the layout of `T`, so
        // the slots are `slots.len()` contiguous `T`s; the producer owns them exclusively until it publishes the
        // tail; `src` is a distinct borrow, so the regions do not overlap.
        unsafe { core::ptr::copy_nonoverlapping(src.as_ptr(), dst, src.len()) };
    }
    #[cfg(loom)]
    for (slot, &v) in slots.iter().zip(src) {
        // SAFETY: as above, one slot at a time (so loom sees every access).
        slot.with_mut(|p| unsafe { (*p).write(v) });
    }
}

/// Copies the (filled, consumer-owned) `slots` into `dst`.
#[inline]
fn copy_out<T: Copy>(slots: &[UnsafeCell<MaybeUninit<T>>], dst: &mut [T]) {
    debug_assert_eq!(slots.len(), dst.len());
    #[cfg(not(loom))]
    {
        if slots.is_empty() {
            return;
        }
        let src = slots.as_ptr().cast::<T>();
        // SAFETY: the slots are contiguous initialised `T`s (written before the tail we acquired), owned by the
        // consumer until it publishes the head; `dst` is a distinct exclusive borrow.
        unsafe { core::ptr::copy_nonoverlapping(src, dst.as_mut_ptr(), dst.len()) };
    }
    #[cfg(loom)]
    for (slot, d) in slots.iter().zip(dst) {
        // SAFETY: as above, one slot at a time.
        *d = slot.with(|p| unsafe { (*p).assume_init_read() });
    }
}
