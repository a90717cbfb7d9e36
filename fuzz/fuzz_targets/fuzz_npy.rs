//! Any bytes given to the .npy parser return a grid or an error, never a panic or a huge allocation.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    let _ = cloudfit_volume::npy::parse_npy(bytes, Path::new("fuzz.npy"));
});
