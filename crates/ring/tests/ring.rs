//! SPSC ring: single-thread semantics, wrap-around, drops, and a two-thread stress run (small under Miri).

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use robodiag_ring::{PopError, PushError, RingError, ring};

#[test]
fn capacity_errors() {
    assert!(matches!(
        ring::<u8>(0),
        Err(RingError::Capacity { capacity: 0, .. })
    ));
    assert!(ring::<u8>(usize::MAX).is_err());
}

#[test]
fn push_pop_and_full_hands_item_back() {
    let (mut tx, mut rx) = ring::<u32>(3).unwrap();
    assert_eq!(rx.pop(), Err(PopError::Empty));
    for round in 0..10u32 {
        for i in 0..3 {
            tx.push(round * 10 + i).unwrap();
        }
        assert_eq!(tx.push(99), Err(PushError::Full(99)));
        assert_eq!(tx.slots(), 0);
        assert_eq!(rx.slots(), 3);
        for i in 0..3 {
            assert_eq!(rx.pop(), Ok(round * 10 + i));
        }
        assert_eq!(rx.pop(), Err(PopError::Empty));
    }
}

#[test]
fn slices_wrap_around_in_order() {
    let (mut tx, mut rx) = ring::<f32>(7).unwrap();
    let mut next_in = 0u32;
    let mut next_out = 0u32;
    let mut buf = [0f32; 5];
    for step in 0..200 {
        let k = 1 + step % 5;
        let src: Vec<f32> = (0..k).map(|i| (next_in + i as u32) as f32).collect();
        let pushed = tx.push_slice(&src);
        next_in += pushed as u32;
        let want = 1 + (step * 3) % 5;
        let got = rx.pop_slice(&mut buf[..want]);
        for v in &buf[..got] {
            assert_eq!(*v, next_out as f32);
            next_out += 1;
        }
    }
    // Drain.
    while let Ok(v) = rx.pop() {
        assert_eq!(v, next_out as f32);
        next_out += 1;
    }
    assert_eq!(next_in, next_out);
    assert_eq!(tx.push_slice(&[]), 0);
}

#[test]
fn abandonment_and_drops_of_queued_items() {
    let drops = Arc::new(AtomicUsize::new(0));
    struct D(Arc<AtomicUsize>);
    impl Drop for D {
        fn drop(&mut self) {
            self.0.fetch_add(1, Ordering::SeqCst);
        }
    }
    let (mut tx, mut rx) = ring::<D>(4).unwrap();
    for _ in 0..3 {
        assert!(tx.push(D(drops.clone())).is_ok());
    }
    drop(rx.pop().unwrap());
    assert_eq!(drops.load(Ordering::SeqCst), 1);
    assert!(!tx.is_abandoned() && !rx.is_abandoned());
    drop(rx);
    assert!(tx.is_abandoned());
    drop(tx);
    assert_eq!(
        drops.load(Ordering::SeqCst),
        3,
        "queued items are dropped with the ring"
    );
}

#[test]
fn two_threads_stream_in_order() {
    let n: u64 = if cfg!(miri) { 500 } else { 200_000 };
    let (mut tx, mut rx) = ring::<u64>(64).unwrap();
    let producer = std::thread::spawn(move || {
        let mut i = 0;
        let mut chunk = [0u64; 13];
        while i < n {
            let k = chunk.len().min((n - i) as usize);
            for (j, c) in chunk[..k].iter_mut().enumerate() {
                *c = i + j as u64;
            }
            let mut sent = 0;
            while sent < k {
                let p = tx.push_slice(&chunk[sent..k]);
                sent += p;
                if p == 0 {
                    std::thread::yield_now();
                }
            }
            i += k as u64;
        }
    });
    let mut expect = 0;
    let mut buf = [0u64; 29];
    while expect < n {
        let k = rx.pop_slice(&mut buf);
        if k == 0 {
            if rx.is_abandoned() && rx.slots() == 0 {
                break;
            }
            std::thread::yield_now();
        }
        for &v in &buf[..k] {
            assert_eq!(v, expect);
            expect += 1;
        }
    }
    producer.join().unwrap();
    assert_eq!(expect, n);
}
