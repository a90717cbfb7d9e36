//! Photographs and masks: PNG and JPEG files decoded to 8-bit sRGB code values.

use std::io::{Cursor, Read};
use std::path::Path;

use cloudfit_histogram::{srgb_code_f64, srgb_decode};
use image::{DynamicImage, ImageDecoder, ImageFormat, ImageReader, Limits};

use crate::{MAX_PIXELS, SceneError};

/// Largest image file read into memory (1 GiB; a 100-megapixel PNG is under 600 MB).
const MAX_IMAGE_FILE_BYTES: u64 = 1 << 30;

/// Most bytes a decoder may allocate: a 100-megapixel image of 16-bit RGBA plus slack.
const MAX_DECODE_BYTES: u64 = MAX_PIXELS as u64 * 8 + (64 << 20);

/// A photograph as 8-bit sRGB code values (what cloudfit compares a render with).
///
/// Pixel `(x, y)` with `y = 0` at the top is `codes[y * width + x]`, already turned upright by
/// the file's EXIF orientation.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Photo {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width * height` RGB code values, row major.
    pub codes: Vec<[u8; 3]>,
}

impl Photo {
    /// `(width, height)` as the image crates count them.
    pub fn size(&self) -> (u32, u32) {
        // A photo never exceeds MAX_PIXELS, so each side fits in u32.
        (self.width as u32, self.height as u32)
    }

    /// The code of pixel `(x, y)`.
    ///
    /// # Panics
    /// When `(x, y)` lies outside the photo.
    pub fn code(&self, x: usize, y: usize) -> [u8; 3] {
        assert!(
            x < self.width && y < self.height,
            "pixel ({x}, {y}) outside the photo"
        );
        self.codes[y * self.width + x]
    }

    /// The photo scaled down so that its longer side is at most `max_side` pixels (a working size
    /// for the search); a photo already that small is returned unchanged.
    ///
    /// Each output pixel is the area-weighted average of the input pixels it covers, taken in
    /// linear light (codes decoded with the sRGB curve, averaged, encoded again), as a camera of
    /// coarser pixels would have recorded. The new size is [`working_size`]`(width, height,
    /// max_side)`.
    pub fn resized(&self, max_side: usize) -> Photo {
        let (new_width, new_height) = working_size(self.width, self.height, max_side);
        if (new_width, new_height) == (self.width, self.height) {
            return self.clone();
        }
        let linear: Vec<[f64; 3]> = self
            .codes
            .iter()
            .map(|code| code.map(|c| f64::from(srgb_decode(c))))
            .collect();
        let averaged = area_average(&linear, self.width, self.height, new_width, new_height);
        Photo {
            width: new_width,
            height: new_height,
            codes: averaged.iter().map(|rgb| rgb.map(srgb_code_f64)).collect(),
        }
    }
}

/// The size `(width, height)` scaled so that the longer side is at most `max_side` (treated as at
/// least 1), each side rounded to the nearest pixel and at least 1; unchanged when already small
/// enough.
pub fn working_size(width: usize, height: usize, max_side: usize) -> (usize, usize) {
    let max_side = max_side.max(1);
    let longer = width.max(height);
    if longer <= max_side {
        return (width, height);
    }
    let scale = max_side as f64 / longer as f64;
    let side = |n: usize| ((n as f64 * scale).round() as usize).clamp(1, max_side);
    (side(width), side(height))
}

/// A cloud mask scaled to `new_width x new_height` (as [`Photo::resized`] scales its photo): an
/// output pixel is cloud when cloud covers at least half of its area.
///
/// # Panics
/// When `mask.len() != width * height`.
pub fn resize_mask(
    mask: &[bool],
    width: usize,
    height: usize,
    new_width: usize,
    new_height: usize,
) -> Vec<bool> {
    assert_eq!(
        mask.len(),
        width * height,
        "mask size differs from width x height"
    );
    if (new_width, new_height) == (width, height) {
        return mask.to_vec();
    }
    let coverage: Vec<[f64; 1]> = mask.iter().map(|&m| [f64::from(u8::from(m))]).collect();
    area_average(&coverage, width, height, new_width, new_height)
        .iter()
        .map(|[c]| *c >= 0.5)
        .collect()
}

/// Area-weighted resampling of a row-major image, one axis after the other: output pixel `o` of
/// an axis of `n_in -> n_out` pixels covers the input interval `[o, o + 1) * n_in / n_out`.
fn area_average<const C: usize>(
    pixels: &[[f64; C]],
    width: usize,
    height: usize,
    new_width: usize,
    new_height: usize,
) -> Vec<[f64; C]> {
    // Horizontal pass: height rows of new_width pixels.
    let x_weights = axis_weights(width, new_width);
    let mut rows = vec![[0.0; C]; height * new_width];
    for y in 0..height {
        let input = &pixels[y * width..(y + 1) * width];
        let output = &mut rows[y * new_width..(y + 1) * new_width];
        for (out, taps) in output.iter_mut().zip(&x_weights) {
            for &(index, weight) in taps {
                for c in 0..C {
                    out[c] += weight * input[index][c];
                }
            }
        }
    }
    // Vertical pass: new_height rows.
    let y_weights = axis_weights(height, new_height);
    let mut result = vec![[0.0; C]; new_height * new_width];
    for (out_y, taps) in y_weights.iter().enumerate() {
        let output = &mut result[out_y * new_width..(out_y + 1) * new_width];
        for &(in_y, weight) in taps {
            let input = &rows[in_y * new_width..(in_y + 1) * new_width];
            for (out, inp) in output.iter_mut().zip(input) {
                for c in 0..C {
                    out[c] += weight * inp[c];
                }
            }
        }
    }
    result
}

/// For each output pixel of an axis, the input pixels it overlaps and their normalised weights.
fn axis_weights(n_in: usize, n_out: usize) -> Vec<Vec<(usize, f64)>> {
    let ratio = n_in as f64 / n_out as f64;
    (0..n_out)
        .map(|o| {
            let start = o as f64 * ratio;
            let end = ((o + 1) as f64 * ratio).min(n_in as f64);
            let first = start.floor() as usize;
            let last = (end.ceil() as usize).min(n_in);
            let mut taps: Vec<(usize, f64)> = (first..last)
                .map(|i| {
                    let overlap = (end.min((i + 1) as f64) - start.max(i as f64)).max(0.0);
                    (i, overlap)
                })
                .filter(|&(_, w)| w > 0.0)
                .collect();
            let total: f64 = taps.iter().map(|&(_, w)| w).sum();
            for tap in &mut taps {
                tap.1 /= total;
            }
            taps
        })
        .collect()
}

/// Reads a photograph: PNG (8- or 16-bit, gray, gray+alpha, RGB, RGBA, palette) or JPEG (gray or
/// RGB), turned upright by its EXIF orientation. Alpha is ignored; a 16-bit sample `v` becomes the
/// code `round(v * 255 / 65535)`; gray becomes three equal codes.
///
/// # Errors
/// A [`SceneError`] naming the file: unreadable, not a PNG or JPEG, truncated or corrupt,
/// [`SceneError::ImageTooLarge`] for a header claiming over [`MAX_PIXELS`] pixels.
pub fn load_photo(path: &Path) -> Result<Photo, SceneError> {
    let image = decode_image(path)?;
    let (width, height) = (image.width() as usize, image.height() as usize);
    let codes = rgb_codes(&image, path)?;
    Ok(Photo {
        width,
        height,
        codes,
    })
}

/// Reads a cloud mask of `width x height` pixels: white is cloud (a pixel whose luma code is
/// >= 128, the luma of RGB codes being `0.2126 r + 0.7152 g + 0.0722 b`), black is sky.
///
/// Accepts what [`load_photo`] accepts (8- or 16-bit, gray or RGB, alpha ignored) and honours the
/// EXIF orientation in the same way, so a mask drawn over the photo lines up with it. Row major,
/// `y = 0` at the top.
///
/// # Errors
/// As [`load_photo`]; [`SceneError::MaskSize`] naming both sizes when the mask is not `width x
/// height`; [`SceneError::EmptyMask`] when no pixel is white.
pub fn load_mask(path: &Path, width: usize, height: usize) -> Result<Vec<bool>, SceneError> {
    let image = decode_image(path)?;
    let found = (image.width() as usize, image.height() as usize);
    if found != (width, height) {
        return Err(SceneError::MaskSize {
            path: path.to_path_buf(),
            expected: (width, height),
            found,
        });
    }
    let mask: Vec<bool> = rgb_codes(&image, path)?
        .iter()
        .map(|&[r, g, b]| {
            let luma = 0.2126 * f64::from(r) + 0.7152 * f64::from(g) + 0.0722 * f64::from(b);
            luma >= 127.5
        })
        .collect();
    if !mask.iter().any(|&cloud| cloud) {
        return Err(SceneError::EmptyMask {
            path: path.to_path_buf(),
        });
    }
    Ok(mask)
}

/// Decodes a PNG or JPEG file within the size limits and applies its EXIF orientation.
fn decode_image(path: &Path) -> Result<DynamicImage, SceneError> {
    let bytes = read_limited(path)?;
    let mut reader = ImageReader::new(Cursor::new(bytes.as_slice()))
        .with_guessed_format()
        .map_err(|error| SceneError::io(path, error))?;
    match reader.format() {
        Some(ImageFormat::Png) => {}
        Some(ImageFormat::Jpeg) => check_jpeg_complete(&bytes, path)?,
        Some(other) => {
            return Err(SceneError::image(
                path,
                format!("{other:?} images are not supported; give a PNG or JPEG file"),
            ));
        }
        None => {
            return Err(SceneError::image(
                path,
                "not a PNG or JPEG image (the content is not recognised)",
            ));
        }
    }
    let mut limits = Limits::default();
    limits.max_alloc = Some(MAX_DECODE_BYTES);
    reader.limits(limits);
    let mut decoder = reader
        .into_decoder()
        .map_err(|error| decode_error(path, error))?;
    let (width, height) = decoder.dimensions();
    if u64::from(width) * u64::from(height) > MAX_PIXELS as u64 {
        return Err(SceneError::ImageTooLarge {
            path: path.to_path_buf(),
            width: u64::from(width),
            height: u64::from(height),
        });
    }
    if width == 0 || height == 0 {
        return Err(SceneError::image(
            path,
            format!("the image is {width}x{height}: it has no pixels"),
        ));
    }
    let orientation = decoder
        .orientation()
        .map_err(|error| decode_error(path, error))?;
    let mut image =
        DynamicImage::from_decoder(decoder).map_err(|error| decode_error(path, error))?;
    image.apply_orientation(orientation);
    Ok(image)
}

fn read_limited(path: &Path) -> Result<Vec<u8>, SceneError> {
    let file = std::fs::File::open(path).map_err(|error| SceneError::io(path, error))?;
    let mut bytes = Vec::new();
    file.take(MAX_IMAGE_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|error| SceneError::io(path, error))?;
    if bytes.len() as u64 > MAX_IMAGE_FILE_BYTES {
        return Err(SceneError::image(
            path,
            format!(
                "the file is larger than {} GiB, over the limit for a photo",
                MAX_IMAGE_FILE_BYTES >> 30
            ),
        ));
    }
    Ok(bytes)
}

fn decode_error(path: &Path, error: image::ImageError) -> SceneError {
    match error {
        image::ImageError::Limits(limit) => SceneError::image(
            path,
            format!(
                "the image is over the decoding limits ({limit}; at most {} megapixels)",
                MAX_PIXELS / 1_000_000
            ),
        ),
        other => SceneError::image(path, format!("cannot decode the image: {other}")),
    }
}

/// Refuses a JPEG whose marker structure ends before the end-of-image marker: the JPEG decoder
/// fills a truncated scan with grey rather than failing.
fn check_jpeg_complete(bytes: &[u8], path: &Path) -> Result<(), SceneError> {
    let truncated =
        || SceneError::image(path, "the JPEG file is truncated (no end-of-image marker)");
    let mut at = 2; // after SOI
    loop {
        // Extraneous bytes before a marker are tolerated (as libjpeg does, with a warning);
        // markers may be preceded by fill bytes 0xFF.
        let rest = bytes.get(at..).ok_or_else(truncated)?;
        at += rest.iter().position(|&b| b == 0xFF).ok_or_else(truncated)?;
        while bytes.get(at) == Some(&0xFF) {
            at += 1;
        }
        let marker = *bytes.get(at).ok_or_else(truncated)?;
        at += 1;
        match marker {
            0xD9 => return Ok(()),
            0x01 | 0xD0..=0xD7 => continue,
            _ => {}
        }
        let length_bytes = bytes.get(at..at + 2).ok_or_else(truncated)?;
        let length = usize::from(u16::from_be_bytes([length_bytes[0], length_bytes[1]]));
        if length < 2 {
            return Err(SceneError::image(
                path,
                format!("corrupt JPEG: segment length {length} at byte {at}"),
            ));
        }
        at += length;
        if at > bytes.len() {
            return Err(truncated());
        }
        if marker == 0xDA {
            // Entropy-coded data runs to the next marker that is not a stuffed 0xFF00 or a
            // restart marker.
            loop {
                let next = bytes.get(at..).ok_or_else(truncated)?;
                let offset = next.iter().position(|&b| b == 0xFF).ok_or_else(truncated)?;
                at += offset;
                match bytes.get(at + 1) {
                    None => return Err(truncated()),
                    Some(0x00) | Some(0xD0..=0xD7) | Some(0xFF) => at += 1,
                    Some(_) => break,
                }
            }
        }
    }
}

/// The image's pixels as 8-bit RGB codes, row major.
fn rgb_codes(image: &DynamicImage, path: &Path) -> Result<Vec<[u8; 3]>, SceneError> {
    fn from_u8(samples: &[u8], channels: usize) -> Vec<[u8; 3]> {
        samples
            .chunks_exact(channels)
            .map(|s| {
                if channels < 3 {
                    [s[0]; 3]
                } else {
                    [s[0], s[1], s[2]]
                }
            })
            .collect()
    }
    fn from_u16(samples: &[u16], channels: usize) -> Vec<[u8; 3]> {
        // round(v * 255 / 65535): the fraction is never exactly one half, so adding 32767 and
        // truncating rounds correctly.
        let code = |v: u16| ((u32::from(v) * 255 + 32767) / 65535) as u8;
        samples
            .chunks_exact(channels)
            .map(|s| {
                if channels < 3 {
                    [code(s[0]); 3]
                } else {
                    [code(s[0]), code(s[1]), code(s[2])]
                }
            })
            .collect()
    }
    Ok(match image {
        DynamicImage::ImageLuma8(buffer) => from_u8(buffer.as_raw(), 1),
        DynamicImage::ImageLumaA8(buffer) => from_u8(buffer.as_raw(), 2),
        DynamicImage::ImageRgb8(buffer) => from_u8(buffer.as_raw(), 3),
        DynamicImage::ImageRgba8(buffer) => from_u8(buffer.as_raw(), 4),
        DynamicImage::ImageLuma16(buffer) => from_u16(buffer.as_raw(), 1),
        DynamicImage::ImageLumaA16(buffer) => from_u16(buffer.as_raw(), 2),
        DynamicImage::ImageRgb16(buffer) => from_u16(buffer.as_raw(), 3),
        DynamicImage::ImageRgba16(buffer) => from_u16(buffer.as_raw(), 4),
        other => {
            return Err(SceneError::image(
                path,
                format!(
                    "{:?} pixels are not supported; give an 8- or 16-bit image",
                    other.color()
                ),
            ));
        }
    })
}
