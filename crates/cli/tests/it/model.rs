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
            "cloud-mask.png",
            "cloud.vdb",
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
    // The same refusal from an estimate without a scene, before anything is written.
    let args = [
        "estimate",
        "--photo",
        cut.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    check_error(&args, "left edge");
    assert!(entries(&out).is_empty(), "{:?}", entries(&out));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn estimate_without_a_scene_models_first_and_finds_the_sun_then_render_relights() {
    let dir = temp_dir("photo-only");
    let photo_path = dir.join("photo.png");
    write_photo(&photo_path, &photo(puff(80.0, 60.0)));
    let out = dir.join("out");
    let run = cloudfit(&[
        "estimate",
        "--photo",
        photo_path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(stderr.contains("modelled the cloud"), "{stderr}");
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(stdout.contains("sun direction"), "{stdout}");
    let names = entries(&out);
    for name in [
        "scene.json",
        "cloud.vdb",
        "params.json",
        "render.png",
        "report.json",
    ] {
        assert!(
            names.iter().any(|n| n == name),
            "{name} missing from {names:?}"
        );
    }
    let (params, sun) = cloudfit_scene::load_params(&out.join("params.json")).unwrap();
    assert!(sun.is_some(), "params.json carries the estimated sun");
    // The scene and the parameters (with the photo, whose sky is the scene's) render the cloud
    // again, and relight it with another sun.
    let relit_params = out.join("params-relit.json");
    let other_sun = glam::DVec3::new(-0.8, 0.45, -0.4).normalize();
    cloudfit_scene::write_params(&relit_params, &params, Some(other_sun)).unwrap();
    for (params, name) in [
        (out.join("params.json"), "again.png"),
        (relit_params, "relit.png"),
    ] {
        let image = out.join(name);
        let render = cloudfit(&[
            "render",
            "--scene",
            out.join("scene.json").to_str().unwrap(),
            "--params",
            params.to_str().unwrap(),
            "--photo",
            photo_path.to_str().unwrap(),
            "--out",
            image.to_str().unwrap(),
        ]);
        assert!(
            render.status.success(),
            "{}",
            String::from_utf8_lossy(&render.stderr)
        );
    }
    // The render again is the estimate's (to a code: the estimate's final render may come
    // from its view samples); the relit one differs from it.
    let codes = |name: &str| crate::image_codes(&out.join(name));
    let differing =
        |a: &[u8], b: &[u8]| a.iter().zip(b).filter(|(x, y)| x.abs_diff(**y) > 1).count();
    let render = codes("render.png");
    let again = differing(&codes("again.png"), &render);
    assert!(
        again * 1000 <= render.len(),
        "{again} codes differ by more than 1"
    );
    let relit = differing(&codes("relit.png"), &render);
    assert!(
        relit * 20 > render.len() / 10,
        "only {relit} codes changed with the sun"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
