//! Loom model tests of the SPSC ring. Run with
//! `RUSTFLAGS="--cfg loom" LOOM_MAX_PREEMPTIONS=2 CARGO_TARGET_DIR=target/loom cargo test -p robodiag-ring --release
//! --test loom_ring`.
//! Without `--cfg loom` this file is empty.
#![cfg(loom)]

use loom::thread;
use robodiag_ring::ring;

#[test]
fn single_items_arrive_in_order() {
    loom::model(|| {
        let (mut tx, mut rx) = ring::<u32>(2).unwrap();
        let t = thread::spawn(move || {
            let mut i = 0;
            while i < 3 {
                if tx.push(i).is_ok() {
                    i += 1;
                } else {
                    thread::yield_now();
                }
            }
        });
        let mut next = 0;
        while next < 3 {
            match rx.pop() {
                Ok(v) => {
                    assert_eq!(v, next);
                    next += 1;
                }
                Err(_) => thread::yield_now(),
            }
        }
        t.join().unwrap();
    });
}

#[test]
fn slices_wrap_and_arrive_in_order() {
    loom::model(|| {
        let (mut tx, mut rx) = ring::<u8>(3).unwrap();
        let t = thread::spawn(move || {
            let data = [1u8, 2, 3, 4];
            let mut sent = 0;
            while sent < data.len() {
                let k = tx.push_slice(&data[sent..(sent + 2).min(4)]);
                if k == 0 {
                    thread::yield_now();
                }
                sent += k;
            }
        });
        let mut got = Vec::new();
        let mut buf = [0u8; 2];
        while got.len() < 4 {
            let k = rx.pop_slice(&mut buf);
            if k == 0 {
                thread::yield_now();
            }
            got.extend_from_slice(&buf[..k]);
        }
        assert_eq!(got, [1, 2, 3, 4]);
        t.join().unwrap();
    });
}

#[test]
fn abandonment_is_seen_after_the_last_item() {
    loom::model(|| {
        let (mut tx, mut rx) = ring::<u32>(2).unwrap();
        let t = thread::spawn(move || {
            tx.push(7).unwrap();
            drop(tx);
        });
        loop {
            if let Ok(v) = rx.pop() {
                assert_eq!(v, 7);
                break;
            }
            if rx.is_abandoned() {
                // Abandonment is published after the push (Release/Acquire), so the item must be there.
                assert_eq!(rx.pop(), Ok(7));
                break;
            }
            thread::yield_now();
        }
        t.join().unwrap();
    });
}
