//! Outputs: written whole, no temporary file left, existing files replaced; EXR and PNG contents;
//! an output may not be an input.

use cloudfit_scene::{
    SceneError, check_output_not_input, load_photo, read_exr, write_bytes, write_exr, write_json,
    write_png_codes, write_png_linear,
};
use serde_json::json;

use crate::common::TempDir;

#[test]
fn write_bytes_replaces_a_file_whole_and_leaves_no_temporary() {
    let dir = TempDir::new("atomic");
    let path = dir.join("out.bin");
    std::fs::write(&path, vec![7u8; 10_000]).unwrap();
    write_bytes(&path, b"short").unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), b"short");
    assert_eq!(dir.file_names(), ["out.bin"]);
}

#[test]
fn a_failed_write_leaves_neither_output_nor_temporary() {
    let dir = TempDir::new("atomic-fail");
    // The target is a folder that holds a file: the rename cannot replace it.
    let target = dir.join("taken");
    std::fs::create_dir(&target).unwrap();
    std::fs::write(target.join("inside"), "x").unwrap();
    let error = write_bytes(&target, b"data").unwrap_err();
    assert!(matches!(error, SceneError::Io { .. }));
    assert!(error.to_string().contains("taken"), "{error}");
    assert_eq!(dir.file_names(), ["taken"]);
    // A folder that does not exist: nothing is created anywhere.
    let nowhere = dir.join("missing").join("out.png");
    let error = write_png_codes(&nowhere, 1, 1, &[[0; 3]]).unwrap_err();
    // The error names the output as given, not the temporary file the user never named.
    let message = error.to_string();
    assert!(
        message.starts_with(&format!("{}: ", nowhere.display())),
        "{message}"
    );
    assert!(!message.contains(".tmp-"), "{message}");
    assert_eq!(dir.file_names(), ["taken"]);
}

#[test]
fn a_buffer_of_the_wrong_length_is_refused_before_writing() {
    let dir = TempDir::new("buffer");
    let path = dir.join("out.exr");
    let error = write_exr(&path, 3, 2, &[[0.0; 3]; 5]).unwrap_err();
    assert!(matches!(error, SceneError::Buffer { .. }));
    assert!(
        error.to_string().contains("5 pixels given for a 3x2 image"),
        "{error}"
    );
    assert!(write_png_linear(&path, 0, 0, &[]).is_err());
    assert!(dir.file_names().is_empty());
}

#[test]
fn exr_round_trips_linear_floats_exactly() {
    let dir = TempDir::new("exr");
    let path = dir.join("render.exr");
    let (width, height) = (5, 3);
    let pixels: Vec<[f32; 3]> = (0..width * height)
        .map(|i| {
            let i = i as f32;
            [i * 0.1, 1e-8 * i, 1000.0 + i / 7.0]
        })
        .collect();
    write_exr(&path, width, height, &pixels).unwrap();
    let (w, h, read) = read_exr(&path).unwrap();
    assert_eq!((w, h), (width, height));
    assert_eq!(read, pixels);
    assert_eq!(dir.file_names(), ["render.exr"]);
    let not_exr = dir.join("fake.exr");
    std::fs::write(&not_exr, "nope").unwrap();
    assert!(
        read_exr(&not_exr)
            .unwrap_err()
            .to_string()
            .contains("fake.exr")
    );
}

#[test]
fn the_same_image_gives_the_same_exr_file() {
    // Enough rows for several compressed blocks, which a parallel encoder would write in the
    // order they finish.
    let dir = TempDir::new("exr-same");
    let (width, height) = (97, 211);
    let pixels: Vec<[f32; 3]> = (0..width * height)
        .map(|i| {
            let i = i as f32;
            [(i * 0.37).sin().abs(), (i % 13.0) / 13.0, 0.5]
        })
        .collect();
    let bytes: Vec<Vec<u8>> = (0..4)
        .map(|n| {
            let path = dir.join(&format!("render{n}.exr"));
            write_exr(&path, width, height, &pixels).unwrap();
            std::fs::read(&path).unwrap()
        })
        .collect();
    assert!(bytes.windows(2).all(|pair| pair[0] == pair[1]));
}

#[test]
fn png_linear_holds_the_srgb_codes_of_the_conventions() {
    let dir = TempDir::new("png-linear");
    let path = dir.join("render.png");
    let pixels = [
        [0.0, 0.5, 1.0],
        [-0.2, 7.0, f32::NAN],
        [0.001, 0.0031308, 0.2],
        [0.214_041_14, 0.9, 0.04],
    ];
    write_png_linear(&path, 2, 2, &pixels).unwrap();
    let photo = load_photo(&path).unwrap();
    let expected: Vec<[u8; 3]> = pixels
        .iter()
        .map(|p| {
            p.map(|c| {
                let c = if c.is_nan() {
                    0.0
                } else {
                    f64::from(c).clamp(0.0, 1.0)
                };
                let v = if c < 0.0031308 {
                    12.92 * c
                } else {
                    1.055 * c.powf(1.0 / 2.4) - 0.055
                };
                (255.0 * v + 0.5).floor() as u8
            })
        })
        .collect();
    assert_eq!(photo.codes, expected);
    assert_eq!(photo.codes[0], [0, 188, 255]);
    assert_eq!(photo.codes[1], [0, 255, 0]);
}

#[test]
fn png_codes_round_trip() {
    let dir = TempDir::new("png-codes");
    let path = dir.join("codes.png");
    let codes: Vec<[u8; 3]> = (0..12u8)
        .map(|i| [i, i.wrapping_mul(20), 255 - i])
        .collect();
    write_png_codes(&path, 4, 3, &codes).unwrap();
    assert_eq!(load_photo(&path).unwrap().codes, codes);
}

#[test]
fn json_is_pretty_with_a_final_newline() {
    let dir = TempDir::new("json");
    let path = dir.join("report.json");
    write_json(&path, &json!({"similarity": [0.5, 0.75]})).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(text, "{\n  \"similarity\": [\n    0.5,\n    0.75\n  ]\n}\n");
}

#[test]
fn an_output_that_is_an_input_is_refused() {
    let dir = TempDir::new("output-input");
    let photo = dir.join("photo.png");
    write_png_codes(&photo, 1, 1, &[[1, 2, 3]]).unwrap();
    let other = dir.join("scene.json");
    std::fs::write(&other, "{}").unwrap();
    let inputs = [photo.as_path(), other.as_path()];
    // The same file by another spelling.
    let sub = dir.join("sub");
    std::fs::create_dir(&sub).unwrap();
    let roundabout = sub.join("..").join("photo.png");
    let error = check_output_not_input(&roundabout, &inputs).unwrap_err();
    assert!(matches!(error, SceneError::OutputIsInput { .. }));
    assert!(
        error.to_string().contains("would overwrite the input"),
        "{error}"
    );
    // Outputs that do not exist yet, and other files, are fine.
    check_output_not_input(&dir.join("render.png"), &inputs).unwrap();
    check_output_not_input(&sub.join("photo.png"), &inputs).unwrap();
    check_output_not_input(&dir.join("missing").join("x.png"), &inputs).unwrap();
    check_output_not_input(&photo, &[dir.join("absent.png").as_path()]).unwrap();
    #[cfg(unix)]
    {
        let link = dir.join("link.png");
        std::os::unix::fs::symlink(&photo, &link).unwrap();
        assert!(check_output_not_input(&link, &inputs).is_err());
        let hard = dir.join("hard.png");
        std::fs::hard_link(&photo, &hard).unwrap();
        assert!(check_output_not_input(&hard, &inputs).is_err());
    }
}
