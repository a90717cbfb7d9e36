//! Output files, each written whole or not at all, and the check that an output is no input.

use std::fs;
use std::io::{Cursor, Write};
use std::path::{Path, PathBuf};

use cloudfit_histogram::srgb_code;
use image::{ExtendedColorType, ImageEncoder};
use serde::Serialize;

use crate::{MAX_PIXELS, SceneError};

/// Writes `bytes` to `path` whole or not at all: into `<name>.tmp-<pid>` in the same folder,
/// flushed to disk, then renamed over `path` (replacing an existing file in one step). The
/// temporary file is removed when anything fails.
///
/// # Errors
/// [`SceneError::Io`] naming `path` (not the temporary file, which the user never named) when
/// writing or renaming fails.
pub fn write_bytes(path: &Path, bytes: &[u8]) -> Result<(), SceneError> {
    let file_name = path.file_name().ok_or_else(|| SceneError::Io {
        path: path.to_path_buf(),
        error: std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "the output path has no file name",
        ),
    })?;
    let mut temp_name = file_name.to_os_string();
    temp_name.push(format!(".tmp-{}", std::process::id()));
    let temp = path.with_file_name(temp_name);
    let result = write_and_sync(&temp, bytes)
        .and_then(|()| fs::rename(&temp, path))
        .map_err(|error| SceneError::io(path, error));
    if result.is_err() {
        // Best effort: the temporary file may not exist if creating it failed.
        let _ = fs::remove_file(&temp);
    }
    result
}

fn write_and_sync(temp: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut file = fs::File::create(temp)?;
    file.write_all(bytes)?;
    file.sync_all()
}

/// Writes any serialisable value as pretty JSON (two-space indent, a final newline), whole.
///
/// # Errors
/// [`SceneError::Json`] when the value cannot be encoded (a map with non-string keys);
/// [`SceneError::Io`] as [`write_bytes`].
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<(), SceneError> {
    let mut text = serde_json::to_vec_pretty(value).map_err(|error| SceneError::Json {
        path: path.to_path_buf(),
        error,
    })?;
    text.push(b'\n');
    write_bytes(path, &text)
}

/// Checks that `len` pixels make a `width x height` image of at most [`MAX_PIXELS`] pixels.
fn check_buffer(path: &Path, width: usize, height: usize, len: usize) -> Result<(), SceneError> {
    let count = width
        .checked_mul(height)
        .filter(|&n| n > 0 && n <= MAX_PIXELS)
        .ok_or_else(|| {
            SceneError::buffer(
                path,
                format!(
                    "an image of {width}x{height} pixels is empty or over {} megapixels",
                    MAX_PIXELS / 1_000_000
                ),
            )
        })?;
    if count != len {
        return Err(SceneError::buffer(
            path,
            format!("{len} pixels given for a {width}x{height} image, which needs {count}"),
        ));
    }
    if u32::try_from(width).is_err() || u32::try_from(height).is_err() {
        return Err(SceneError::buffer(
            path,
            format!("{width}x{height} is too wide or tall for an image file"),
        ));
    }
    Ok(())
}

/// Writes a linear float RGB OpenEXR image (f32 channels R, G, B, lossless RLE), whole.
///
/// `pixels[y * width + x]` is pixel `(x, y)`, `y = 0` at the top.
///
/// # Errors
/// [`SceneError::Buffer`] when `pixels.len() != width * height` or the image is empty;
/// [`SceneError::Image`] when encoding fails; [`SceneError::Io`] as [`write_bytes`].
pub fn write_exr(
    path: &Path,
    width: usize,
    height: usize,
    pixels: &[[f32; 3]],
) -> Result<(), SceneError> {
    use exr::prelude::{Image, SpecificChannels, Vec2, WritableImage};
    check_buffer(path, width, height, pixels.len())?;
    let channels = SpecificChannels::rgb(|Vec2(x, y): Vec2<usize>| {
        let [r, g, b] = pixels[y * width + x];
        (r, g, b)
    });
    let image = Image::from_channels((width, height), channels);
    let mut bytes = Vec::new();
    // One thread: the parallel encoder writes the blocks in the order they finish, so the same
    // image would give files that differ from run to run.
    image
        .write()
        .non_parallel()
        .to_buffered(Cursor::new(&mut bytes))
        .map_err(|error| {
            SceneError::image(path, format!("cannot encode the EXR image: {error}"))
        })?;
    write_bytes(path, &bytes)
}

/// Reads an OpenEXR image's R, G, B channels as linear f32 (alpha and other channels ignored):
/// `(width, height, pixels)`, row major, `y = 0` at the top.
///
/// # Errors
/// [`SceneError::Io`] when the file cannot be read; [`SceneError::Image`] when it is not an EXR
/// image with R, G and B channels; [`SceneError::ImageTooLarge`] when its header claims more than
/// [`MAX_PIXELS`] pixels.
pub fn read_exr(path: &Path) -> Result<(usize, usize, Vec<[f32; 3]>), SceneError> {
    use exr::prelude::{MetaData, Vec2, read_first_rgba_layer_from_file};
    let exr_error = |error: exr::error::Error| match error {
        exr::error::Error::Io(error) => SceneError::io(path, error),
        other => SceneError::image(path, format!("cannot decode the EXR image: {other}")),
    };
    // Check the claimed size before anything allocates for it.
    let meta = MetaData::read_from_file(path, false).map_err(exr_error)?;
    for header in &meta.headers {
        let Vec2(width, height) = header.layer_size;
        if width.saturating_mul(height) > MAX_PIXELS {
            return Err(SceneError::ImageTooLarge {
                path: path.to_path_buf(),
                width: width as u64,
                height: height as u64,
            });
        }
    }
    let image = read_first_rgba_layer_from_file(
        path,
        |size, _| (size.0, vec![[0.0f32; 3]; size.0 * size.1]),
        |(width, pixels): &mut (usize, Vec<[f32; 3]>),
         Vec2(x, y),
         (r, g, b, _a): (f32, f32, f32, f32)| {
            pixels[y * *width + x] = [r, g, b];
        },
    )
    .map_err(exr_error)?;
    let Vec2(width, height) = image.layer_data.size;
    let (_, pixels) = image.layer_data.channel_data.pixels;
    Ok((width, height, pixels))
}

/// Writes linear RGB as an 8-bit sRGB PNG, whole: each channel clamped to [0, 1], sRGB-encoded and
/// rounded to a code exactly as docs/CONVENTIONS.md section 6 says: `cloudfit_histogram::srgb_code`, the
/// codes the histogram metric bins.
///
/// # Errors
/// As [`write_png_codes`].
pub fn write_png_linear(
    path: &Path,
    width: usize,
    height: usize,
    pixels: &[[f32; 3]],
) -> Result<(), SceneError> {
    check_buffer(path, width, height, pixels.len())?;
    let codes: Vec<[u8; 3]> = pixels.iter().map(|p| p.map(srgb_code)).collect();
    write_png_codes(path, width, height, &codes)
}

/// Writes 8-bit RGB code values as a PNG, whole.
///
/// # Errors
/// [`SceneError::Buffer`] when `codes.len() != width * height` or the image is empty;
/// [`SceneError::Image`] when encoding fails; [`SceneError::Io`] as [`write_bytes`].
pub fn write_png_codes(
    path: &Path,
    width: usize,
    height: usize,
    codes: &[[u8; 3]],
) -> Result<(), SceneError> {
    check_buffer(path, width, height, codes.len())?;
    let samples: Vec<u8> = codes.iter().flatten().copied().collect();
    write_png(path, width, height, &samples, ExtendedColorType::Rgb8)
}

/// Writes a mask as an 8-bit gray PNG, whole: 255 (white) for `true` (cloud), 0 for `false`, the
/// form [`crate::load_mask`] reads back.
///
/// # Errors
/// As [`write_png_codes`].
pub fn write_mask_png(
    path: &Path,
    width: usize,
    height: usize,
    mask: &[bool],
) -> Result<(), SceneError> {
    check_buffer(path, width, height, mask.len())?;
    let samples: Vec<u8> = mask.iter().map(|&m| if m { 255 } else { 0 }).collect();
    write_png(path, width, height, &samples, ExtendedColorType::L8)
}

fn write_png(
    path: &Path,
    width: usize,
    height: usize,
    samples: &[u8],
    color: ExtendedColorType,
) -> Result<(), SceneError> {
    let mut bytes = Vec::new();
    // check_buffer has made sure both sides fit in u32.
    image::codecs::png::PngEncoder::new(&mut bytes)
        .write_image(samples, width as u32, height as u32, color)
        .map_err(|error| {
            SceneError::image(path, format!("cannot encode the PNG image: {error}"))
        })?;
    write_bytes(path, &bytes)
}

/// Refuses an output path that names the same file as one of the inputs.
///
/// Paths are compared canonicalised (symbolic links and `..` resolved). The output may not exist
/// yet: then its folder is canonicalised and its file name appended (or, when the folder does not
/// exist either, the absolute path is compared as written). On Unix an existing output that is a
/// hard link to an input is refused too. Inputs that do not exist are skipped.
///
/// # Errors
/// [`SceneError::OutputIsInput`] naming both paths.
pub fn check_output_not_input(output: &Path, inputs: &[&Path]) -> Result<(), SceneError> {
    let output_canonical = canonical_or_absolute(output);
    for &input in inputs {
        let Ok(input_canonical) = fs::canonicalize(input) else {
            continue;
        };
        if output_canonical.as_ref() == Some(&input_canonical) || same_file(output, input) {
            return Err(SceneError::OutputIsInput {
                output: output.to_path_buf(),
                input: input.to_path_buf(),
            });
        }
    }
    Ok(())
}

fn canonical_or_absolute(path: &Path) -> Option<PathBuf> {
    if let Ok(canonical) = fs::canonicalize(path) {
        return Some(canonical);
    }
    let parent = match path.parent() {
        Some(parent) if !parent.as_os_str().is_empty() => parent,
        _ => Path::new("."),
    };
    match (fs::canonicalize(parent), path.file_name()) {
        (Ok(parent), Some(name)) => Some(parent.join(name)),
        _ => std::path::absolute(path).ok(),
    }
}

#[cfg(unix)]
fn same_file(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (fs::metadata(a), fs::metadata(b)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_file(_: &Path, _: &Path) -> bool {
    false
}
