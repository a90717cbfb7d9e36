//! Any bytes given to the OpenVDB parser return a grid or an error, never a panic or a huge
//! allocation; the first byte picks whether a grid name is asked for.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    let (name, rest) = match bytes.split_first() {
        Some((&flag, rest)) if flag & 1 == 1 => (Some("density"), rest),
        _ => (None, bytes),
    };
    let _ = cloudfit_volume::vdb::parse_vdb(rest, name, Path::new("fuzz.vdb"));
});
