//! The `cloudfit` binary as a user runs it: commands, outputs, and errors on bad input.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod model;

fn cloudfit(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cloudfit"))
        .args(args)
        .output()
        .expect("the binary runs")
}

fn testdata(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../testdata")
        .join(name)
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cloudfit-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs and expects failure with a message naming `needle`, never a panic.
fn check_error(args: &[&str], needle: &str) {
    let out = cloudfit(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{args:?} succeeded");
    assert!(!stderr.contains("panicked"), "{args:?} panicked: {stderr}");
    assert!(
        stderr.contains(needle),
        "{args:?}: {stderr:?} does not mention {needle:?}"
    );
}

#[test]
fn info_prints_the_volume_summary() {
    let volume = testdata("cumulus/volume.npy");
    let out = cloudfit(&["info", volume.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    for field in [
        "dims",
        "voxel size",
        "world bounds",
        "non-empty",
        "density",
        "empty",
    ] {
        assert!(text.contains(field), "{field} missing from {text}");
    }
    assert!(text.contains("56 x 20 x 37"), "{text}");
}

#[test]
fn render_writes_png_and_exr() {
    let dir = temp_dir("render");
    let scene = testdata("cumulus/scene.json");
    let params = testdata("cumulus/truth.json");
    for name in ["out.png", "out.exr"] {
        let out_path = dir.join(name);
        let out = cloudfit(&[
            "render",
            "--scene",
            scene.to_str().unwrap(),
            "--params",
            params.to_str().unwrap(),
            "--out",
            out_path.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(std::fs::metadata(&out_path).unwrap().len() > 100);
    }
    // The PNG render of the truth is the committed photo, code for code.
    let rendered = image_codes(&dir.join("out.png"));
    let photo = image_codes(&testdata("cumulus/photo.png"));
    assert_eq!(rendered.len(), photo.len());
    let differing = rendered.iter().zip(&photo).filter(|(a, b)| a != b).count();
    assert!(differing * 1000 <= photo.len(), "{differing} pixels differ");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The RGB codes of a PNG, decoded by the scene crate's loader.
fn image_codes(path: &Path) -> Vec<u8> {
    let photo = cloudfit_scene::load_photo(path).unwrap();
    photo.codes.iter().flatten().copied().collect()
}

#[test]
fn bad_inputs_get_clear_errors() {
    let dir = temp_dir("bad");
    let missing = dir.join("missing.json");
    check_error(
        &[
            "render",
            "--scene",
            missing.to_str().unwrap(),
            "--params",
            "p.json",
            "--out",
            "x.png",
        ],
        "missing.json",
    );
    // An unknown key in the scene names the key.
    let scene_text = std::fs::read_to_string(testdata("cumulus/scene.json")).unwrap();
    let bad_scene = dir.join("scene.json");
    std::fs::write(
        &bad_scene,
        scene_text.replacen("\"camera\": {", "\"camera\": {\"fov\": 3, ", 1),
    )
    .unwrap();
    std::fs::copy(testdata("cumulus/volume.npy"), dir.join("volume.npy")).unwrap();
    let params = testdata("cumulus/truth.json");
    check_error(
        &[
            "render",
            "--scene",
            bad_scene.to_str().unwrap(),
            "--params",
            params.to_str().unwrap(),
            "--out",
            dir.join("x.png").to_str().unwrap(),
        ],
        "fov",
    );
    // A truncated volume names the file.
    let truncated = dir.join("cut.npy");
    let bytes = std::fs::read(testdata("cumulus/volume.npy")).unwrap();
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    check_error(&["info", truncated.to_str().unwrap()], "cut.npy");
    // An output that is an input is refused (a copy, so that a failure overwrites nothing).
    let scene = testdata("cumulus/scene.json");
    let photo = dir.join("photo.png");
    std::fs::copy(testdata("cumulus/photo.png"), &photo).unwrap();
    let before = std::fs::read(&photo).unwrap();
    check_error(
        &[
            "render",
            "--scene",
            scene.to_str().unwrap(),
            "--params",
            params.to_str().unwrap(),
            "--photo",
            photo.to_str().unwrap(),
            "--out",
            photo.to_str().unwrap(),
        ],
        "photo.png",
    );
    assert_eq!(
        std::fs::read(&photo).unwrap(),
        before,
        "the input was left alone"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
