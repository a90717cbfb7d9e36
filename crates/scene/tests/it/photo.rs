//! Photos: PNG 8/16-bit, gray/RGB/RGBA, JPEG, EXIF orientation, refusals, downscaling.

use std::path::Path;

use cloudfit_scene::{Photo, SceneError, load_photo, resize_mask, working_size};
use image::codecs::jpeg::JpegEncoder;
use image::codecs::png::PngEncoder;
use image::{DynamicImage, ExtendedColorType, ImageBuffer, ImageEncoder, Luma, Rgb, Rgba};

use crate::common::TempDir;

/// A 16 x 8 RGB image: red on the left half, blue on the right, a green top row on the left.
fn two_halves() -> Vec<u8> {
    let mut samples = Vec::new();
    for y in 0..8 {
        for x in 0..16 {
            let rgb = if x < 8 { [220, 30, 30] } else { [30, 30, 220] };
            let rgb = if y == 0 && x < 8 { [30, 200, 30] } else { rgb };
            samples.extend_from_slice(&rgb);
        }
    }
    samples
}

fn jpeg_bytes(samples: &[u8], width: u32, height: u32, color: ExtendedColorType) -> Vec<u8> {
    let mut bytes = Vec::new();
    JpegEncoder::new_with_quality(&mut bytes, 100)
        .write_image(samples, width, height, color)
        .unwrap();
    bytes
}

/// A TIFF block holding one IFD entry: orientation (tag 0x0112, SHORT) = `orientation`.
fn exif_orientation(orientation: u16) -> Vec<u8> {
    let mut tiff = b"II*\0".to_vec();
    tiff.extend_from_slice(&8u32.to_le_bytes()); // first IFD at byte 8
    tiff.extend_from_slice(&1u16.to_le_bytes()); // one entry
    tiff.extend_from_slice(&0x0112u16.to_le_bytes());
    tiff.extend_from_slice(&3u16.to_le_bytes()); // SHORT
    tiff.extend_from_slice(&1u32.to_le_bytes()); // one value
    tiff.extend_from_slice(&orientation.to_le_bytes());
    tiff.extend_from_slice(&[0, 0]); // value padding
    tiff.extend_from_slice(&0u32.to_le_bytes()); // no next IFD
    tiff
}

fn assert_near(code: [u8; 3], expected: [u8; 3], tolerance: u8, what: &str) {
    for c in 0..3 {
        assert!(
            code[c].abs_diff(expected[c]) <= tolerance,
            "{what}: {code:?} vs {expected:?}"
        );
    }
}

#[test]
fn png_8_bit_rgb_rgba_and_gray_load_exactly() {
    let dir = TempDir::new("png8");
    let rgb = dir.join("rgb.png");
    let samples = two_halves();
    image::save_buffer(&rgb, &samples, 16, 8, ExtendedColorType::Rgb8).unwrap();
    let photo = load_photo(&rgb).unwrap();
    assert_eq!((photo.width, photo.height), (16, 8));
    assert_eq!(photo.size(), (16, 8));
    let expected: Vec<[u8; 3]> = samples.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    assert_eq!(photo.codes, expected);
    assert_eq!(photo.code(0, 0), [30, 200, 30]);
    assert_eq!(photo.code(15, 7), [30, 30, 220]);

    let rgba = dir.join("rgba.png");
    ImageBuffer::from_fn(3, 2, |x, y| {
        Rgba([x as u8 * 10, y as u8 * 20, 7, (x * 50) as u8])
    })
    .save(&rgba)
    .unwrap();
    let photo = load_photo(&rgba).unwrap();
    assert_eq!(photo.code(2, 1), [20, 20, 7]); // alpha ignored, not premultiplied

    let gray = dir.join("gray.png");
    ImageBuffer::from_fn(2, 2, |x, y| Luma([(x * 100 + y * 10) as u8]))
        .save(&gray)
        .unwrap();
    let photo = load_photo(&gray).unwrap();
    assert_eq!(photo.codes, vec![[0; 3], [100; 3], [10; 3], [110; 3]]);
}

#[test]
fn png_16_bit_rounds_to_the_nearest_code() {
    let dir = TempDir::new("png16");
    let values: [u16; 6] = [0, 128, 257, 32767, 32768, 65535];
    let expected: [u8; 6] = [0, 0, 1, 127, 128, 255];
    let gray = dir.join("gray16.png");
    ImageBuffer::<Luma<u16>, Vec<u16>>::from_raw(6, 1, values.to_vec())
        .unwrap()
        .save(&gray)
        .unwrap();
    let photo = load_photo(&gray).unwrap();
    assert_eq!(photo.codes, expected.map(|c| [c; 3]).to_vec());

    let rgb = dir.join("rgb16.png");
    let samples: Vec<u16> = (0..6)
        .flat_map(|i| [values[i], values[5 - i], 40000])
        .collect();
    DynamicImage::ImageRgb16(ImageBuffer::<Rgb<u16>, Vec<u16>>::from_raw(6, 1, samples).unwrap())
        .save(&rgb)
        .unwrap();
    let photo = load_photo(&rgb).unwrap();
    // 40000 * 255 / 65535 = 155.64 -> 156.
    let expected_rgb: Vec<[u8; 3]> = (0..6)
        .map(|i| [expected[i], expected[5 - i], 156])
        .collect();
    assert_eq!(photo.codes, expected_rgb);
    // The rule agrees with exact rounding for every 16-bit value.
    for v in 0..=u16::MAX {
        let exact = (f64::from(v) * 255.0 / 65535.0).round() as u32;
        assert_eq!((u32::from(v) * 255 + 32767) / 65535, exact, "{v}");
    }
}

#[test]
fn jpeg_rgb_and_gray_load_close_to_their_codes() {
    let dir = TempDir::new("jpeg");
    let path = dir.join("photo.jpg");
    std::fs::write(
        &path,
        jpeg_bytes(&two_halves(), 16, 8, ExtendedColorType::Rgb8),
    )
    .unwrap();
    let photo = load_photo(&path).unwrap();
    assert_eq!((photo.width, photo.height), (16, 8));
    assert_near(photo.code(3, 5), [220, 30, 30], 12, "red half");
    assert_near(photo.code(12, 5), [30, 30, 220], 12, "blue half");

    let gray = dir.join("gray.jpeg");
    std::fs::write(&gray, jpeg_bytes(&[90; 64], 8, 8, ExtendedColorType::L8)).unwrap();
    let photo = load_photo(&gray).unwrap();
    assert!(
        photo
            .codes
            .iter()
            .all(|&c| c[0] == c[1] && c[1] == c[2] && c[0].abs_diff(90) <= 2)
    );
}

#[test]
fn jpeg_exif_orientation_6_turns_the_image_upright() {
    let dir = TempDir::new("exif-jpeg");
    let plain = jpeg_bytes(&two_halves(), 16, 8, ExtendedColorType::Rgb8);
    // An APP1 segment "Exif\0\0" + TIFF, right after the start-of-image marker.
    let tiff = exif_orientation(6);
    let mut bytes = plain[..2].to_vec();
    bytes.extend_from_slice(&[0xFF, 0xE1]);
    bytes.extend_from_slice(&((2 + 6 + tiff.len()) as u16).to_be_bytes());
    bytes.extend_from_slice(b"Exif\0\0");
    bytes.extend_from_slice(&tiff);
    bytes.extend_from_slice(&plain[2..]);
    let path = dir.join("rotated.jpg");
    std::fs::write(&path, &bytes).unwrap();
    let photo = load_photo(&path).unwrap();
    // Orientation 6: the stored image is shown turned 90 degrees clockwise, so the stored left
    // half (red) becomes the top and the stored top row (green) becomes the right column.
    assert_eq!((photo.width, photo.height), (8, 16));
    assert_near(photo.code(3, 3), [220, 30, 30], 12, "top");
    assert_near(photo.code(3, 12), [30, 30, 220], 12, "bottom");
    assert_near(photo.code(7, 3), [30, 200, 30], 16, "right column");
}

#[test]
fn png_exif_orientation_3_turns_the_image_half_round() {
    let dir = TempDir::new("exif-png");
    let samples = two_halves();
    let mut bytes = Vec::new();
    let mut encoder = PngEncoder::new(&mut bytes);
    encoder.set_exif_metadata(exif_orientation(3)).unwrap();
    encoder
        .write_image(&samples, 16, 8, ExtendedColorType::Rgb8)
        .unwrap();
    let path = dir.join("rotated.png");
    std::fs::write(&path, &bytes).unwrap();
    let photo = load_photo(&path).unwrap();
    assert_eq!((photo.width, photo.height), (16, 8));
    for y in 0..8 {
        for x in 0..16 {
            let i = ((7 - y) * 16 + (15 - x)) * 3;
            assert_eq!(
                photo.code(x, y),
                [samples[i], samples[i + 1], samples[i + 2]]
            );
        }
    }
}

fn image_error(path: &Path) -> String {
    let error = load_photo(path).unwrap_err();
    let text = error.to_string();
    assert!(
        text.starts_with(&format!("{}: ", path.display())),
        "the error does not name the file: {text}"
    );
    text
}

#[test]
fn files_that_are_not_images_or_are_truncated_are_named() {
    let dir = TempDir::new("not-images");
    let text = dir.join("notes.png");
    std::fs::write(&text, "this is not an image").unwrap();
    assert!(image_error(&text).contains("not a PNG or JPEG"));
    let empty = dir.join("empty.jpg");
    std::fs::write(&empty, "").unwrap();
    assert!(image_error(&empty).contains("not a PNG or JPEG"));
    let gif = dir.join("anim.gif");
    std::fs::write(&gif, b"GIF89a\x01\x00\x01\x00\x00\x00\x00;").unwrap();
    assert!(image_error(&gif).contains("give a PNG or JPEG"));
    assert!(matches!(
        load_photo(&dir.join("absent.png")),
        Err(SceneError::Io { .. })
    ));

    let mut png = Vec::new();
    PngEncoder::new(&mut png)
        .write_image(&two_halves(), 16, 8, ExtendedColorType::Rgb8)
        .unwrap();
    let short_png = dir.join("short.png");
    std::fs::write(&short_png, &png[..png.len() / 2]).unwrap();
    image_error(&short_png);
    let header_only = dir.join("header.png");
    std::fs::write(&header_only, &png[..20]).unwrap();
    image_error(&header_only);

    let jpeg = jpeg_bytes(&two_halves(), 16, 8, ExtendedColorType::Rgb8);
    for cut in [jpeg.len() - 2, jpeg.len() / 2, 40, 3] {
        let short = dir.join(&format!("short-{cut}.jpg"));
        std::fs::write(&short, &jpeg[..cut]).unwrap();
        image_error(&short);
    }
    // Bytes after the end-of-image marker are harmless.
    let mut trailing = jpeg.clone();
    trailing.extend_from_slice(b"trailing");
    let padded = dir.join("padded.jpg");
    std::fs::write(&padded, &trailing).unwrap();
    assert_eq!(load_photo(&padded).unwrap().width, 16);
}

fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &byte in bytes {
        crc ^= u32::from(byte);
        for _ in 0..8 {
            crc = if crc & 1 == 1 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// A PNG whose header claims `width x height` RGB pixels, with a token IDAT chunk.
fn png_claiming(width: u32, height: u32) -> Vec<u8> {
    let mut bytes = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut chunk = |kind: &[u8], data: &[u8]| {
        bytes.extend_from_slice(&(data.len() as u32).to_be_bytes());
        let mut body = kind.to_vec();
        body.extend_from_slice(data);
        bytes.extend_from_slice(&body);
        bytes.extend_from_slice(&crc32(&body).to_be_bytes());
    };
    let mut ihdr = width.to_be_bytes().to_vec();
    ihdr.extend_from_slice(&height.to_be_bytes());
    ihdr.extend_from_slice(&[8, 2, 0, 0, 0]);
    chunk(b"IHDR", &ihdr);
    chunk(b"IDAT", &[0x78, 0x9C, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01]);
    chunk(b"IEND", &[]);
    bytes
}

#[test]
fn headers_claiming_over_100_megapixels_are_refused_before_decoding() {
    let dir = TempDir::new("huge");
    let big_png = dir.join("big.png");
    std::fs::write(&big_png, png_claiming(12_000, 10_000)).unwrap();
    match load_photo(&big_png) {
        Err(SceneError::ImageTooLarge { width, height, .. }) => {
            assert_eq!((width, height), (12_000, 10_000));
        }
        other => panic!("{other:?}"),
    }
    assert!(image_error(&big_png).contains("12000x10000"));
    let giant_png = dir.join("giant.png");
    std::fs::write(&giant_png, png_claiming(1 << 30, 1 << 30)).unwrap();
    assert!(image_error(&giant_png).contains("megapixels"));

    // A JPEG whose frame header is patched to claim 20000 x 20000.
    let mut jpeg = jpeg_bytes(&two_halves(), 16, 8, ExtendedColorType::Rgb8);
    let sof = jpeg.windows(2).position(|w| w == [0xFF, 0xC0]).unwrap();
    jpeg[sof + 5..sof + 9].copy_from_slice(&[0x4E, 0x20, 0x4E, 0x20]);
    let big_jpeg = dir.join("big.jpg");
    std::fs::write(&big_jpeg, &jpeg).unwrap();
    assert!(matches!(
        load_photo(&big_jpeg),
        Err(SceneError::ImageTooLarge { .. })
    ));
}

#[test]
fn working_size_keeps_the_aspect_and_the_small() {
    assert_eq!(working_size(4000, 3000, 1000), (1000, 750));
    assert_eq!(working_size(3000, 4000, 1000), (750, 1000));
    assert_eq!(working_size(640, 480, 640), (640, 480));
    assert_eq!(working_size(10_000, 1, 100), (100, 1));
    assert_eq!(working_size(5, 5, 0), (1, 1));
}

#[test]
fn resized_averages_in_linear_light_and_keeps_flat_areas() {
    let flat = Photo {
        width: 9,
        height: 6,
        codes: vec![[12, 128, 250]; 54],
    };
    let small = flat.resized(4);
    assert_eq!((small.width, small.height), (4, 3));
    assert!(small.codes.iter().all(|&c| c == [12, 128, 250]));
    assert_eq!(flat.resized(9), flat);
    // Every code survives decoding, averaging with weights that sum to 1, and encoding.
    for code in 0..=255u8 {
        let flat = Photo {
            width: 7,
            height: 3,
            codes: vec![[code; 3]; 21],
        };
        assert!(
            flat.resized(3).codes.iter().all(|&c| c == [code; 3]),
            "{code}"
        );
    }

    // Black and white halves average to linear 0.5, sRGB code 188 (not code 128).
    let halves = Photo {
        width: 2,
        height: 1,
        codes: vec![[0; 3], [255; 3]],
    };
    let one = halves.resized(1);
    assert_eq!((one.width, one.height), (1, 1));
    assert_eq!(one.codes, vec![[188; 3]]);

    // A 3 -> 2 reduction: output 0 covers input 0 and half of input 1.
    let row = Photo {
        width: 3,
        height: 1,
        codes: vec![[255; 3], [0; 3], [0; 3]],
    };
    let two = row.resized(2);
    // (1 + 0.5 * 0) / 1.5 = 2/3 linear -> code 213; (0.5 * 0 + 0) / 1.5 = 0.
    assert_eq!(two.codes, vec![[213; 3], [0; 3]]);
}

#[test]
fn resize_mask_keeps_pixels_mostly_cloud() {
    let mask = [true, true, false, false, true, false, false, false];
    assert_eq!(resize_mask(&mask, 4, 2, 2, 1), vec![true, false]);
    assert_eq!(resize_mask(&mask, 4, 2, 4, 2), mask.to_vec());
}
