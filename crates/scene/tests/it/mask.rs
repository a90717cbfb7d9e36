//! Masks: white is cloud, sizes must match, an all-black mask is refused.

use cloudfit_scene::{SceneError, load_mask, write_mask_png};
use image::{ImageBuffer, Luma, LumaA, Rgb};

use crate::common::TempDir;

fn pattern(width: usize, height: usize) -> Vec<bool> {
    (0..width * height)
        .map(|i| (i % 3 == 0) ^ (i % 7 == 1))
        .collect()
}

#[test]
fn a_written_mask_reads_back() {
    let dir = TempDir::new("mask-round-trip");
    let path = dir.join("mask.png");
    let mask = pattern(7, 5);
    write_mask_png(&path, 7, 5, &mask).unwrap();
    assert_eq!(load_mask(&path, 7, 5).unwrap(), mask);
}

#[test]
fn gray_threshold_is_code_128_in_8_and_16_bit() {
    let dir = TempDir::new("mask-threshold");
    let path = dir.join("gray.png");
    ImageBuffer::from_raw(4, 1, vec![0u8, 127, 128, 255])
        .map(|b: ImageBuffer<Luma<u8>, Vec<u8>>| b.save(&path).unwrap())
        .unwrap();
    assert_eq!(load_mask(&path, 4, 1).unwrap(), [false, false, true, true]);
    // 16-bit: 32767 -> code 127, 32768 -> code 128.
    let path16 = dir.join("gray16.png");
    ImageBuffer::<Luma<u16>, Vec<u16>>::from_raw(3, 1, vec![32767, 32768, 65535])
        .unwrap()
        .save(&path16)
        .unwrap();
    assert_eq!(load_mask(&path16, 3, 1).unwrap(), [false, true, true]);
    // Gray with alpha: alpha is ignored.
    let path_alpha = dir.join("gray-alpha.png");
    ImageBuffer::<LumaA<u8>, Vec<u8>>::from_raw(2, 1, vec![255, 0, 0, 255])
        .unwrap()
        .save(&path_alpha)
        .unwrap();
    assert_eq!(load_mask(&path_alpha, 2, 1).unwrap(), [true, false]);
}

#[test]
fn rgb_masks_use_luma() {
    let dir = TempDir::new("mask-rgb");
    let path = dir.join("rgb.png");
    // White, black, pure green (luma 182), pure red (luma 54).
    let samples = vec![255, 255, 255, 0, 0, 0, 0, 255, 0, 255, 0, 0];
    ImageBuffer::<Rgb<u8>, Vec<u8>>::from_raw(4, 1, samples)
        .unwrap()
        .save(&path)
        .unwrap();
    assert_eq!(load_mask(&path, 4, 1).unwrap(), [true, false, true, false]);
}

#[test]
fn a_mask_of_another_size_names_both_sizes() {
    let dir = TempDir::new("mask-size");
    let path = dir.join("mask.png");
    write_mask_png(&path, 7, 5, &pattern(7, 5)).unwrap();
    let error = load_mask(&path, 640, 480).unwrap_err();
    assert!(matches!(error, SceneError::MaskSize { .. }));
    assert_eq!(
        error.to_string(),
        format!(
            "{}: the mask is 7x5 pixels but the photo is 640x480",
            path.display()
        )
    );
}

#[test]
fn an_all_black_mask_is_an_empty_mask() {
    let dir = TempDir::new("mask-empty");
    let path = dir.join("mask.png");
    write_mask_png(&path, 3, 3, &[false; 9]).unwrap();
    let error = load_mask(&path, 3, 3).unwrap_err();
    assert!(matches!(error, SceneError::EmptyMask { .. }));
    let text = error.to_string();
    assert!(
        text.starts_with(&path.display().to_string()) && text.contains("empty mask"),
        "{text}"
    );
    let not_image = dir.join("mask.txt");
    std::fs::write(&not_image, "white").unwrap();
    assert!(
        load_mask(&not_image, 3, 3)
            .unwrap_err()
            .to_string()
            .contains("mask.txt")
    );
}
