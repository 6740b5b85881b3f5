//! Fuzz target `engine_blocks`: the body is `robodiag_fuzz_entry::engine_blocks`, which the stable corpus test also runs.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = robodiag_fuzz_entry::engine_blocks(data);
});
