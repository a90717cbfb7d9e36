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

#[test]
fn mask_writes_a_mask_that_estimate_takes_and_the_classes() {
    let dir = temp_dir("mask");
    let photo = testdata("cumulus/photo.png");
    let (mask_path, classes_path) = (dir.join("mask.png"), dir.join("classes.png"));
    // A working size below the photo's 160 x 120: the mask comes back at the photo's size.
    let out = cloudfit(&[
        "mask",
        "--photo",
        photo.to_str().unwrap(),
        "--out",
        mask_path.to_str().unwrap(),
        "--classes",
        classes_path.to_str().unwrap(),
        "--max-size",
        "80",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("160x120") && stdout.contains("80x60"),
        "{stdout}"
    );
    // `estimate --mask` reads a mask at the photo's size.
    let mask = cloudfit_scene::load_mask(&mask_path, 160, 120).expect("the mask loads");
    let truth = cloudfit_scene::load_mask(&testdata("cumulus/mask.png"), 160, 120).unwrap();
    let both = mask.iter().zip(&truth).filter(|(a, b)| **a && **b).count();
    let either = mask.iter().zip(&truth).filter(|(a, b)| **a || **b).count();
    assert!(both as f64 > 0.6 * either as f64, "{both} of {either}");
    // The classes: sky blue, cloud white, nothing else in a photo of sky and cloud only.
    let classes = cloudfit_scene::load_photo(&classes_path).expect("the classes load");
    assert_eq!((classes.width, classes.height), (160, 120));
    for (code, &cloud) in classes.codes.iter().zip(&mask) {
        let expected = if cloud {
            [255, 255, 255]
        } else {
            [40, 110, 230]
        };
        assert_eq!(*code, expected);
    }
}

#[test]
fn mask_refuses_bad_photos_naming_the_file() {
    let dir = temp_dir("mask-errors");
    let out = dir.join("mask.png");
    let missing = dir.join("missing.jpg");
    check_error(
        &[
            "mask",
            "--photo",
            missing.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        "missing.jpg",
    );
    let not_an_image = dir.join("notes.png");
    std::fs::write(&not_an_image, "a text file, not a picture").unwrap();
    check_error(
        &[
            "mask",
            "--photo",
            not_an_image.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        "notes.png",
    );
    // A cloudless photo: the error says so and names it.
    let clear = dir.join("clear.png");
    cloudfit_scene::write_png_codes(&clear, 64, 48, &vec![[70, 130, 210]; 64 * 48]).unwrap();
    check_error(
        &[
            "mask",
            "--photo",
            clear.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        "clear.png: no cloud found",
    );
    // The output may not overwrite the photo, and must be a PNG.
    let photo = testdata("cumulus/photo.png");
    check_error(
        &[
            "mask",
            "--photo",
            photo.to_str().unwrap(),
            "--out",
            photo.to_str().unwrap(),
        ],
        "photo.png",
    );
    let jpeg = dir.join("mask.jpg");
    check_error(
        &[
            "mask",
            "--photo",
            photo.to_str().unwrap(),
            "--out",
            jpeg.to_str().unwrap(),
        ],
        "mask.jpg",
    );
    assert!(
        !out.exists() && !jpeg.exists(),
        "nothing written on an error"
    );
}
