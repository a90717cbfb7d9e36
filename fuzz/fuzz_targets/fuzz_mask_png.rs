//! Any bytes in a mask file give a mask or an error, never a panic or a huge allocation. The
//! bytes go through a temporary file because `load_mask` reads a path; the first two bytes pick
//! the expected size.
#![no_main]

use std::io::Write;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    let (width, height, image) = match bytes {
        [w, h, rest @ ..] => (usize::from(*w % 16) + 1, usize::from(*h % 16) + 1, rest),
        _ => return,
    };
    let path = std::env::temp_dir().join(format!("cloudfit-fuzz-mask-{}.png", std::process::id()));
    let Ok(mut file) = std::fs::File::create(&path) else {
        return;
    };
    if file.write_all(image).is_err() {
        return;
    }
    drop(file);
    let _ = cloudfit_scene::load_mask(&path, width, height);
});
