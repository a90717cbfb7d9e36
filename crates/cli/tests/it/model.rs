//! `cloudfit model`: a scene folder from a photo alone, and bad photos refused with nothing
//! written.

use std::path::Path;

use crate::{check_error, cloudfit, temp_dir};

const W: usize = 160;
const H: usize = 120;

/// A blue sky with, where `opacity(x, y) > 0`, a white-grey cloud over it, as sRGB codes.
fn photo(opacity: impl Fn(f64, f64) -> f64) -> Vec<[u8; 3]> {
    let code = |v: f64| {
        let v = v.clamp(0.0, 1.0);
        let e = if v < 0.003_130_8 {
            12.92 * v
        } else {
            1.055 * v.powf(1.0 / 2.4) - 0.055
        };
        (255.0 * e + 0.5).floor() as u8
    };
    (0..W * H)
        .map(|p| {
            let (x, y) = ((p % W) as f64, (p / W) as f64);
            let sky = [0.12 + 0.1 * y / H as f64, 0.25 + 0.1 * y / H as f64, 0.75];
            let a = opacity(x, y).clamp(0.0, 1.0);
            let own = 0.7 + 0.1 * (x * 0.2).sin() * (y * 0.15).cos();
            std::array::from_fn(|c| code(a * own + (1.0 - a) * sky[c]))
        })
        .collect()
}

/// An elliptic puff centred at `(cx, cy)`, flat below 10 rows under its centre, with a
/// 2-pixel translucent rim.
fn puff(cx: f64, cy: f64) -> impl Fn(f64, f64) -> f64 {
    move |x, y| {
        if y > cy + 10.0 {
            return 0.0;
        }
        let r = ((x - cx) / 40.0).hypot((y - cy) / 24.0);
        ((1.0 - r) * 24.0 / 2.0).clamp(0.0, 1.0)
    }
}

fn write_photo(path: &Path, codes: &[[u8; 3]]) {
    cloudfit_scene::write_png_codes(path, W, H, codes).unwrap();
}

fn entries(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    names.sort();
    names
}

#[test]
fn model_writes_a_scene_folder_that_leaves_the_sun_to_be_estimated() {
    let dir = temp_dir("model");
    let photo_path = dir.join("photo.png");
    write_photo(&photo_path, &photo(puff(80.0, 60.0)));
    let out = dir.join("scene");
    let run = cloudfit(&[
        "model",
        "--photo",
        photo_path.to_str().unwrap(),
        "--resolution",
        "64",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert_eq!(
        entries(&out),
        [
            "cloud.vdb",
            "mask.png",
            "model.json",
            "preview.png",
            "scene.json"
        ]
    );
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(stdout.contains("footprint IoU"), "{stdout}");
    let scene = cloudfit_scene::load_scene(&out.join("scene.json")).unwrap();
    assert_eq!(scene.sky, cloudfit_scene::SkySpec::Photo);
    assert_eq!(scene.sun.direction, None);
    let text = std::fs::read_to_string(out.join("scene.json")).unwrap();
    assert!(text.contains("\"sky\": \"photo\""), "{text}");
    // The volume reads back as the grid named density.
    let info = cloudfit(&["info", out.join("cloud.vdb").to_str().unwrap()]);
    assert!(
        info.status.success(),
        "{}",
        String::from_utf8_lossy(&info.stderr)
    );
    let preview = cloudfit_scene::load_photo(&out.join("preview.png")).unwrap();
    assert_eq!((preview.width, preview.height), (W, H));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn model_refuses_bad_photos_and_writes_nothing() {
    let dir = temp_dir("model-bad");
    let out = dir.join("out");
    let run = |photo: &Path, mask: Option<&Path>, needles: &[&str]| {
        let mut args = vec!["model", "--photo", photo.to_str().unwrap()];
        if let Some(mask) = mask {
            args.extend(["--mask", mask.to_str().unwrap()]);
        }
        args.extend(["--out", out.to_str().unwrap()]);
        for needle in needles {
            check_error(&args, needle);
        }
        assert!(
            entries(&out).is_empty(),
            "{:?} left {:?}",
            photo,
            entries(&out)
        );
    };
    // A clear sky.
    let clear = dir.join("clear.png");
    write_photo(&clear, &photo(|_, _| 0.0));
    run(&clear, None, &["clear.png", "no cloud"]);
    // A mask without cloud pixels.
    let good = dir.join("good.png");
    write_photo(&good, &photo(puff(80.0, 60.0)));
    let black = dir.join("black.png");
    cloudfit_scene::write_mask_png(&black, W, H, &vec![false; W * H]).unwrap();
    run(&good, Some(&black), &["black.png", "empty mask"]);
    // A cloud cut by the frame's left edge.
    let cut = dir.join("cut.png");
    write_photo(&cut, &photo(puff(15.0, 60.0)));
    run(&cut, None, &["cut.png", "left edge", "--allow-cut"]);
    let _ = std::fs::remove_dir_all(&dir);
}
