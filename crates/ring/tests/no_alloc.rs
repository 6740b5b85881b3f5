//! Pushing and popping allocate nothing: a counting global allocator around the calls.

use robodiag_ring::ring;
use robodiag_testkit::{CountingAllocator, count};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn push_and_pop_allocate_nothing() {
    let (mut tx, mut rx) = ring::<f32>(4096).unwrap();
    let block = [1.5f32; 64];
    let mut out = [0f32; 64];
    let (_, a) = count(|| {
        for _ in 0..100 {
            assert_eq!(tx.push_slice(&block), 64);
            tx.push(2.0).unwrap();
            assert_eq!(rx.pop_slice(&mut out), 64);
            assert_eq!(rx.pop(), Ok(2.0));
        }
    });
    assert_eq!(a, 0, "ring");
}
