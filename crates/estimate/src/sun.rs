//! The pixel-by-pixel comparison, and with it the sun's direction when the scene does not give
//! it (the paper's future work, its section 7).
//!
//! A histogram cannot tell where the sun is: lighting a cloud from the left or from the right
//! gives nearly the same colours, only in other places. So this search compares the photo with
//! the render pixel by pixel, over a stratified subset of the photo's cloud pixels, which needs
//! a photo of the volume's own cloud seen by the scene's camera (a synthetic photo, or a volume
//! built to match the photo). The same fit gives every other parameter when the photo is such
//! a photo ([`crate::Comparison`]).
//!
//! For one sun direction and one extinction, the seen radiance of eq. 1 and 4 is, per channel,
//! `I = s I_sky + T (albedo I_l A_p + ambient I_l B_p + s I_sky (E_p - 1))` with the air's
//! transmittance `T = e^(-kappa_s d_c)` and a sky scale `s` (1 unless the sky was read from the
//! photo): linear in (albedo, ambient) for fixed `(T, s)` and in `T` for the rest fixed. A 4 x 4
//! Gram matrix per channel makes every residual O(1); a 2D Nelder-Mead over (albedo, ambient)
//! with the rest in closed form, and a golden-section search over the extinction, give the best
//! fit. Only the sun direction is searched in earnest: first over an even spread of directions
//! over the sky with a coarse sun lattice, then by Nelder-Mead from the best few with finer
//! ones. The view rays are marched once ([`ViewPaths`]); each direction costs one sun lattice
//! and one lookup along the kept paths.

use std::time::Instant;

use cloudfit_integrator::{CloudTerms, Evaluator, EvaluatorConfig, Params};

use crate::pixel_rays::{PixelEvaluator, PixelSamples};
use cloudfit_lightpath::{SunDepthConfig, ViewConfig, ViewPaths};
use glam::DVec3;
use serde::Serialize;

use crate::{EstimateError, Range, Stage};

/// One Nelder-Mead stage of the sun-direction search.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SunStage {
    /// The sun lattice of this stage.
    #[serde(skip)]
    pub lattice: SunDepthConfig,
    /// Directions refined: the best ones found so far, at least twice the previous stage's
    /// spacing apart.
    pub starts: usize,
    /// Direction evaluations per start.
    pub evaluations: usize,
    /// Edge of the first simplex, in degrees.
    pub step_deg: f64,
}

/// Settings of the sun-direction search.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SunSearchConfig {
    /// Cloud pixels compared (a stratified subset of the photo's cloud pixels).
    pub pixels: usize,
    /// Directions tried first, spread evenly (by solid angle) over the sky between the two
    /// elevation bounds.
    pub coarse_directions: usize,
    /// Lowest elevation searched, in degrees.
    pub min_elevation_deg: f64,
    /// Highest elevation searched, in degrees.
    pub max_elevation_deg: f64,
    /// Longest view segment of the kept paths, in voxels.
    pub view_step: f64,
    /// Sun lattice of the coarse directions.
    #[serde(skip)]
    pub coarse_sun: SunDepthConfig,
    /// The refinements after the coarse spread, each from the best of the one before, usually
    /// on finer lattices.
    pub stages: Vec<SunStage>,
    /// Cloud pixels of the final pixel fit, on the full precomputation at the direction found.
    pub final_pixels: usize,
    /// Longest view segment of the final pixel fit's samples, in voxels (on the paper-scale
    /// validate case, worst parameter error 0.648 % at 0.125, 0.653 % at 0.25, 0.676 % at 0.5;
    /// view samples 3.6, 2.1 and 1.4 s).
    pub fit_view_step: f64,
    /// Compare the means of `pixel_block x pixel_block` squares of pixels (all inside the
    /// cloud, aligned to the image's grid, so to JPEG's 8 x 8 blocks) rather than single pixels:
    /// a JPEG drops the finest detail, which a per-pixel fit would read as a weaker light (on
    /// the validate cases' noisy JPEGs, 1: up to 17 % error, 2: 11 %, 4: 3.8 %, 8: 5.4 %, fewer
    /// blocks fitting inside the cloud). 0 chooses: 4 for a JPEG photo or one shrunk to the
    /// working size (whose pixels are area means, the render's point samples), 1 otherwise.
    pub pixel_block: usize,
}

/// Fewest pixels (or blocks) a pixel fit compares.
const MIN_GROUPS: usize = 12;

/// [`EstimateError::Input`] saying `consequence` when `data` has fewer than [`MIN_GROUPS`]
/// pixels (or `block x block` blocks).
fn enough_groups(data: &PixelData, block: usize, consequence: &str) -> Result<(), EstimateError> {
    if data.group_count() >= MIN_GROUPS {
        return Ok(());
    }
    let unit = if block == 1 {
        "pixels".to_string()
    } else {
        format!("{block}x{block} blocks")
    };
    Err(EstimateError::Input(format!(
        "only {} of the photo's cloud {unit} see the volume's cloud: {consequence}",
        data.group_count()
    )))
}

impl SunSearchConfig {
    /// The directions the search plans to evaluate (the coarse spread, then each stage's
    /// budget), for its progress.
    fn planned_evaluations(&self) -> usize {
        self.coarse_directions
            + self
                .stages
                .iter()
                .map(|st| st.starts * st.evaluations)
                .sum::<usize>()
    }
}

impl Default for SunSearchConfig {
    fn default() -> Self {
        Self {
            pixels: 2500,
            coarse_directions: 48,
            min_elevation_deg: 0.0,
            max_elevation_deg: 90.0,
            view_step: 0.5,
            coarse_sun: SunDepthConfig {
                lattice_spacing: 1.5,
                substeps: 1,
                near_field: 0.0,
            },
            stages: vec![
                SunStage {
                    lattice: SunDepthConfig {
                        lattice_spacing: 1.0,
                        substeps: 1,
                        near_field: 0.0,
                    },
                    starts: 2,
                    evaluations: 24,
                    step_deg: 10.0,
                },
                SunStage {
                    lattice: SunDepthConfig {
                        lattice_spacing: 0.5,
                        substeps: 1,
                        near_field: 1.0,
                    },
                    starts: 1,
                    evaluations: 14,
                    step_deg: 1.5,
                },
            ],
            final_pixels: 12_000,
            fit_view_step: 0.25,
            pixel_block: 0,
        }
    }
}

/// The sun direction found, with what it took.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SunEstimate {
    /// How it was found, in words.
    pub method: String,
    /// Unit vector toward the sun.
    pub direction: [f64; 3],
    /// Its azimuth in degrees, in the scene file's convention (0 toward +z, 90 toward +x).
    pub azimuth_deg: f64,
    /// Its elevation in degrees above the horizontal plane.
    pub elevation_deg: f64,
    /// The other parameters of the pixel fit at that direction (the estimate proper comes from
    /// the histogram search that follows).
    pub pixel_fit: Params,
    /// Root mean square of the pixel fit's residual, linear radiance.
    pub rms_residual: f64,
    /// Pixels compared.
    pub pixels: usize,
    /// Sun directions evaluated (each one sun lattice).
    pub directions_evaluated: usize,
    /// Seconds spent.
    pub seconds: f64,
    /// After each direction evaluated: seconds since the search began and the lowest RMS
    /// residual so far (in `report.json` as the history's `"sun"` phase).
    #[serde(skip)]
    pub history: Vec<(f64, f64)>,
}

/// The ranges the pixel fit keeps to.
#[derive(Clone, Copy, Debug)]
pub struct FitRanges {
    /// Extinction.
    pub extinction: Range,
    /// Albedo.
    pub albedo: Range,
    /// Ambient.
    pub ambient: Range,
    /// Air extinction (times the air distance: optical depth).
    pub air_depth: Range,
    /// A factor on the sky radiance per channel: `[1, 1]` for a sky the scene gives, a narrow
    /// range around 1 for a sky read from the photo's 8-bit codes.
    pub sky_scale: Range,
}

/// Azimuth and elevation in degrees of a unit vector (the scene's convention).
pub fn angles_of(direction: DVec3) -> (f64, f64) {
    let d = direction.normalize();
    let azimuth = d.x.atan2(d.z).to_degrees();
    let elevation = d.y.clamp(-1.0, 1.0).asin().to_degrees();
    (azimuth, elevation)
}

/// `count` directions spread evenly by solid angle over the band of elevations (a Fibonacci
/// spiral in `sin(elevation)`).
fn spread_directions(count: usize, min_elevation_deg: f64, max_elevation_deg: f64) -> Vec<DVec3> {
    let lo = min_elevation_deg.to_radians().sin();
    let hi = max_elevation_deg.to_radians().sin();
    let golden_angle = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..count)
        .map(|i| {
            let y = lo + (hi - lo) * (i as f64 + 0.5) / count as f64;
            let r = (1.0 - y * y).max(0.0).sqrt();
            let phi = golden_angle * i as f64;
            DVec3::new(r * phi.sin(), y, r * phi.cos())
        })
        .collect()
}

/// The photo's side of the pixel fit: per compared pixel, the photo's linear radiance and the
/// sky behind it, the pixels in groups (single pixels, or the pixels of one block) whose means
/// are compared.
struct PixelData {
    photo: Vec<[f32; 3]>,
    sky: Vec<[f32; 3]>,
    /// Group `g` is `groups[g]..groups[g + 1]`.
    groups: Vec<u32>,
}

impl PixelData {
    /// The data of `pixels` (row-major indices, each block's pixels one after another when
    /// `block > 1`), grouped by `block x block` squares of the image; blocks that are not
    /// complete are left out. Returns the data and the positions in `pixels` it kept.
    fn grouped(
        pixels: &[u32],
        width: usize,
        block: usize,
        photo: impl Fn(usize) -> [f32; 3],
        sky: impl Fn(usize) -> [f32; 3],
    ) -> (Self, Vec<u32>) {
        let block = block.max(1);
        let block_of = |p: u32| {
            let p = p as usize;
            ((p / width.max(1)) / block, (p % width.max(1)) / block)
        };
        let mut data = PixelData {
            photo: Vec::with_capacity(pixels.len()),
            sky: Vec::with_capacity(pixels.len()),
            groups: vec![0],
        };
        let mut kept = Vec::with_capacity(pixels.len());
        let mut start = 0;
        while start < pixels.len() {
            let id = block_of(pixels[start]);
            let mut end = start + 1;
            while end < pixels.len() && block_of(pixels[end]) == id {
                end += 1;
            }
            if end - start == block * block {
                for position in start..end {
                    data.photo.push(photo(position));
                    data.sky.push(sky(position));
                    kept.push(position as u32);
                }
                data.groups.push(data.photo.len() as u32);
            }
            start = end;
        }
        (data, kept)
    }

    /// Number of groups compared.
    fn group_count(&self) -> usize {
        self.groups.len() - 1
    }
}

/// Sums of products over the pixels, for one channel, of the photo's radiance `y` and the
/// model's four regressors `x = [I_sky, I_l A_p, I_l B_p, I_sky (E_p - 1)]`: the model is
/// `y = s I_sky + T (albedo I_l A_p + ambient I_l B_p + s I_sky (E_p - 1))` with the air's
/// transmittance `T` and a sky scale `s` (1 unless the sky is read from the photo), that is
/// `y = c . x` with `c = [s, T albedo, T ambient, T s]`.
#[derive(Clone, Copy, Debug, Default)]
struct ChannelSums {
    /// `sum x x'`.
    gram: [[f64; 4]; 4],
    /// `sum y x`.
    cross: [f64; 4],
    /// `sum y^2`.
    yy: f64,
}

impl ChannelSums {
    /// Adds one pixel.
    #[inline]
    fn add(&mut self, y: f64, x: [f64; 4]) {
        for i in 0..4 {
            for j in 0..4 {
                self.gram[i][j] += x[i] * x[j];
            }
            self.cross[i] += y * x[i];
        }
        self.yy += y * y;
    }

    /// The squared residual `sum (y - c . x)^2`.
    fn residual_of(&self, c: [f64; 4]) -> f64 {
        let mut quadratic = 0.0;
        for i in 0..4 {
            for j in 0..4 {
                quadratic += c[i] * self.gram[i][j] * c[j];
            }
        }
        let linear: f64 = (0..4).map(|i| c[i] * self.cross[i]).sum();
        self.yy - 2.0 * linear + quadratic
    }

    /// The squared residual at (albedo, ambient, transmittance, sky scale).
    fn residual(&self, albedo: f64, ambient: f64, t: f64, sky_scale: f64) -> f64 {
        self.residual_of(coefficients(albedo, ambient, t, sky_scale))
    }

    /// The best `u` along `c = base + u * along` (unclamped), `None` when flat.
    fn best_along(&self, base: [f64; 4], along: [f64; 4]) -> Option<f64> {
        let mut curvature = 0.0;
        let mut slope = 0.0;
        for i in 0..4 {
            let mut m_base = 0.0;
            let mut m_along = 0.0;
            for j in 0..4 {
                m_base += self.gram[i][j] * base[j];
                m_along += self.gram[i][j] * along[j];
            }
            curvature += along[i] * m_along;
            slope += along[i] * (self.cross[i] - m_base);
        }
        (curvature > 0.0).then(|| slope / curvature)
    }
}

/// The model's coefficients of the regressors.
fn coefficients(albedo: f64, ambient: f64, t: f64, sky_scale: f64) -> [f64; 4] {
    [sky_scale, t * albedo, t * ambient, t * sky_scale]
}

/// The best (transmittance, sky scale) of one channel for (albedo, ambient): for a sky scale
/// the transmittance has a closed form (clamped to its range), and the sky scale, when it may
/// move at all, is found by a golden-section search over its narrow range.
fn best_channel(
    sums: &ChannelSums,
    albedo: f64,
    ambient: f64,
    t_range: (f64, f64),
    sky_range: Range,
) -> (f64, f64) {
    // T for a sky scale s: c = [s, 0, 0, 0] + T [0, albedo, ambient, s].
    let t_for = |sky_scale: f64| -> f64 {
        sums.best_along(
            [sky_scale, 0.0, 0.0, 0.0],
            [0.0, albedo, ambient, sky_scale],
        )
        .map_or(t_range.1, |t| t.clamp(t_range.0, t_range.1))
    };
    if sky_range.width() <= 0.0 {
        let sky_scale = sky_range.min;
        return (t_for(sky_scale), sky_scale);
    }
    let value = |sky_scale: f64| {
        let t = t_for(sky_scale);
        sums.residual(albedo, ambient, t, sky_scale)
    };
    let tolerance = sky_range.width() * 1e-4;
    let (sky_scale, _) = crate::transport::golden(sky_range.min, sky_range.max, tolerance, value);
    (t_for(sky_scale), sky_scale)
}

/// The pixel fit's linear part for one extinction: albedo, ambient, and per channel the air's
/// transmittance and the sky scale.
#[derive(Clone, Copy, Debug)]
struct LinearFit {
    albedo: f64,
    ambient: f64,
    transmittance: [f64; 3],
    /// Only read by the tests: the fit's scale of the sky per channel.
    #[cfg_attr(not(test), allow(dead_code))]
    sky_scale: [f64; 3],
    residual: f64,
}

/// The best [`LinearFit`] for the sums. For a given (albedo, ambient), each channel's
/// transmittance and sky scale follow in closed form (clamped to their ranges); what remains is
/// a smooth function of two variables, minimised by Nelder-Mead from the per-channel
/// unconstrained least squares.
fn fit_linear(sums: &[ChannelSums; 3], ranges: &FitRanges) -> LinearFit {
    let t_range = ((-ranges.air_depth.max).exp(), (-ranges.air_depth.min).exp());
    let channels = |albedo: f64, ambient: f64| -> [(f64, f64); 3] {
        [0, 1, 2].map(|c| best_channel(&sums[c], albedo, ambient, t_range, ranges.sky_scale))
    };
    let (albedo_range, ambient_range) = (ranges.albedo, ranges.ambient);
    let total_yy: f64 = sums.iter().map(|s| s.yy).sum();
    let residual = |x: [f64; 2]| -> f64 {
        let albedo = x[0].clamp(albedo_range.min, albedo_range.max);
        let ambient = x[1].clamp(ambient_range.min, ambient_range.max);
        let fitted = channels(albedo, ambient);
        let inside: f64 = (0..3)
            .map(|c| sums[c].residual(albedo, ambient, fitted[c].0, fitted[c].1))
            .sum();
        // Outside the box: the value at its edge plus a pull back in.
        let outside = (x[0] - albedo).powi(2) + (x[1] - ambient).powi(2);
        inside + outside * (1.0 + total_yy)
    };
    // Start: each channel's unconstrained least squares of `y - I_sky = u a + v b + T e` gives
    // albedo = u / T and ambient = v / T; their mean over the channels.
    let mut start = [0.0; 2];
    let mut counted = 0.0;
    for s in sums {
        let g = &s.gram;
        let m = [
            [g[1][1], g[1][2], g[1][3]],
            [g[2][1], g[2][2], g[2][3]],
            [g[3][1], g[3][2], g[3][3]],
        ];
        let rhs = [1, 2, 3].map(|i| s.cross[i] - g[i][0]);
        if let Some([u, v, t]) = solve3(m, rhs)
            && t > 1e-6
        {
            start[0] += u / t;
            start[1] += v / t;
            counted += 1.0;
        }
    }
    let start = if counted > 0.0 {
        [
            (start[0] / counted).clamp(albedo_range.min, albedo_range.max),
            (start[1] / counted).clamp(ambient_range.min, ambient_range.max),
        ]
    } else {
        [
            0.5 * (albedo_range.min + albedo_range.max),
            0.5 * (ambient_range.min + ambient_range.max),
        ]
    };
    let scale = albedo_range.width().max(ambient_range.width()).max(1e-6);
    let (x, value) = nelder_mead_2d(residual, start, 0.05 * scale, 400, 1e-9 * scale);
    let albedo = x[0].clamp(albedo_range.min, albedo_range.max);
    let ambient = x[1].clamp(ambient_range.min, ambient_range.max);
    let fitted = channels(albedo, ambient);
    LinearFit {
        albedo,
        ambient,
        transmittance: fitted.map(|f| f.0),
        sky_scale: fitted.map(|f| f.1),
        residual: value.max(0.0),
    }
}

/// Solves the 3x3 system `m x = rhs` by Cramer's rule; `None` when it is singular.
fn solve3(m: [[f64; 3]; 3], rhs: [f64; 3]) -> Option<[f64; 3]> {
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(m);
    let size = m.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
    if d.is_nan() || d.abs() <= 1e-14 * size.powi(3) {
        return None;
    }
    Some([0, 1, 2].map(|col| {
        let mut replaced = m;
        for row in 0..3 {
            replaced[row][col] = rhs[row];
        }
        det(replaced) / d
    }))
}

/// Nelder-Mead ([`crate::simplex::minimise`]) on a function of two variables from `start` with
/// an initial simplex of edge `step`, until the simplex is smaller than `tolerance` or
/// `max_evaluations` are spent. Returns the best point and its value.
fn nelder_mead_2d(
    mut f: impl FnMut([f64; 2]) -> f64,
    start: [f64; 2],
    step: f64,
    max_evaluations: usize,
    tolerance: f64,
) -> ([f64; 2], f64) {
    let spent = std::cell::Cell::new(0usize);
    let mut counted = |x: &[f64; 2]| {
        spent.set(spent.get() + 1);
        f(*x)
    };
    let mut simplex: Vec<([f64; 2], f64)> = [
        start,
        [start[0] + step, start[1]],
        [start[0], start[1] + step],
    ]
    .into_iter()
    .map(|x| (x, counted(&x)))
    .collect();
    crate::simplex::minimise(
        &mut simplex,
        &mut counted,
        &|x| x,
        tolerance,
        &mut |_, _| spent.get() < max_evaluations,
    );
    simplex[0]
}

/// The pixel fit at one extinction.
#[derive(Clone, Copy, Debug)]
struct Fit {
    extinction: f64,
    albedo: f64,
    ambient: f64,
    transmittance: [f64; 3],
    residual: f64,
}

impl Fit {
    /// The fit as parameters, the air's transmittance over `air_distance` turned into its
    /// extinction.
    fn params(&self, air_distance: f64) -> Params {
        let air_distance = air_distance.max(1e-300);
        Params {
            extinction: self.extinction,
            albedo: self.albedo,
            ambient: self.ambient,
            air_extinction: self
                .transmittance
                .map(|t| -t.max(1e-300).ln() / air_distance),
        }
    }
}

fn sums_for(terms: &CloudTerms, data: &PixelData, sun_color: [f64; 3]) -> [ChannelSums; 3] {
    let mut sums = [ChannelSums::default(); 3];
    for (c, s) in sums.iter_mut().enumerate() {
        for group in data.groups.windows(2) {
            let (first, last) = (group[0] as usize, group[1] as usize);
            // The group's means of the photo and of the regressors.
            let mut y = 0.0;
            let mut x = [0.0f64; 4];
            for i in first..last {
                let sky = f64::from(data.sky[i][c]);
                y += f64::from(data.photo[i][c]);
                x[0] += sky;
                x[1] += sun_color[c] * f64::from(terms.sun[i]);
                x[2] += sun_color[c] * f64::from(terms.ambient[i]);
                x[3] += sky * (f64::from(terms.transmittance[i]) - 1.0);
            }
            let n = (last - first).max(1) as f64;
            s.add(y / n, x.map(|v| v / n));
        }
    }
    sums
}

/// The best pixel fit over the extinction range for one set of view samples: a scan of `scan`
/// points over the range (or over a bracket of a tenth of the range around `around`), then
/// `steps` golden-section steps around the best point of the scan.
#[allow(clippy::too_many_arguments)]
fn fit_extinction(
    evaluator: &PixelEvaluator<'_>,
    data: &PixelData,
    sun_color: [f64; 3],
    ranges: &FitRanges,
    scan: usize,
    steps: usize,
    around: Option<f64>,
    on_fit: &mut dyn FnMut(&Fit),
) -> Fit {
    let mut at = |extinction: f64| -> Fit {
        let terms = evaluator.terms(extinction);
        let sums = sums_for(&terms, data, sun_color);
        let linear = fit_linear(&sums, ranges);
        let fit = Fit {
            extinction,
            albedo: linear.albedo,
            ambient: linear.ambient,
            transmittance: linear.transmittance,
            residual: linear.residual,
        };
        on_fit(&fit);
        fit
    };
    let range = ranges.extinction;
    let (lo, hi) = match around {
        Some(centre) => {
            let half = 0.05 * range.width();
            (
                (centre - half).max(range.min),
                (centre + half).min(range.max),
            )
        }
        None => (range.min, range.max),
    };
    let n = scan.max(2);
    let grid: Vec<f64> = (0..n)
        .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
        .collect();
    let scanned: Vec<Fit> = grid.iter().map(|&k| at(k)).collect();
    let best_idx = (0..n)
        .min_by(|&a, &b| scanned[a].residual.total_cmp(&scanned[b].residual))
        .unwrap_or(0);
    let mut best = scanned[best_idx];
    let (lo, hi) = (
        grid[best_idx.saturating_sub(1)],
        grid[(best_idx + 1).min(n - 1)],
    );
    // `steps` golden-section steps shrink the bracket to this width.
    let tolerance = (hi - lo) * (0.5 * (5f64.sqrt() - 1.0)).powi(steps as i32);
    crate::transport::golden(lo, hi, tolerance, |extinction| {
        let fit = at(extinction);
        if fit.residual < best.residual {
            best = fit;
        }
        fit.residual
    });
    best
}

/// The pixels compared: the photo's cloud pixels, none clipped in any channel, a stratified
/// subset of at most `max` (row-major indices, increasing). With `block > 1`, the pixels of the
/// complete `block x block` squares of the image whose every pixel qualifies, square by square,
/// whole squares subsampled.
pub(crate) fn usable_pixels(
    photo: &[[f32; 3]],
    photo_mask: &[bool],
    max: usize,
    width: usize,
    block: usize,
) -> Vec<u32> {
    let n = photo_mask.len().min(photo.len());
    let usable = |p: usize| photo_mask[p] && photo[p].iter().all(|&v| v < 0.999);
    let stratified = |items: &[u32], count: usize| -> Vec<u32> {
        if items.len() <= count.max(1) {
            return items.to_vec();
        }
        let stride = items.len() as f64 / count.max(1) as f64;
        (0..count.max(1))
            .map(|i| items[(((i as f64 + 0.5) * stride) as usize).min(items.len() - 1)])
            .collect()
    };
    if block <= 1 || width == 0 {
        let all: Vec<u32> = (0..n).filter(|&p| usable(p)).map(|p| p as u32).collect();
        return stratified(&all, max);
    }
    let height = n / width;
    let (blocks_x, blocks_y) = (width / block, height / block);
    let complete: Vec<u32> = (0..blocks_x * blocks_y)
        .filter(|&b| {
            let (bx, by) = (b % blocks_x, b / blocks_x);
            (0..block * block)
                .all(|k| usable((by * block + k / block) * width + bx * block + k % block))
        })
        .map(|b| b as u32)
        .collect();
    stratified(&complete, max / (block * block))
        .into_iter()
        .flat_map(|b| {
            let (bx, by) = (b as usize % blocks_x, b as usize / blocks_x);
            (0..block * block)
                .map(move |k| ((by * block + k / block) * width + bx * block + k % block) as u32)
        })
        .collect()
}

/// The pixel fit of every other parameter on full view samples (at a known or estimated sun):
/// the extinction by a scan and a golden-section search, albedo, ambient and air in closed
/// form, over at most [`SunSearchConfig::final_pixels`] of the photo's unclipped cloud pixels
/// that the render sees too. Returns the parameters and, after each extinction tried, the
/// seconds since the fit began, the lowest RMS residual so far and the parameters there.
///
/// # Errors
/// [`EstimateError::Input`] when fewer than 50 pixels are usable.
#[allow(clippy::too_many_arguments)]
pub(crate) fn fit_pixels(
    samples: &PixelSamples,
    sky_per_cloud_pixel: &[[f32; 3]],
    photo: &[[f32; 3]],
    photo_mask: &[bool],
    sun_color: [f64; 3],
    air_distance: f64,
    ranges: &FitRanges,
    config: &SunSearchConfig,
) -> Result<(Params, Vec<FitStep>), EstimateError> {
    let block = config.pixel_block.max(1);
    let wanted = usable_pixels(photo, photo_mask, usize::MAX, samples.width, block);
    let mut is_wanted = vec![false; photo.len()];
    for &p in &wanted {
        is_wanted[p as usize] = true;
    }
    // The samples' cloud pixels come in the order they were asked for (block by block).
    let candidates: Vec<u32> = (0..samples.len() as u32)
        .filter(|&i| is_wanted[samples.pixels[i as usize] as usize])
        .collect();
    let subset: Vec<u32> = if block == 1 && candidates.len() > config.final_pixels.max(1) {
        let stride = candidates.len() as f64 / config.final_pixels.max(1) as f64;
        (0..config.final_pixels.max(1))
            .map(|i| candidates[(((i as f64 + 0.5) * stride) as usize).min(candidates.len() - 1)])
            .collect()
    } else {
        candidates
    };
    let pixels: Vec<u32> = subset.iter().map(|&i| samples.pixels[i as usize]).collect();
    let (data, kept) = PixelData::grouped(
        &pixels,
        samples.width,
        block,
        |k| photo[pixels[k] as usize],
        |k| sky_per_cloud_pixel[subset[k] as usize],
    );
    enough_groups(&data, block, "too few to fit")?;
    let subset: Vec<u32> = kept.iter().map(|&k| subset[k as usize]).collect();
    let evaluator = PixelEvaluator::with_subset(samples, &subset, EvaluatorConfig::default());
    let start = Instant::now();
    let mut history: Vec<FitStep> = Vec::new();
    let groups = data.group_count();
    let params_of = |fit: &Fit| fit.params(air_distance);
    let fit = fit_extinction(
        &evaluator,
        &data,
        sun_color,
        ranges,
        9,
        24,
        None,
        &mut |fit| {
            let rms = (fit.residual.max(0.0) / (3 * groups) as f64).sqrt();
            let seconds = start.elapsed().as_secs_f64();
            let step = match history.last() {
                Some(last) if last.rms <= rms => FitStep { seconds, ..*last },
                _ => FitStep {
                    seconds,
                    rms,
                    params: params_of(fit),
                },
            };
            history.push(step);
        },
    );
    Ok((params_of(&fit), history))
}

/// One step of the pixel fit, for the history: seconds since the fit began, the lowest RMS
/// residual so far and the parameters there.
#[derive(Clone, Copy, Debug)]
pub(crate) struct FitStep {
    pub seconds: f64,
    pub rms: f64,
    pub params: Params,
}

/// Estimates the sun's direction from the photo's pixels.
///
/// `photo` holds the photo's linear radiance at the stage's image size, `photo_mask` its cloud
/// pixels (row major), `sky` the sky behind every pixel; `ranges` bound the other parameters.
///
/// # Errors
/// [`EstimateError::Input`] when too few of the photo's cloud pixels see the volume's cloud, or
/// [`EstimateError::Setup`] when a precomputation fails.
pub fn estimate_sun(
    stage: &Stage,
    photo: &[[f32; 3]],
    photo_mask: &[bool],
    sky: &[[f32; 3]],
    ranges: &FitRanges,
    config: &SunSearchConfig,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<SunEstimate, EstimateError> {
    let start = Instant::now();
    let (paths, data, kept) = sun_search_pixels(stage, photo, photo_mask, sky, config)?;
    let sun_color = stage.sun_color;
    let mut evaluated = 0usize;
    let mut history: Vec<(f64, f64)> = Vec::new();
    let rms_of = |residual: f64| (residual.max(0.0) / (3 * data.group_count()) as f64).sqrt();
    let total_steps = config.planned_evaluations();
    // One direction: its lattice, the sun depths along the kept paths, the best extinction
    // (a full scan, or a bracket around a nearby direction's best).
    let mut evaluate = |direction: DVec3,
                        lattice: &SunDepthConfig,
                        around: Option<f64>|
     -> Result<Fit, EstimateError> {
        let sun = stage.sun_depth(direction, lattice)?;
        let samples = paths.samples(stage.grid, &sun);
        let evaluator = PixelEvaluator::centre(Evaluator::with_subset(
            &samples,
            kept.clone(),
            EvaluatorConfig::default(),
        ));
        evaluated += 1;
        progress(evaluated, total_steps);
        // A full scan of extinction, or a narrower one around a nearby direction's best.
        let scan = if around.is_some() { 3 } else { 6 };
        let fit = fit_extinction(
            &evaluator,
            &data,
            sun_color,
            ranges,
            scan,
            10,
            around,
            &mut |_| {},
        );
        let best = history
            .last()
            .map_or(f64::INFINITY, |h: &(f64, f64)| h.1)
            .min(rms_of(fit.residual));
        history.push((start.elapsed().as_secs_f64(), best));
        Ok(fit)
    };

    // Coarse: an even spread over the sky.
    let coarse = spread_directions(
        config.coarse_directions.max(1),
        config.min_elevation_deg,
        config.max_elevation_deg,
    );
    let mut ranked: Vec<(DVec3, Fit)> = Vec::with_capacity(coarse.len());
    for &direction in &coarse {
        let fit = evaluate(direction, &config.coarse_sun, None)?;
        ranked.push((direction, fit));
    }
    let band_y = (
        config.min_elevation_deg.to_radians().sin(),
        config.max_elevation_deg.to_radians().sin(),
    );
    // Mean angular spacing of the spread, in radians.
    let band = (band_y.1 - band_y.0).abs().max(1e-6);
    let mut spacing = (2.0 * std::f64::consts::PI * band / coarse.len().max(1) as f64).sqrt();
    for sun_stage in &config.stages {
        ranked.sort_by(|a, b| a.1.residual.total_cmp(&b.1.residual));
        let mut refined: Vec<(DVec3, Fit)> = Vec::new();
        for start in distinct_starts(&ranked, sun_stage.starts.max(1), 2.0 * spacing) {
            refined.push(refine_direction(start, sun_stage, band_y, &mut evaluate)?);
        }
        ranked = refined;
        spacing = sun_stage.step_deg.to_radians();
    }
    ranked.sort_by(|a, b| a.1.residual.total_cmp(&b.1.residual));
    let Some(&(direction, fit)) = ranked.first() else {
        return Err(EstimateError::Search(
            "the sun search evaluated nothing".into(),
        ));
    };
    let (azimuth_deg, elevation_deg) = angles_of(direction);
    Ok(SunEstimate {
        method: method_text(config, kept.len(), coarse.len()),
        direction: direction.to_array(),
        azimuth_deg,
        elevation_deg,
        pixel_fit: fit.params(stage.air_distance),
        rms_residual: rms_of(fit.residual),
        pixels: kept.len(),
        directions_evaluated: evaluated,
        seconds: start.elapsed().as_secs_f64(),
        history,
    })
}

/// The sun search's pixels: the photo's cloud pixels that are not clipped in any channel (a
/// stratified subset), their view paths, and the photo and sky of those that see the volume's
/// cloud, grouped in blocks, with the kept paths.
///
/// # Errors
/// [`EstimateError::Setup`] when the paths cannot be traced, [`EstimateError::Input`] when too
/// few blocks see the cloud.
fn sun_search_pixels(
    stage: &Stage,
    photo: &[[f32; 3]],
    photo_mask: &[bool],
    sky: &[[f32; 3]],
    config: &SunSearchConfig,
) -> Result<(ViewPaths, PixelData, Vec<u32>), EstimateError> {
    let block = config.pixel_block.max(1);
    let width = stage.camera.width();
    let chosen = usable_pixels(photo, photo_mask, config.pixels, width, block);
    let paths = ViewPaths::new(
        &stage.medium(),
        &stage.camera,
        &chosen,
        &ViewConfig {
            step: config.view_step,
        },
    )
    .map_err(|e| EstimateError::Setup(e.to_string()))?;
    let paths_pixels = paths.cloud_pixels();
    let (data, kept) = PixelData::grouped(
        paths_pixels,
        width,
        block,
        |k| photo[paths_pixels[k] as usize],
        |k| sky[paths_pixels[k] as usize],
    );
    enough_groups(
        &data,
        block,
        "the sun's direction cannot be estimated (check the camera, or give sun.direction)",
    )?;
    Ok((paths, data, kept))
}

/// The best-ranked candidates, at most `count`, each more than `separation` radians from
/// those taken before it: the starts of a stage of the sun search.
fn distinct_starts(ranked: &[(DVec3, Fit)], count: usize, separation: f64) -> Vec<(DVec3, Fit)> {
    let mut starts: Vec<(DVec3, Fit)> = Vec::new();
    for candidate in ranked {
        if starts.len() >= count {
            break;
        }
        if starts
            .iter()
            .all(|s| s.0.angle_between(candidate.0) > separation)
        {
            starts.push(*candidate);
        }
    }
    starts
}

/// A point `x` of the plane tangent to the sky at `start` (spanned by `axes`), as a direction
/// whose height `y` lies inside `band_y`.
fn tangent_direction(start: DVec3, axes: [DVec3; 2], x: [f64; 2], band_y: (f64, f64)) -> DVec3 {
    let d = (start + axes[0] * x[0] + axes[1] * x[1]).normalize();
    let y = d.y.clamp(band_y.0, band_y.1);
    let r = (1.0 - y * y).max(0.0).sqrt();
    let horizontal = DVec3::new(d.x, 0.0, d.z)
        .try_normalize()
        .unwrap_or(DVec3::Z);
    DVec3::new(horizontal.x * r, y, horizontal.z * r)
}

/// The pixel fit of one sun direction with a lattice, near an extinction when one is given.
type EvaluateDirection<'a> =
    dyn FnMut(DVec3, &SunDepthConfig, Option<f64>) -> Result<Fit, EstimateError> + 'a;

/// One start of a stage of the sun search, refined by Nelder-Mead in the plane tangent at it:
/// the best direction this stage evaluated from it (the start itself when none was better;
/// its residual came from another lattice, so only this stage's are compared).
fn refine_direction(
    (start_direction, start_fit): (DVec3, Fit),
    sun_stage: &SunStage,
    band_y: (f64, f64),
    evaluate: &mut EvaluateDirection<'_>,
) -> Result<(DVec3, Fit), EstimateError> {
    let axis_a = start_direction
        .cross(DVec3::Y)
        .try_normalize()
        .unwrap_or(DVec3::X);
    let axes = [axis_a, axis_a.cross(start_direction)];
    let mut failure: Option<EstimateError> = None;
    let mut best: Option<(DVec3, Fit)> = None;
    let mut last_extinction = start_fit.extinction;
    nelder_mead_2d(
        |x| {
            if failure.is_some() {
                return f64::INFINITY;
            }
            let direction = tangent_direction(start_direction, axes, x, band_y);
            match evaluate(direction, &sun_stage.lattice, Some(last_extinction)) {
                Ok(fit) => {
                    last_extinction = fit.extinction;
                    if best.is_none_or(|b| fit.residual < b.1.residual) {
                        best = Some((direction, fit));
                    }
                    fit.residual
                }
                Err(e) => {
                    failure = Some(e);
                    f64::INFINITY
                }
            }
        },
        [0.0, 0.0],
        sun_stage.step_deg.to_radians(),
        sun_stage.evaluations,
        1e-5,
    );
    match failure {
        Some(e) => Err(e),
        None => Ok(best.unwrap_or((start_direction, start_fit))),
    }
}

/// How the sun search ran, for the report.
fn method_text(config: &SunSearchConfig, pixels: usize, coarse: usize) -> String {
    format!(
        "pixel-wise least squares over {} cloud pixels: {} directions spread over elevations {}..{} deg (sun lattice {} voxels), then Nelder-Mead {}",
        pixels,
        coarse,
        config.min_elevation_deg,
        config.max_elevation_deg,
        config.coarse_sun.lattice_spacing,
        config
            .stages
            .iter()
            .map(|st| format!(
                "from the best {} ({} evaluations, lattice {} voxels)",
                st.starts, st.evaluations, st.lattice.lattice_spacing
            ))
            .collect::<Vec<_>>()
            .join(", then ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use cloudfit_scene::sun_direction_from_angles as direction_from_angles;

    #[test]
    fn angles_round_trip() {
        for (az, el) in [(0.0, 30.0), (90.0, 10.0), (-135.0, 60.0), (170.0, 85.0)] {
            let (a, e) = angles_of(direction_from_angles(az, el));
            assert!(
                (a - az).abs() < 1e-9 && (e - el).abs() < 1e-9,
                "{az} {el}: {a} {e}"
            );
        }
    }

    #[test]
    fn spread_covers_the_band_evenly() {
        let dirs = spread_directions(64, 0.0, 90.0);
        assert_eq!(dirs.len(), 64);
        assert!(
            dirs.iter()
                .all(|d| (d.length() - 1.0).abs() < 1e-12 && d.y >= 0.0)
        );
        // Every direction of the hemisphere lies within 20 degrees of one of them.
        for az in (0..360).step_by(15) {
            for el in (0..=90).step_by(10) {
                let probe = direction_from_angles(f64::from(az), f64::from(el));
                let nearest = dirs
                    .iter()
                    .map(|d| d.angle_between(probe).to_degrees())
                    .fold(f64::INFINITY, f64::min);
                assert!(nearest < 20.0, "{az} {el}: {nearest}");
            }
        }
    }

    #[test]
    fn blocks_are_whole_squares_inside_the_mask() {
        // A 12 x 8 image whose mask is a 9 x 7 rectangle at (1, 1): of the six 4 x 4 blocks
        // only the one at (4..8, 4..8) lies inside it.
        let (w, h) = (12, 8);
        let mask: Vec<bool> = (0..w * h)
            .map(|p| (1..10).contains(&(p % w)) && (1..8).contains(&(p / w)))
            .collect();
        let mut photo = vec![[0.5f32; 3]; w * h];
        let pixels = usable_pixels(&photo, &mask, usize::MAX, w, 4);
        let expected: Vec<u32> = (4..8)
            .flat_map(|y| (4..8).map(move |x| (y * w + x) as u32))
            .collect();
        assert_eq!(pixels, expected);
        // A clipped pixel spoils its block.
        photo[5 * w + 6] = [1.0, 0.5, 0.5];
        assert!(usable_pixels(&photo, &mask, usize::MAX, w, 4).is_empty());
        // Groups: complete blocks only, in the order given.
        let mut given = expected.clone();
        given.push(0);
        let (data, kept) = PixelData::grouped(&given, w, 4, |_| [0.1; 3], |_| [0.2; 3]);
        assert_eq!(data.group_count(), 1);
        assert_eq!(kept, (0..16).collect::<Vec<u32>>());
        // One block is too few to fit, and the message says what was counted.
        let message = enough_groups(&data, 4, "too few").unwrap_err().to_string();
        assert!(
            message.contains("only 1 of the photo's cloud 4x4 blocks"),
            "{message}"
        );
    }

    #[test]
    fn linear_fit_recovers_exact_data() {
        // Synthetic regressors and data made from known albedo, ambient, transmittances and sky
        // scales.
        let (albedo, ambient, t, sky_scale) = (0.6, 0.25, [0.8, 0.5, 0.3], [1.01, 0.995, 1.0]);
        let mut sums = [ChannelSums::default(); 3];
        for (c, s) in sums.iter_mut().enumerate() {
            for i in 0..50 {
                let x = i as f64 / 50.0;
                let regressors = [
                    0.4 + 0.1 * c as f64,
                    x * x + 0.1,
                    0.5 * x + 0.05 * c as f64,
                    -(0.3 + 0.2 * x),
                ];
                let y: f64 = coefficients(albedo, ambient, t[c], sky_scale[c])
                    .iter()
                    .zip(regressors)
                    .map(|(a, b)| a * b)
                    .sum();
                s.add(y, regressors);
            }
        }
        for sky_range in [Range::new(0.985, 1.015), Range::new(1.0, 1.0)] {
            let ranges = FitRanges {
                extinction: Range::new(0.0, 1.0),
                albedo: Range::new(0.0, 1.0),
                ambient: Range::new(0.0, 1.0),
                air_depth: Range::new(0.0, 2.0),
                sky_scale: sky_range,
            };
            let fit = fit_linear(&sums, &ranges);
            if sky_range.width() == 0.0 {
                // The sky is held at its value: the fit is no longer exact.
                assert!(fit.residual > 1e-6);
                continue;
            }
            assert!((fit.albedo - albedo).abs() < 1e-5, "{fit:?}");
            assert!((fit.ambient - ambient).abs() < 1e-5, "{fit:?}");
            for c in 0..3 {
                assert!((fit.transmittance[c] - t[c]).abs() < 1e-5, "{fit:?}");
                assert!((fit.sky_scale[c] - sky_scale[c]).abs() < 1e-5, "{fit:?}");
            }
            assert!(fit.residual < 1e-10, "{fit:?}");
        }
    }
}

#[cfg(test)]
mod recovery {
    use super::*;
    use crate::{PrecomputeConfig, SynthSpec, synth_case};
    use cloudfit_histogram::srgb_decode;
    use cloudfit_scene::SkySpec;

    fn small_case() -> crate::SynthCase {
        synth_case(&SynthSpec {
            seed: 3,
            dims: [56, 20, 37],
            width: 128,
            height: 96,
            sun_direction: DVec3::new(0.45, 0.8, -0.4).normalize(),
            sun_color: [1.0, 0.96, 0.9],
            sky: SkySpec::Constant([0.3, 0.5, 0.85]),
            truth: Params {
                extinction: 0.4237,
                albedo: 0.6113,
                ambient: 0.1781,
                air_extinction: [0.3512, 0.6227, 1.1349],
            },
        })
        .unwrap()
    }

    fn stage_of(case: &crate::SynthCase) -> Stage<'_> {
        let sky = case.scene.sky.to_sky().unwrap();
        let spec = &case.spec;
        Stage::new(
            &case.scene,
            spec.width,
            spec.height,
            sky,
            &PrecomputeConfig::default(),
        )
        .unwrap()
    }

    /// The fit's ranges: the paper's.
    fn paper_ranges() -> FitRanges {
        FitRanges {
            extinction: Range::new(0.0, 1.0),
            albedo: Range::new(0.0, 1.0),
            ambient: Range::new(0.0, 1.0),
            air_depth: Range::new(0.0, 2.0),
            sky_scale: Range::new(1.0, 1.0),
        }
    }

    /// On the photo's radiance before rounding, the linear fit at the true sun and extinction
    /// is exact up to f32 storage; the rounding to 8-bit codes alone moves air by ~0.3 %.
    #[test]
    fn pixel_fit_at_the_true_sun_recovers_the_parameters() {
        let case = small_case();
        let spec = &case.spec;
        let stage = stage_of(&case);
        let pixels: Vec<u32> = (0..case.mask.len() as u32)
            .filter(|&p| case.mask[p as usize] && case.photo[p as usize].iter().all(|&c| c < 255))
            .collect();
        // Each pixel the mean of its sub-pixel rays, as the photo's were made.
        let k = crate::PHOTO_SUB_PIXELS;
        let fine = stage.scaled(k, stage.sky.clone()).unwrap();
        let rays = crate::sub_pixels(&pixels, spec.width, k);
        let paths = ViewPaths::new(
            &fine.medium(),
            &fine.camera,
            &rays,
            &ViewConfig { step: 0.25 },
        )
        .unwrap();
        let sun = stage
            .sun_depth(spec.sun_direction, &SunDepthConfig::default())
            .unwrap();
        let samples = PixelSamples {
            rays: paths.samples(stage.grid, &sun).of_pixels(&rays),
            pixels: pixels.clone(),
            rays_per_pixel: k * k,
            width: spec.width,
        }
        .seeing_the_cloud();
        let sky_image = stage.sky_image();
        let kept = &samples.pixels;
        let (data, positions) = PixelData::grouped(
            kept,
            spec.width,
            1,
            |i| case.radiance[kept[i] as usize],
            |i| sky_image[kept[i] as usize],
        );
        assert_eq!(positions.len(), kept.len());
        let evaluator = PixelEvaluator::new(&samples, EvaluatorConfig::default());
        let terms = evaluator.terms(spec.truth.extinction);
        let sums = sums_for(&terms, &data, stage.sun_color);
        let ranges = paper_ranges();
        let fit = fit_linear(&sums, &ranges);
        let (albedo, ambient) = (fit.albedo, fit.ambient);
        let air = fit.transmittance.map(|t| -t.ln());
        let close = |a: f64, b: f64| (a / b - 1.0).abs() < 1e-5;
        assert!(close(albedo, spec.truth.albedo), "{albedo}");
        assert!(close(ambient, spec.truth.ambient), "{ambient}");
        for c in 0..3 {
            assert!(close(air[c], spec.truth.air_extinction[c]), "{air:?}");
        }
    }

    #[test]
    fn finds_the_sun_within_two_degrees() {
        let case = small_case();
        let spec = &case.spec;
        let stage = stage_of(&case);
        let photo: Vec<[f32; 3]> = case.photo.iter().map(|c| c.map(srgb_decode)).collect();
        let ranges = paper_ranges();
        let estimate = estimate_sun(
            &stage,
            &photo,
            &case.mask,
            &stage.sky_image(),
            &ranges,
            &SunSearchConfig::default(),
            &mut |_, _| {},
        )
        .unwrap();
        let error = DVec3::from_array(estimate.direction)
            .angle_between(spec.sun_direction)
            .to_degrees();
        assert!(error < 2.0, "{error} degrees: {estimate:?}");
    }
}
