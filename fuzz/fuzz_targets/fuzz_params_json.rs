//! Any text given to the params parser returns parameters or an error, never a panic.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    if let Ok(text) = std::str::from_utf8(bytes) {
        let _ = cloudfit_scene::parse_params(text, Path::new("fuzz_params.json"));
    }
});
