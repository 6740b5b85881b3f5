//! Test-only helpers shared by robodiag's crates (`publish = false`, a dev-dependency only).
//!
//! - [`alloc`]: a counting global allocator for the no-allocation tests;
//! - [`bundle`]: a small, valid model bundle and seeded test signals;
//! - [`paths`]: the repository root, `../shared/data` when it is there, and the `robodiag` binary.
//!
//! It depends on no robodiag crate, so every crate of the workspace can use it without a cycle.

pub mod alloc;
pub mod bundle;
pub mod paths;

pub use alloc::{CountingAllocator, all_thread_allocations, allocations, count, count_all_threads};
pub use bundle::{
    CLASSES, TEST_SPEC, TEST_SPEC_XY, TestPipeline, XorShift, signal, write_test_bundle,
};
pub use paths::{SHARED_DATA_ENV, repo_root, robodiag_bin, shared_data, wait_for};
