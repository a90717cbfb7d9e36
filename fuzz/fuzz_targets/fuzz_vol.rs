//! Any bytes given to the .vol parser return a grid or an error, never a panic or a huge allocation.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    let _ = cloudfit_volume::vol::parse_vol(bytes, Path::new("fuzz.vol"));
});
