//! `cloudfit mask`: the automatic cloud mask of a photo, written as the PNG files a user can
//! look at, correct by hand and give back to `cloudfit estimate --mask`.

use std::path::{Path, PathBuf};

use cloudfit_atmosphere::photo::{ClassCounts, MaskConfig, PixelClass, cloud_mask};

use crate::EstimateError;
use crate::pipeline::upscale_nearest;

/// The colour of each class in the classes PNG: sky blue, cloud white, other brown.
pub const CLASS_COLOURS: [(PixelClass, [u8; 3]); 3] = [
    (PixelClass::Sky, [40, 110, 230]),
    (PixelClass::Cloud, [255, 255, 255]),
    (PixelClass::Other, [140, 90, 40]),
];

/// What `cloudfit mask` needs.
#[derive(Clone, Debug)]
pub struct MaskJob {
    /// The photo (PNG or JPEG).
    pub photo: PathBuf,
    /// The binary mask to write (PNG: white = cloud, black = sky and other), at the photo's
    /// size, as `cloudfit estimate --mask` takes it.
    pub out: PathBuf,
    /// A PNG of the three classes in the colours of [`CLASS_COLOURS`], at the photo's size.
    pub classes: Option<PathBuf>,
    /// Longest side of the working image the mask is found at (as `cloudfit estimate` does).
    pub max_size: usize,
}

/// What [`run_mask`] found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MaskReport {
    /// The photo's (and the outputs') size in pixels.
    pub size: (usize, usize),
    /// The working size the mask was found at.
    pub working_size: (usize, usize),
    /// The pixels of each class at the working size.
    pub counts: ClassCounts,
}

/// Finds the cloud of `job.photo` as `cloudfit estimate` does when given no mask (at the
/// working size, the cloud that visibly departs from the sky, without the growth into the sky
/// that only widens the sky's fill), scales the classes back up to the photo's size (nearest
/// neighbour) and writes the mask and, when asked, the classes. Both are made before either is
/// written, and each file is written whole or not at all (a temporary file, renamed).
///
/// # Errors
/// An [`EstimateError`] naming the file: an unreadable photo or one that is not an image, a
/// photo without cloud, an output that names an input, a working size under 16 pixels.
pub fn run_mask(job: &MaskJob) -> Result<MaskReport, EstimateError> {
    if job.max_size < 16 {
        return Err(EstimateError::Input(format!(
            "the working size (--max-size) is {} pixels; it must be at least 16",
            job.max_size
        )));
    }
    let mut outputs = vec![job.out.as_path()];
    outputs.extend(job.classes.as_deref());
    for &output in &outputs {
        if !is_png(output) {
            return Err(EstimateError::Input(format!(
                "{}: the output must end in .png",
                output.display()
            )));
        }
        cloudfit_scene::check_output_not_input(output, &[job.photo.as_path()])?;
    }
    if let Some(classes) = &job.classes {
        cloudfit_scene::check_output_not_input(classes, &[job.out.as_path()]).map_err(|_| {
            EstimateError::Input(format!(
                "{}: the mask and the classes would be written to the same file",
                classes.display()
            ))
        })?;
    }
    let photo = cloudfit_scene::load_photo(&job.photo)?;
    let work = photo.resized(job.max_size);
    let (w, h) = (work.width, work.height);
    let config = MaskConfig {
        grow: 0,
        ..MaskConfig::default()
    };
    let mask = cloud_mask(&work.codes, w, h, &config).map_err(|source| EstimateError::Photo {
        path: job.photo.display().to_string(),
        source,
    })?;
    let (full_w, full_h) = (photo.width, photo.height);
    let classes = upscale_nearest(&mask.classes, w, h, full_w, full_h);
    let cloud: Vec<bool> = classes.iter().map(|&c| c == PixelClass::Cloud).collect();
    let colours: Option<Vec<[u8; 3]>> = job
        .classes
        .as_ref()
        .map(|_| classes.iter().map(|&c| class_colour(c)).collect());
    cloudfit_scene::write_mask_png(&job.out, full_w, full_h, &cloud)?;
    if let (Some(path), Some(colours)) = (&job.classes, &colours) {
        cloudfit_scene::write_png_codes(path, full_w, full_h, colours)?;
    }
    Ok(MaskReport {
        size: (full_w, full_h),
        working_size: (w, h),
        counts: mask.counts(),
    })
}

/// The colour of `class` in [`CLASS_COLOURS`].
fn class_colour(class: PixelClass) -> [u8; 3] {
    CLASS_COLOURS
        .iter()
        .find(|(c, _)| *c == class)
        .map_or([0; 3], |(_, colour)| *colour)
}

/// Whether `path` ends in `.png` (any case): the outputs are PNG files.
fn is_png(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("png"))
}
