//! The sky and cloud of a photograph: which pixels are cloud, and the sky behind them
//! (docs/CONVENTIONS.md section 5, after Dobashi et al. 2010, "Modeling of clouds from a single photograph", the
//! paper's ref. 11).
//!
//! - [`cloud_mask`] sorts the pixels of an 8-bit sRGB photo into [`PixelClass::Sky`],
//!   [`PixelClass::Cloud`] and [`PixelClass::Other`] (ground, trees, water, a kite: neither).
//! - [`fill_sky`] fills a region of a linear image smoothly from the pixels around it.
//! - [`sky_from_photo`] puts the two together: the photo's sky with its cloud (and ground)
//!   replaced by the fill, as a [`Sky::Image`] for eq. 4.
//!
//! Images are row-major buffers (`y * width + x`, `y = 0` at the top). Photos hold sRGB code
//! values; [`sky_from_photo`] decodes them with the standard sRGB curve.
//!
//! # The segmentation
//!
//! Clear sky is smooth, and cloud is what departs from it. So the mask is found by modelling the
//! sky and classifying as cloud every pixel whose colour departs from the model by more than the
//! sky's own noise allows. All colours are code values; chroma is `max - min` of a pixel's codes.
//!
//! 1. Other (if [`MaskConfig::find_ground`]), in cells of [`MaskConfig::model_cell`] pixels.
//!    The dark region reaching the frame's border (a fisheye's surround, a silhouette) is
//!    other. A cell outside that region is ground-like when it has a vegetation colour (green
//!    above blue, red not far above green, not bright), is dark (below 4 % of the
//!    95th-percentile cell luminance) without a deep-blue zenith's saturation, or is rough (its
//!    pixels 6 codes from their neighbours' mean on average) and not bright; a cell counts when
//!    half of the 7 x 3 cells around it do. (The surround of a fisheye is no ground: a mast
//!    reaching into the frame above it would otherwise start a band.) In each column the
//!    horizon is the top of the highest band of such cells with ground below it (a ground-like
//!    foot, or a quarter of the rest), or else the highest cell below which 60 % of the column
//!    is ground-like; a column of ground only has none. A running median over 7 columns and a
//!    closing that fills deep notches narrower than a sixth of the width (a boat, the sun's
//!    reflection) smooth the horizon, and it is placed to the pixel within two cells by the best
//!    split of each column into sky-like and ground-like colours. Everything below it, every
//!    vegetation-coloured pixel, and the sun (a compact clipped blob whose surround fades) with
//!    its glare are [`PixelClass::Other`]: water and boats below a ridge count as ground.
//! 2. First guess from colour: clear sky is coloured (blue, or orange at sunset) and cloud is
//!    nearly neutral. The sky's hue is the mean chroma direction of the most colourful fifth of
//!    the usable pixels, and a pixel's sky saturation `((c - m) . hue) / (m + 64)` (`m` the mean
//!    code, the offset so that dark colours count as less saturated). The pixels above Otsu's
//!    threshold of that saturation (when the split explains 60 % of its variance; else 0.16)
//!    are taken as sky.
//! 3. Sky model: per cell the mean colour of its sky pixels, where at least 75 % of the cell is
//!    sky and no cell around it holds cloud (faint edges not yet found must not leak into the
//!    model); the other cells are filled harmonically twice, with the trend of [`fill_sky`] and
//!    without (flat beyond a kink such as the horizon), each cell taking the fill closer to its
//!    own colour; bilinear between cell centres. Blocks of 4 x 4 known cells, one in every
//!    12 x 12, are left out and predicted to measure the model's own error.
//! 4. Departure test: with residual `r = code - model` per channel, a pixel departs when `|r|`, or
//!    the 3 x 3 mean of `r` (which finds faint edges under noise), exceeds
//!    `max(k hypot(sigma, sigma_model), floor)`: `sigma` is 1.4826 times the median `|r|` over
//!    the current sky (separately for `r` and its 3 x 3 mean), `sigma_model` the model's
//!    cross-validated error less the cell means' own noise, at most 3 codes, `k` is
//!    [`MaskConfig::noise_sigmas`] and the floor [`MaskConfig::min_threshold`] (so that
//!    noise-free synthetic photos work). Within 2.5 `sigma` a pixel is sky; between the two it
//!    is sky while its 3 x 3 mean keeps the sky's colour (sky saturation above the threshold, or
//!    no more than 10 % of the model's lost, or 4 robust standard deviations of the sky's own
//!    saturation about the model). A departing pixel is cloud when its chroma is at most the model's plus
//!    [`MaskConfig::chroma_margin`] and it has no vegetation colour (clouds lie between white,
//!    grey or black and the sky's colour); else it is other (a kite, a bird).
//! 5. Clean-up: cloud specks smaller than [`MaskConfig::min_cloud_pixels`] become sky; sky holes
//!    enclosed by cloud and smaller than [`MaskConfig::max_hole_pixels`] become cloud.
//! 6. Steps 3 to 5 repeat until fewer than 0.1 % of the usable pixels change class, at most
//!    [`MaskConfig::max_iterations`] times. The next model is built from the sky-coloured sky,
//!    and from the paler sky the model explains where it lies below sky-coloured sky (a clear
//!    sky grows paler toward the horizon). A photo over 400 000 pixels goes through the rounds
//!    reduced by a power of two (box means), then through one round at full size (with the
//!    reduced rounds' model error).
//! 7. A cloud component that has kept the colour of the sky around it (even its least
//!    sky-coloured tenth keeps 85 % of the bordering sky's median saturation) is sky: it only
//!    departs from a model extrapolated too far, such as below a horizon's kink.
//! 8. Overcast (if [`MaskConfig::allow_overcast`]): when what passes for sky is grey (median
//!    sky saturation below 0.06), or the cloud holds at least a quarter of the sky and cloud and
//!    its least colourful quarter has at least 0.75 times the chroma of the median sky pixel (a
//!    colour cast over a storm's deck), what passes for sky is only the darker part of a cloud
//!    deck, and every sky pixel becomes cloud.
//! 9. The cloud grows by [`MaskConfig::grow`] pixels into the sky, to take in edges too faint to
//!    pass the test.
//!
//! A photo without cloud is the error [`PhotoError::NoCloud`]. An overcast photo has no sky:
//! its mask is all cloud and other, and [`sky_from_photo`] fails with [`PhotoError::NoSky`].
//! For a synthetic photo (sky and cloud only, rendered), turn [`MaskConfig::find_ground`] and
//! [`MaskConfig::allow_overcast`] off: a cloud's black base at the bottom of the frame could
//! pass for ground, and a frame of only faint cloud for overcast.
//!
//! # The fill
//!
//! [`fill_sky`] keeps the known pixels and gives the others a trend plus the harmonic
//! interpolation of the known pixels' departures from it: the solution of Laplace's equation
//! with the known pixels fixed and a reflecting image border. The trend is a robust plane bent
//! by a robust cubic, the bending held within the range the known pixels show: it makes the fill
//! exact for a sky linear in the pixel coordinates, close for a smoothly curved one, and carries
//! the trend out to the border where the region has no sky on that side. The solver (full
//! multigrid, then conjugate gradients preconditioned by a multigrid V-cycle) converges in a
//! handful of iterations whatever the region's size.

mod colour;
mod fill;
mod fit;
mod ground;
mod morph;
mod segment;
mod srgb;
mod sun_sky;

pub use sun_sky::fill_sky_around_sun;

use thiserror::Error;

use crate::Sky;

/// What a pixel of a photo shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PixelClass {
    /// Clear sky: known sky radiance.
    Sky,
    /// Cloud: compared with the render, and the sky behind it is filled in.
    Cloud,
    /// Neither (ground, trees, water, dark foreground, a kite): ignored, its sky filled in.
    Other,
}

/// How many pixels of each class a [`CloudMask`] holds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ClassCounts {
    /// Clear-sky pixels.
    pub sky: usize,
    /// Cloud pixels.
    pub cloud: usize,
    /// Pixels that are neither.
    pub other: usize,
}

/// A class for every pixel of a photo, row major (`y * width + x`, `y = 0` at the top).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CloudMask {
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// `width * height` classes.
    pub classes: Vec<PixelClass>,
}

impl CloudMask {
    /// A mask from a boolean cloud mask (for example one the user drew): cloud where true, sky
    /// elsewhere.
    ///
    /// # Errors
    /// [`PhotoError::InvalidSize`] for a zero or overflowing size, and
    /// [`PhotoError::SizeMismatch`] when `cloud` does not hold `width * height` values.
    pub fn from_cloud(width: usize, height: usize, cloud: &[bool]) -> Result<Self, PhotoError> {
        check_size("cloud", width, height, cloud.len())?;
        let classes = cloud
            .iter()
            .map(|&c| {
                if c {
                    PixelClass::Cloud
                } else {
                    PixelClass::Sky
                }
            })
            .collect();
        Ok(Self {
            width,
            height,
            classes,
        })
    }

    /// The class of pixel `(x, y)`.
    ///
    /// # Panics
    /// When `(x, y)` lies outside the image.
    pub fn class(&self, x: usize, y: usize) -> PixelClass {
        assert!(
            x < self.width && y < self.height,
            "pixel ({x}, {y}) outside the image"
        );
        self.classes[y * self.width + x]
    }

    /// True for the cloud pixels.
    pub fn cloud(&self) -> Vec<bool> {
        self.classes
            .iter()
            .map(|&c| c == PixelClass::Cloud)
            .collect()
    }

    /// True for the pixels whose sky is unknown and must be filled: cloud and other.
    pub fn fill_region(&self) -> Vec<bool> {
        self.classes.iter().map(|&c| c != PixelClass::Sky).collect()
    }

    /// The number of pixels of each class.
    pub fn counts(&self) -> ClassCounts {
        let mut counts = ClassCounts::default();
        for class in &self.classes {
            match class {
                PixelClass::Sky => counts.sky += 1,
                PixelClass::Cloud => counts.cloud += 1,
                PixelClass::Other => counts.other += 1,
            }
        }
        counts
    }
}

/// The knobs of [`cloud_mask`]; the defaults suit photos and noise-free synthetic images alike.
/// Code values are the photo's 8-bit sRGB codes, 0 to 255.
#[derive(Clone, Debug, PartialEq)]
pub struct MaskConfig {
    /// `k`: a pixel departs from the sky model when a channel's residual exceeds `k` robust
    /// standard deviations of the sky's residuals. Default 4.5 (about 1 in 150 000 noise
    /// pixels a channel passes, and the clean-up removes them). Must be finite and `>= 0`.
    pub noise_sigmas: f32,
    /// The floor of the departure threshold, in code values: the whole threshold on a
    /// noise-free photo. Default 1.5, so that a pixel 2 codes off a clean sky is cloud while
    /// rounding to integer codes is not. Must be finite and `>= 0`.
    pub min_threshold: f32,
    /// How much more chroma (`max - min` of the codes) than the sky behind it a departing pixel
    /// may have and still count as cloud, in code values. Default 20. Must be finite.
    pub chroma_margin: f32,
    /// Most rounds of the sky model; they stop earlier once the classes settle. Default 8.
    pub max_iterations: usize,
    /// Cloud components (8-connected) smaller than this many pixels become sky. Default 6.
    pub min_cloud_pixels: usize,
    /// Sky components (4-connected) enclosed by cloud and smaller than this many pixels become
    /// cloud. Default 64.
    pub max_hole_pixels: usize,
    /// Pixels the final cloud grows by into the sky. Default 1.
    pub grow: usize,
    /// Side, in pixels, of the cells the sky model is averaged over (noise falls as the side).
    /// Default 4. Must be `>= 1`.
    pub model_cell: usize,
    /// Look for ground (and vegetation) and classify it as other. Default true; turn it off for
    /// synthetic photos that show only sky and cloud.
    pub find_ground: bool,
    /// Call the photo overcast (all cloud, no sky) when what passes for sky is not clearly more
    /// colourful than the cloud. Default true; turn it off for synthetic photos.
    pub allow_overcast: bool,
}

impl Default for MaskConfig {
    fn default() -> Self {
        Self {
            noise_sigmas: 4.5,
            min_threshold: 1.5,
            chroma_margin: 20.0,
            max_iterations: 8,
            min_cloud_pixels: 6,
            max_hole_pixels: 64,
            grow: 1,
            model_cell: 4,
            find_ground: true,
            allow_overcast: true,
        }
    }
}

impl MaskConfig {
    /// Checks every knob's range.
    ///
    /// # Errors
    /// [`PhotoError::InvalidConfig`] naming the first knob out of range.
    pub fn validate(&self) -> Result<(), PhotoError> {
        let invalid = |field: &'static str, problem: String| {
            Err(PhotoError::InvalidConfig { field, problem })
        };
        if !(self.noise_sigmas.is_finite() && self.noise_sigmas >= 0.0) {
            return invalid(
                "noise_sigmas",
                format!("{} is not a finite value >= 0", self.noise_sigmas),
            );
        }
        if !(self.min_threshold.is_finite() && self.min_threshold >= 0.0) {
            return invalid(
                "min_threshold",
                format!("{} is not a finite value >= 0", self.min_threshold),
            );
        }
        if !self.chroma_margin.is_finite() {
            return invalid(
                "chroma_margin",
                format!("{} is not finite", self.chroma_margin),
            );
        }
        if self.model_cell == 0 {
            return invalid("model_cell", "0 is not a cell size".to_owned());
        }
        Ok(())
    }
}

/// What went wrong finding the cloud or the sky of a photo.
#[derive(Debug, Error, PartialEq)]
#[non_exhaustive]
pub enum PhotoError {
    /// A buffer does not hold one value per pixel.
    #[error("`{buffer}` holds {actual} pixels but the image is {width} x {height} = {expected}")]
    SizeMismatch {
        /// Which argument.
        buffer: &'static str,
        /// The image width.
        width: usize,
        /// The image height.
        height: usize,
        /// `width * height`.
        expected: usize,
        /// The buffer's length.
        actual: usize,
    },
    /// The image has no pixels, or more than memory can address.
    #[error("an image of {width} x {height} pixels is not valid")]
    InvalidSize {
        /// The image width.
        width: usize,
        /// The image height.
        height: usize,
    },
    /// A [`MaskConfig`] knob is out of range.
    #[error("mask config `{field}`: {problem}")]
    InvalidConfig {
        /// The knob.
        field: &'static str,
        /// What is wrong with it.
        problem: String,
    },
    /// No pixel of the photo departs from its sky.
    #[error("no cloud found: {sky} sky pixels and {other} pixels of neither sky nor cloud")]
    NoCloud {
        /// Sky pixels.
        sky: usize,
        /// Pixels that are neither sky nor cloud.
        other: usize,
    },
    /// There is no known sky to fill from: every pixel is cloud or other.
    #[error(
        "no clear sky to fill from: {cloud} cloud pixels and {other} others; give the sky explicitly"
    )]
    NoSky {
        /// Pixels in the fill region counted as cloud (all of them, for [`fill_sky`]).
        cloud: usize,
        /// Pixels that are neither sky nor cloud.
        other: usize,
    },
    /// A known sky value is NaN or infinite.
    #[error("the sky value at pixel ({x}, {y}) is not finite")]
    NonFinite {
        /// Column.
        x: usize,
        /// Row, from the top.
        y: usize,
    },
}

/// Checks that a buffer of `len` values matches a `width x height` image.
fn check_size(
    buffer: &'static str,
    width: usize,
    height: usize,
    len: usize,
) -> Result<(), PhotoError> {
    let Some(expected) = width.checked_mul(height).filter(|&n| n > 0) else {
        return Err(PhotoError::InvalidSize { width, height });
    };
    if len != expected {
        return Err(PhotoError::SizeMismatch {
            buffer,
            width,
            height,
            expected,
            actual: len,
        });
    }
    Ok(())
}

/// Finds the cloud in an 8-bit sRGB photo: a [`PixelClass`] for every pixel (the method is in
/// the [module docs](self)).
///
/// `codes` holds `width * height` pixels, row major.
///
/// # Errors
/// [`PhotoError::InvalidSize`], [`PhotoError::SizeMismatch`] for a buffer that does not match
/// the size, [`PhotoError::InvalidConfig`], and [`PhotoError::NoCloud`] when no pixel departs
/// from the sky.
///
/// ```
/// use cloudfit_atmosphere::photo::{cloud_mask, MaskConfig, PixelClass};
///
/// // A blue sky with a white square cloud.
/// let (width, height) = (64, 48);
/// let mut codes = vec![[70_u8, 130, 210]; width * height];
/// for y in 16..32 {
///     for x in 24..40 {
///         codes[y * width + x] = [235, 238, 242];
///     }
/// }
/// let mask = cloud_mask(&codes, width, height, &MaskConfig::default())?;
/// assert_eq!(mask.class(30, 20), PixelClass::Cloud);
/// assert_eq!(mask.class(5, 5), PixelClass::Sky);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn cloud_mask(
    codes: &[[u8; 3]],
    width: usize,
    height: usize,
    config: &MaskConfig,
) -> Result<CloudMask, PhotoError> {
    check_size("codes", width, height, codes.len())?;
    config.validate()?;
    let classes = segment::segment(codes, width, height, config);
    let mask = CloudMask {
        width,
        height,
        classes,
    };
    let counts = mask.counts();
    if counts.cloud == 0 {
        return Err(PhotoError::NoCloud {
            sky: counts.sky,
            other: counts.other,
        });
    }
    Ok(mask)
}

/// Radius in pixels of the window over which [`fill_sky`] averages the known pixels' departures
/// from the trend before the fill: an 8-bit photo's sky changes code in steps, and a fill that
/// followed each step at the region's edge would carry up to half a code of error into it.
pub const SKY_SMOOTH_RADIUS: usize = 6;

/// The sky behind a region: `linear` with every pixel of `fill_region` replaced by the harmonic
/// fill from the pixels outside it (their departures from a robust trend averaged over
/// [`SKY_SMOOTH_RADIUS`]), added to the trend (see the [module docs](self)). Pixels outside the
/// region are returned unchanged; filled values are clamped at 0.
///
/// The fill reproduces a sky linear in the pixel coordinates, a constant one included, to f32
/// rounding, and a smooth one (a gradient seen through a pinhole camera) closely.
///
/// # Errors
/// [`PhotoError::InvalidSize`], [`PhotoError::SizeMismatch`] when a buffer does not match the
/// size, [`PhotoError::NoSky`] when every pixel is in the region, and [`PhotoError::NonFinite`]
/// when a value outside the region is NaN or infinite.
///
/// ```
/// use cloudfit_atmosphere::photo::fill_sky;
///
/// // A sky that brightens to the right, with a hole in the middle.
/// let (width, height) = (32, 16);
/// let sky: Vec<[f32; 3]> = (0..width * height)
///     .map(|p| [0.2 + 0.01 * (p % width) as f32, 0.4, 0.8])
///     .collect();
/// let hole: Vec<bool> = (0..width * height)
///     .map(|p| (10..20).contains(&(p % width)) && (4..12).contains(&(p / width)))
///     .collect();
/// let filled = fill_sky(&sky, width, height, &hole)?;
/// assert!((filled[8 * width + 15][0] - sky[8 * width + 15][0]).abs() < 1e-5);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn fill_sky(
    linear: &[[f32; 3]],
    width: usize,
    height: usize,
    fill_region: &[bool],
) -> Result<Vec<[f32; 3]>, PhotoError> {
    check_size("linear", width, height, linear.len())?;
    check_size("fill_region", width, height, fill_region.len())?;
    let n_fill = fill_region.iter().filter(|&&f| f).count();
    if n_fill == fill_region.len() {
        return Err(PhotoError::NoSky {
            cloud: n_fill,
            other: 0,
        });
    }
    if let Some(p) = linear
        .iter()
        .zip(fill_region)
        .position(|(v, &f)| !f && !v.iter().all(|c| c.is_finite()))
    {
        return Err(PhotoError::NonFinite {
            x: p % width,
            y: p / width,
        });
    }
    let (filled, _) = fill::harmonic_fill(
        linear,
        width,
        height,
        fill_region,
        true,
        true,
        SKY_SMOOTH_RADIUS,
    );
    Ok(filled)
}

/// [`fill_sky`] for a photo whose pixels' ray directions are known: first the sky model of the
/// scene file is fitted to the pixels outside the region by least squares, per channel (the
/// gradient `horizon + (zenith - horizon) * max(dir.y, 0)`, a constant when no ray looks up), then
/// what it leaves is filled by [`fill_sky`]'s harmonic fill and added back. The model carries the
/// sky's kink at the horizon, which no smooth function of the pixel coordinates follows, so a
/// gradient sky is filled to within the photo's quantisation.
///
/// `directions` holds each pixel's unit ray direction, row major.
///
/// # Errors
/// As [`fill_sky`], and [`PhotoError::SizeMismatch`] when `directions` does not match the size.
///
/// ```
/// use cloudfit_atmosphere::photo::fill_sky_along;
///
/// // A gradient sky with its horizon across the middle row, and a hole over it.
/// let (width, height) = (40, 30);
/// let directions: Vec<[f32; 3]> = (0..width * height)
///     .map(|p| {
///         let v = 0.5 - (p / width) as f32 / height as f32;
///         let u = (p % width) as f32 / width as f32 - 0.5;
///         let n = (1.0 + u * u + v * v).sqrt();
///         [u / n, v / n, 1.0 / n]
///     })
///     .collect();
/// let sky: Vec<[f32; 3]> = directions
///     .iter()
///     .map(|d| [0, 1, 2].map(|c| 0.7 - (0.5 - 0.1 * c as f32) * d[1].max(0.0)))
///     .collect();
/// let hole: Vec<bool> = (0..width * height)
///     .map(|p| (12..28).contains(&(p % width)) && (8..22).contains(&(p / width)))
///     .collect();
/// let filled = fill_sky_along(&sky, width, height, &hole, &directions)?;
/// for p in 0..width * height {
///     assert!((filled[p][0] - sky[p][0]).abs() < 1e-4);
/// }
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn fill_sky_along(
    linear: &[[f32; 3]],
    width: usize,
    height: usize,
    fill_region: &[bool],
    directions: &[[f32; 3]],
) -> Result<Vec<[f32; 3]>, PhotoError> {
    check_size("linear", width, height, linear.len())?;
    check_size("fill_region", width, height, fill_region.len())?;
    check_size("directions", width, height, directions.len())?;
    // Validates the rest (an empty sky, non-finite values) before anything is fitted.
    fill_sky(linear, width, height, fill_region)?;
    let up = |p: usize| f64::from(directions[p][1]).max(0.0);
    // Normal equations of sky = horizon (1 - m) + zenith m, m = max(dir.y, 0).
    let mut gram = [0.0f64; 3];
    let mut cross = [[0.0f64; 2]; 3];
    for p in (0..width * height).filter(|&p| !fill_region[p]) {
        let m = up(p);
        gram[0] += (1.0 - m) * (1.0 - m);
        gram[1] += (1.0 - m) * m;
        gram[2] += m * m;
        for c in 0..3 {
            let v = f64::from(linear[p][c]);
            cross[c][0] += (1.0 - m) * v;
            cross[c][1] += m * v;
        }
    }
    let det = gram[0] * gram[2] - gram[1] * gram[1];
    let model: [[f64; 2]; 3] = [0, 1, 2].map(|c| {
        if det > 1e-9 * (gram[0] * gram[2]).max(1e-300) {
            [
                (cross[c][0] * gram[2] - cross[c][1] * gram[1]) / det,
                (cross[c][1] * gram[0] - cross[c][0] * gram[1]) / det,
            ]
        } else {
            // No ray looks up (or all do): one constant.
            let total = gram[0] + 2.0 * gram[1] + gram[2];
            let mean = (cross[c][0] + cross[c][1]) / total.max(1e-300);
            [mean, mean]
        }
    });
    let model_at = |p: usize| -> [f32; 3] {
        let m = up(p);
        [0, 1, 2].map(|c| (model[c][0] * (1.0 - m) + model[c][1] * m) as f32)
    };
    Ok(model_plus_filled_residual(
        linear,
        width,
        height,
        fill_region,
        model_at,
    ))
}

/// The sky model `model_at` plus its residual from the photo, the residual filled harmonically
/// over `fill_region` (where the photo shows no sky): the model's shape where nothing is seen,
/// the photo's own departures from it carried smoothly in from the region's edge. Outside the
/// region the photo's `linear` radiance is kept.
fn model_plus_filled_residual(
    linear: &[[f32; 3]],
    width: usize,
    height: usize,
    fill_region: &[bool],
    model_at: impl Fn(usize) -> [f32; 3],
) -> Vec<[f32; 3]> {
    let residual: Vec<[f32; 3]> = (0..width * height)
        .map(|p| {
            let fitted = model_at(p);
            [0, 1, 2].map(|c| linear[p][c] - fitted[c])
        })
        .collect();
    let (filled_residual, _) = fill::harmonic_fill(
        &residual,
        width,
        height,
        fill_region,
        false,
        true,
        SKY_SMOOTH_RADIUS,
    );
    (0..width * height)
        .map(|p| {
            if fill_region[p] {
                let fitted = model_at(p);
                [0, 1, 2].map(|c| (fitted[c] + filled_residual[p][c]).max(0.0))
            } else {
                linear[p]
            }
        })
        .collect()
}

/// The sky behind a photo's cloud as a [`Sky::Image`]: the photo decoded to linear RGB, its
/// cloud and other pixels replaced by [`fill_sky`].
///
/// # Errors
/// [`PhotoError::InvalidSize`], [`PhotoError::SizeMismatch`] when `codes` or the mask does not
/// match `width x height`, and [`PhotoError::NoSky`] when the mask has no sky pixel.
pub fn sky_from_photo(
    codes: &[[u8; 3]],
    width: usize,
    height: usize,
    mask: &CloudMask,
) -> Result<Sky, PhotoError> {
    check_size("codes", width, height, codes.len())?;
    if mask.width != width || mask.height != height {
        return Err(PhotoError::SizeMismatch {
            buffer: "mask",
            width,
            height,
            expected: width.saturating_mul(height),
            actual: mask.width.saturating_mul(mask.height),
        });
    }
    check_size("mask.classes", width, height, mask.classes.len())?;
    let counts = mask.counts();
    if counts.sky == 0 {
        return Err(PhotoError::NoSky {
            cloud: counts.cloud,
            other: counts.other,
        });
    }
    let linear = srgb::decode(codes);
    let radiance = fill_sky(&linear, width, height, &mask.fill_region())?;
    Ok(Sky::Image {
        width,
        height,
        radiance,
    })
}
