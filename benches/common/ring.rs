//! The ring workload both `ring` (criterion) and `compare` (bench/compare) time: a producer thread pushes f32
//! slices of `chunk` samples through a 16384-slot ring, the consumer pops them in the same slice size,
//! [`TOTAL`] samples per call — robodiag's ring and `rtrb` on the same workload.

use rtrb::chunks::ChunkError;

/// Samples moved per call (1 Mi).
pub const TOTAL: usize = 1 << 20;
/// Ring capacity in slots.
pub const CAP: usize = 16384;

/// robodiag's ring: `TOTAL` samples through it in slices of `chunk`.
pub fn ours(chunk: usize) {
    let (mut tx, mut rx) = robodiag_ring::ring::<f32>(CAP).unwrap();
    let t = std::thread::spawn(move || {
        let src = vec![1.0f32; chunk];
        let mut sent = 0;
        while sent < TOTAL {
            let mut off = 0;
            while off < chunk {
                let k = tx.push_slice(&src[off..]);
                if k == 0 {
                    std::hint::spin_loop();
                }
                off += k;
            }
            sent += chunk;
        }
    });
    let mut dst = vec![0f32; chunk];
    let mut got = 0;
    while got < TOTAL {
        let k = rx.pop_slice(&mut dst);
        if k == 0 {
            std::hint::spin_loop();
        }
        got += k;
    }
    t.join().unwrap();
    assert_eq!(got, TOTAL);
}

/// `rtrb` 0.4 with its chunk API (the fastest way it offers to move slices).
pub fn theirs(chunk: usize) {
    let (mut tx, mut rx) = rtrb::RingBuffer::<f32>::new(CAP);
    let t = std::thread::spawn(move || {
        let src = vec![1.0f32; chunk];
        let mut sent = 0;
        while sent < TOTAL {
            let mut off = 0;
            while off < chunk {
                let want = (chunk - off).min(tx.slots());
                if want == 0 {
                    std::hint::spin_loop();
                    continue;
                }
                let mut w = tx.write_chunk_uninit(want).unwrap();
                let (a, b) = w.as_mut_slices();
                let (sa, sb) = src[off..off + want].split_at(a.len());
                for (d, s) in a.iter_mut().zip(sa) {
                    d.write(*s);
                }
                for (d, s) in b.iter_mut().zip(sb) {
                    d.write(*s);
                }
                // SAFETY: all `want` slots were written just above.
                unsafe { w.commit_all() };
                off += want;
            }
            sent += chunk;
        }
    });
    let mut dst = vec![0f32; chunk];
    let mut got = 0;
    while got < TOTAL {
        let k = rx.slots().min(chunk);
        if k == 0 {
            std::hint::spin_loop();
            continue;
        }
        match rx.read_chunk(k) {
            Ok(r) => {
                let (a, b) = r.as_slices();
                dst[..a.len()].copy_from_slice(a);
                dst[a.len()..a.len() + b.len()].copy_from_slice(b);
                r.commit_all();
                got += k;
            }
            Err(ChunkError::TooFewSlots(_)) => std::hint::spin_loop(),
        }
    }
    t.join().unwrap();
    assert_eq!(got, TOTAL);
}
