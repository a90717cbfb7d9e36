//! The photo side: cloud masks of synthetic and real photos, the sky fill, and the errors.

use cloudfit_atmosphere::Sky;
use cloudfit_atmosphere::photo::{
    CloudMask, MaskConfig, PhotoError, PixelClass, cloud_mask, fill_sky, sky_from_photo,
};
use glam::DVec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The sRGB encoding of a linear value, as a real number in [0, 1].
fn encoded(linear: f64) -> f64 {
    let v = linear.clamp(0.0, 1.0);
    if v <= 0.0031308 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// A linear value as the 8-bit code a PNG writer stores (docs/CONVENTIONS.md section 6).
fn encode(linear: f64) -> u8 {
    (255.0 * encoded(linear) + 0.5).floor() as u8
}

/// A standard normal deviate (Box-Muller).
fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The skies synthetic photos are rendered over, in linear RGB.
#[derive(Clone, Copy, Debug)]
enum TestSky {
    /// The same everywhere.
    Constant([f64; 3]),
    /// `base + dx * x + dy * y` in pixel coordinates.
    Linear {
        base: [f64; 3],
        dx: [f64; 3],
        dy: [f64; 3],
    },
    /// `horizon + (zenith - horizon) * max(dir.y, 0)` through a pinhole camera (docs/CONVENTIONS.md
    /// section 3) with a vertical field of view of 40 degrees, pitched up by `pitch_deg`.
    Pinhole {
        zenith: [f64; 3],
        horizon: [f64; 3],
        pitch_deg: f64,
    },
}

impl TestSky {
    fn at(&self, x: usize, y: usize, width: usize, height: usize) -> [f64; 3] {
        match *self {
            TestSky::Constant(c) => c,
            TestSky::Linear { base, dx, dy } => {
                [0, 1, 2].map(|k| base[k] + dx[k] * x as f64 + dy[k] * y as f64)
            }
            TestSky::Pinhole {
                zenith,
                horizon,
                pitch_deg,
            } => {
                let (w, h) = (width as f64, height as f64);
                let tan_half = 20.0_f64.to_radians().tan();
                let pitch = pitch_deg.to_radians();
                let forward = DVec3::new(0.0, pitch.sin(), pitch.cos());
                let right = forward.cross(DVec3::Y).normalize();
                let up = right.cross(forward);
                let u = (2.0 * (x as f64 + 0.5) / w - 1.0) * tan_half * w / h;
                let v = (1.0 - 2.0 * (y as f64 + 0.5) / h) * tan_half;
                let direction = (forward + u * right + v * up).normalize();
                Sky::Gradient { zenith, horizon }.radiance(x, y, direction)
            }
        }
    }

    fn image(&self, width: usize, height: usize) -> Vec<[f64; 3]> {
        (0..width * height)
            .map(|p| self.at(p % width, p / width, width, height))
            .collect()
    }
}

/// A soft round cloud: opacity `peak * (1 - r^2 / R^2)^2` inside radius `R` and zero outside,
/// in the linear colour `colour`.
#[derive(Clone, Copy, Debug)]
struct Blob {
    centre: (f64, f64),
    radius: f64,
    peak: f64,
    colour: [f64; 3],
}

const WHITE: [f64; 3] = [0.92, 0.93, 0.95];
const GREY: [f64; 3] = [0.40, 0.42, 0.46];
const BLUE_SKY: [f64; 3] = [0.30, 0.50, 0.85];

/// A few clouds of a 320 x 240 photo, scaled to `width`: a big bright one, a grey one over it,
/// a faint small one.
fn three_blobs(width: usize) -> Vec<Blob> {
    let s = width as f64 / 320.0;
    vec![
        Blob {
            centre: (110.0 * s, 100.0 * s),
            radius: 70.0 * s,
            peak: 0.95,
            colour: WHITE,
        },
        Blob {
            centre: (150.0 * s, 130.0 * s),
            radius: 40.0 * s,
            peak: 0.8,
            colour: GREY,
        },
        Blob {
            centre: (250.0 * s, 60.0 * s),
            radius: 25.0 * s,
            peak: 0.35,
            colour: WHITE,
        },
    ]
}

/// A synthetic photo: codes with noise, codes without, the bare sky's codes, the true sky
/// (linear), and the cloud footprint (opacity > 0).
struct Synthetic {
    width: usize,
    height: usize,
    codes: Vec<[u8; 3]>,
    clean_codes: Vec<[u8; 3]>,
    sky_codes: Vec<[u8; 3]>,
    sky: Vec<[f64; 3]>,
    footprint: Vec<bool>,
}

impl Synthetic {
    /// Renders `blobs` over `sky` (each composited over the ones before), then adds Gaussian
    /// noise of `noise_codes` code values (seeded) to the encoded values before rounding.
    fn render(
        width: usize,
        height: usize,
        sky: TestSky,
        blobs: &[Blob],
        noise_codes: f64,
        seed: u64,
    ) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let skies = sky.image(width, height);
        let n = width * height;
        let mut photo = Synthetic {
            width,
            height,
            codes: Vec::with_capacity(n),
            clean_codes: Vec::with_capacity(n),
            sky_codes: skies.iter().map(|c| c.map(encode)).collect(),
            sky: skies.clone(),
            footprint: Vec::with_capacity(n),
        };
        for (p, background) in skies.iter().enumerate() {
            let (x, y) = ((p % width) as f64 + 0.5, (p / width) as f64 + 0.5);
            let mut colour = *background;
            let mut covered = false;
            for blob in blobs {
                let (dx, dy) = (x - blob.centre.0, y - blob.centre.1);
                let r2 = (dx * dx + dy * dy) / (blob.radius * blob.radius);
                if r2 < 1.0 {
                    let alpha = blob.peak * (1.0 - r2).powi(2);
                    colour = [0, 1, 2].map(|k| alpha * blob.colour[k] + (1.0 - alpha) * colour[k]);
                    covered = true;
                }
            }
            photo.clean_codes.push(colour.map(encode));
            photo.codes.push(colour.map(|c| {
                let noise = if noise_codes > 0.0 {
                    noise_codes * gaussian(&mut rng)
                } else {
                    0.0
                };
                (255.0 * encoded(c) + 0.5 + noise).floor().clamp(0.0, 255.0) as u8
            }));
            photo.footprint.push(covered);
        }
        photo
    }

    /// The photo through a JPEG encoder at `quality` and back.
    fn through_jpeg(mut self, quality: u8) -> Self {
        let mut bytes = Vec::new();
        let flat: Vec<u8> = self.codes.iter().flatten().copied().collect();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, quality)
            .encode(
                &flat,
                self.width as u32,
                self.height as u32,
                image::ExtendedColorType::Rgb8,
            )
            .expect("jpeg encodes");
        let decoded = image::load_from_memory(&bytes)
            .expect("jpeg decodes")
            .to_rgb8();
        self.codes = decoded.pixels().map(|p| p.0).collect();
        self
    }

    /// The pixels whose noise-free code differs from the bare sky's by at least `codes` values
    /// in some channel: the cloud as far as it is visible.
    fn visible(&self, codes: u8) -> Vec<bool> {
        self.clean_codes
            .iter()
            .zip(&self.sky_codes)
            .map(|(a, b)| (0..3).any(|k| a[k].abs_diff(b[k]) >= codes))
            .collect()
    }

    /// The footprint grown by `radius` pixels (a square).
    fn footprint_grown(&self, radius: usize) -> Vec<bool> {
        let (w, h) = (self.width, self.height);
        (0..w * h)
            .map(|p| {
                let (x, y) = (p % w, p / w);
                (y.saturating_sub(radius)..(y + radius + 1).min(h)).any(|ny| {
                    (x.saturating_sub(radius)..(x + radius + 1).min(w))
                        .any(|nx| self.footprint[ny * w + nx])
                })
            })
            .collect()
    }
}

/// How well a mask matches a synthetic photo.
#[derive(Debug)]
struct Agreement {
    /// Fraction of the pixels at least 2, 3 and 6 codes off the sky that are cloud.
    recall_2: f64,
    recall_3: f64,
    recall_6: f64,
    /// Fraction of the pixels more than 2 pixels outside the footprint that are cloud.
    false_cloud: f64,
}

fn agreement(photo: &Synthetic, mask: &CloudMask) -> Agreement {
    let cloud = mask.cloud();
    let recall = |visible: Vec<bool>| {
        let n = visible.iter().filter(|&&v| v).count();
        let hit = visible
            .iter()
            .zip(&cloud)
            .filter(|(v, c)| **v && **c)
            .count();
        hit as f64 / n.max(1) as f64
    };
    let outside: Vec<bool> = photo.footprint_grown(2).iter().map(|f| !f).collect();
    let n_outside = outside.iter().filter(|&&o| o).count();
    let false_cloud = outside
        .iter()
        .zip(&cloud)
        .filter(|(o, c)| **o && **c)
        .count();
    Agreement {
        recall_2: recall(photo.visible(2)),
        recall_3: recall(photo.visible(3)),
        recall_6: recall(photo.visible(6)),
        false_cloud: false_cloud as f64 / n_outside.max(1) as f64,
    }
}

/// Largest and mean absolute error (linear) of `sky` against the true sky over the pixels
/// `select` picks.
fn fill_error(photo: &Synthetic, sky: &[[f32; 3]], select: &[bool]) -> (f64, f64) {
    let (mut largest, mut sum, mut n) = (0.0_f64, 0.0_f64, 0.0_f64);
    for ((filled, truth), &selected) in sky.iter().zip(&photo.sky).zip(select) {
        if selected {
            for k in 0..3 {
                let e = (f64::from(filled[k]) - truth[k]).abs();
                largest = largest.max(e);
                sum += e;
                n += 1.0;
            }
        }
    }
    (largest, sum / n.max(1.0))
}

fn sky_image(sky: Sky) -> Vec<[f32; 3]> {
    match sky {
        Sky::Image { radiance, .. } => radiance,
        other => panic!("expected an image sky, got {other:?}"),
    }
}

/// The mask config for synthetic photos: no ground, and never overcast.
fn synthetic_config() -> MaskConfig {
    MaskConfig {
        find_ground: false,
        allow_overcast: false,
        ..MaskConfig::default()
    }
}

/// Masks a synthetic photo and fills its sky; prints and returns the agreement and the fill
/// error over the filled part of the footprint.
fn check_synthetic(name: &str, photo: &Synthetic) -> (Agreement, (f64, f64)) {
    let config = synthetic_config();
    let mask =
        cloud_mask(&photo.codes, photo.width, photo.height, &config).expect("a cloud is found");
    let sky =
        sky_image(sky_from_photo(&photo.codes, photo.width, photo.height, &mask).expect("a sky"));
    let filled: Vec<bool> = mask
        .fill_region()
        .iter()
        .zip(&photo.footprint)
        .map(|(a, b)| *a && *b)
        .collect();
    let result = (agreement(photo, &mask), fill_error(photo, &sky, &filled));
    println!(
        "{name}: {:?}, fill error (max, mean) {:?}, {:?}",
        result.0,
        result.1,
        mask.counts()
    );
    result
}

/// The bounds a mask and its sky must meet.
#[derive(Clone, Copy, Debug)]
struct Expected {
    recall_2: f64,
    recall_3: f64,
    recall_6: f64,
    false_cloud: f64,
    fill_max: f64,
    fill_mean: f64,
}

fn check(name: &str, photo: &Synthetic, expected: Expected) {
    let (agreement, (fill_max, fill_mean)) = check_synthetic(name, photo);
    assert!(
        agreement.recall_2 >= expected.recall_2,
        "{name}: {agreement:?}"
    );
    assert!(
        agreement.recall_3 >= expected.recall_3,
        "{name}: {agreement:?}"
    );
    assert!(
        agreement.recall_6 >= expected.recall_6,
        "{name}: {agreement:?}"
    );
    assert!(
        agreement.false_cloud <= expected.false_cloud,
        "{name}: {agreement:?}"
    );
    assert!(
        fill_max <= expected.fill_max && fill_mean <= expected.fill_mean,
        "{name}: fill {fill_max} {fill_mean}"
    );
}

/// A noise-free photo: every pixel 2 codes off the sky is cloud, nothing 2 pixels outside the
/// footprint is, and the sky behind is right to about half a code on average (the photo's own
/// rounding to codes and the sub-threshold edge around the mask set the floor).
const CLEAN: Expected = Expected {
    recall_2: 0.998,
    recall_3: 1.0,
    recall_6: 1.0,
    false_cloud: 1e-3,
    fill_max: 0.02,
    fill_mean: 0.004,
};
/// Gaussian noise of 2 codes: the pixels 3 codes off are nearly all found, 6 codes off all.
const NOISY: Expected = Expected {
    recall_2: 0.8,
    recall_3: 0.85,
    recall_6: 0.999,
    false_cloud: 2e-3,
    fill_max: 0.05,
    fill_mean: 0.015,
};
/// Noise and JPEG at quality 85.
const JPEG: Expected = Expected {
    recall_2: 0.85,
    recall_3: 0.92,
    recall_6: 0.999,
    false_cloud: 5e-3,
    fill_max: 0.05,
    fill_mean: 0.015,
};

/// A kink (the horizon) behind the cloud: the fill smooths over it.
const KINKED: Expected = Expected {
    fill_max: 0.04,
    fill_mean: 0.008,
    ..CLEAN
};
const KINKED_NOISY: Expected = Expected {
    fill_max: 0.05,
    fill_mean: 0.015,
    ..NOISY
};
const KINKED_JPEG: Expected = Expected {
    fill_max: 0.05,
    fill_mean: 0.015,
    ..JPEG
};

const GRADIENT: TestSky = TestSky::Pinhole {
    zenith: [0.15, 0.3, 0.8],
    horizon: [0.7, 0.8, 0.95],
    pitch_deg: 0.0,
};
const PALE_GRADIENT: TestSky = TestSky::Pinhole {
    zenith: [0.2, 0.4, 0.9],
    horizon: [0.8, 0.9, 1.0],
    pitch_deg: 0.0,
};
const RAISED_GRADIENT: TestSky = TestSky::Pinhole {
    zenith: [0.15, 0.3, 0.8],
    horizon: [0.7, 0.8, 0.95],
    pitch_deg: 20.0,
};

#[test]
fn synthetic_masks_on_a_constant_sky() {
    let (w, h) = (320, 240);
    let blobs = three_blobs(w);
    let sky = TestSky::Constant(BLUE_SKY);
    check(
        "constant",
        &Synthetic::render(w, h, sky, &blobs, 0.0, 1),
        CLEAN,
    );
    check(
        "constant, noise",
        &Synthetic::render(w, h, sky, &blobs, 2.0, 2),
        NOISY,
    );
    check(
        "constant, noise, jpeg",
        &Synthetic::render(w, h, sky, &blobs, 2.0, 3).through_jpeg(85),
        JPEG,
    );
}

#[test]
fn synthetic_masks_on_a_gradient_with_the_horizon_in_view() {
    // The camera looks level: below the middle row the sky is the horizon colour, above it
    // brightens to the zenith, and the big cloud straddles the kink.
    let (w, h) = (320, 240);
    let blobs = three_blobs(w);
    check(
        "gradient",
        &Synthetic::render(w, h, GRADIENT, &blobs, 0.0, 4),
        KINKED,
    );
    check(
        "gradient, noise",
        &Synthetic::render(w, h, GRADIENT, &blobs, 2.0, 5),
        KINKED_NOISY,
    );
    check(
        "gradient, noise, jpeg",
        &Synthetic::render(w, h, GRADIENT, &blobs, 2.0, 6).through_jpeg(85),
        KINKED_JPEG,
    );
}

#[test]
fn synthetic_masks_on_pale_and_raised_gradients() {
    // A pale horizon (barely more colourful than the cloud), and a camera pitched up 20 degrees
    // (a gradient over the whole frame).
    let (w, h) = (320, 240);
    let blobs = three_blobs(w);
    check(
        "pale",
        &Synthetic::render(w, h, PALE_GRADIENT, &blobs, 0.0, 7),
        KINKED,
    );
    check(
        "pale, noise",
        &Synthetic::render(w, h, PALE_GRADIENT, &blobs, 2.0, 8),
        KINKED_NOISY,
    );
    check(
        "pale, noise, jpeg",
        &Synthetic::render(w, h, PALE_GRADIENT, &blobs, 2.0, 9).through_jpeg(85),
        KINKED_JPEG,
    );
    check(
        "raised",
        &Synthetic::render(w, h, RAISED_GRADIENT, &blobs, 0.0, 10),
        CLEAN,
    );
    check(
        "raised, noise",
        &Synthetic::render(w, h, RAISED_GRADIENT, &blobs, 2.0, 11),
        NOISY,
    );
}

#[test]
fn a_big_synthetic_photo_goes_through_the_reduced_rounds() {
    // 1024 x 768 is over the size the rounds run at: they run at half size, then at full size.
    let (w, h) = (1024, 768);
    let blobs = three_blobs(w);
    check(
        "big constant",
        &Synthetic::render(w, h, TestSky::Constant(BLUE_SKY), &blobs, 0.0, 12),
        CLEAN,
    );
    check(
        "big gradient, noise",
        &Synthetic::render(w, h, GRADIENT, &blobs, 2.0, 13),
        KINKED_NOISY,
    );
}

#[test]
fn a_photo_without_cloud_is_an_error_naming_the_counts() {
    let photo = Synthetic::render(64, 48, GRADIENT, &[], 2.0, 14);
    let error = cloud_mask(&photo.codes, 64, 48, &synthetic_config()).unwrap_err();
    assert_eq!(
        error,
        PhotoError::NoCloud {
            sky: 64 * 48,
            other: 0
        }
    );
    assert_eq!(
        error.to_string(),
        "no cloud found: 3072 sky pixels and 0 pixels of neither sky nor cloud"
    );
}

#[test]
fn bad_sizes_and_configs_are_errors() {
    let codes = vec![[10_u8, 20, 30]; 12];
    let config = MaskConfig::default();
    assert!(matches!(
        cloud_mask(&codes, 4, 4, &config),
        Err(PhotoError::SizeMismatch {
            buffer: "codes",
            expected: 16,
            actual: 12,
            ..
        })
    ));
    assert_eq!(
        cloud_mask(&[], 0, 5, &config),
        Err(PhotoError::InvalidSize {
            width: 0,
            height: 5
        })
    );
    assert!(matches!(
        cloud_mask(&codes, usize::MAX, 2, &config),
        Err(PhotoError::InvalidSize { .. })
    ));
    let nan = MaskConfig {
        noise_sigmas: f32::NAN,
        ..MaskConfig::default()
    };
    assert!(matches!(
        cloud_mask(&codes, 4, 3, &nan),
        Err(PhotoError::InvalidConfig {
            field: "noise_sigmas",
            ..
        })
    ));
    let no_cell = MaskConfig {
        model_cell: 0,
        ..MaskConfig::default()
    };
    assert!(matches!(
        cloud_mask(&codes, 4, 3, &no_cell),
        Err(PhotoError::InvalidConfig {
            field: "model_cell",
            ..
        })
    ));

    let linear = vec![[0.5_f32; 3]; 12];
    assert!(matches!(
        fill_sky(&linear, 4, 4, &[false; 16]),
        Err(PhotoError::SizeMismatch {
            buffer: "linear",
            ..
        })
    ));
    assert!(matches!(
        fill_sky(&linear, 4, 3, &[false; 11]),
        Err(PhotoError::SizeMismatch {
            buffer: "fill_region",
            ..
        })
    ));
    assert_eq!(
        fill_sky(&linear, 4, 3, &[true; 12]),
        Err(PhotoError::NoSky {
            cloud: 12,
            other: 0
        })
    );
    let mut with_nan = linear.clone();
    with_nan[6] = [f32::NAN, 0.0, 0.0];
    assert_eq!(
        fill_sky(&with_nan, 4, 3, &[false; 12]),
        Err(PhotoError::NonFinite { x: 2, y: 1 })
    );
    // A NaN inside the region is not read.
    let mut region = [false; 12];
    region[6] = true;
    assert!(fill_sky(&with_nan, 4, 3, &region).is_ok());

    assert!(matches!(
        CloudMask::from_cloud(4, 3, &[true; 5]),
        Err(PhotoError::SizeMismatch {
            buffer: "cloud",
            ..
        })
    ));
    let mask = CloudMask::from_cloud(4, 3, &[true; 12]).unwrap();
    assert!(matches!(
        sky_from_photo(&codes, 3, 4, &mask),
        Err(PhotoError::SizeMismatch { buffer: "mask", .. })
    ));
    assert_eq!(
        sky_from_photo(&codes, 4, 3, &mask),
        Err(PhotoError::NoSky {
            cloud: 12,
            other: 0
        })
    );
}

/// Blob-shaped holes (the footprint of [`three_blobs`]) over an exact linear-RGB sky: the fill's
/// largest error behind them, and whether the known pixels came back unchanged.
fn fill_behind_blobs(width: usize, height: usize, sky: TestSky) -> (f64, bool) {
    let truth = sky.image(width, height);
    let linear: Vec<[f32; 3]> = truth.iter().map(|c| c.map(|v| v as f32)).collect();
    let region = Synthetic::render(width, height, sky, &three_blobs(width), 0.0, 0).footprint;
    let filled = fill_sky(&linear, width, height, &region).unwrap();
    let unchanged = filled
        .iter()
        .zip(&linear)
        .zip(&region)
        .all(|((a, b), &r)| r || a == b);
    let error = filled
        .iter()
        .zip(&truth)
        .map(|(a, b)| {
            (0..3)
                .map(|k| (f64::from(a[k]) - b[k]).abs())
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max);
    (error, unchanged)
}

#[test]
fn fill_reproduces_constant_linear_and_pinhole_gradient_skies() {
    let linear = TestSky::Linear {
        base: [0.2, 0.35, 0.7],
        dx: [4e-4, 2e-4, 1e-4],
        dy: [1e-3, 8e-4, 1e-4],
    };
    for (name, sky, bound) in [
        ("constant", TestSky::Constant(BLUE_SKY), 1e-5),
        ("linear", linear, 1e-4),
        ("raised pinhole gradient", RAISED_GRADIENT, 2e-3),
    ] {
        let (error, unchanged) = fill_behind_blobs(320, 240, sky);
        println!("fill of a {name} sky: largest error {error:e}");
        assert!(unchanged, "{name}: known pixels changed");
        assert!(error < bound, "{name}: error {error}");
    }
    // With the horizon in view the sky has a kink the harmonic fill smooths over.
    let (error, _) = fill_behind_blobs(320, 240, GRADIENT);
    println!("fill of a level pinhole gradient (kink behind the cloud): largest error {error:e}");
    assert!(error < 0.03, "kinked gradient: error {error}");
}

#[test]
fn fill_extrapolates_the_trend_where_the_region_has_no_boundary() {
    // Only a patch in the middle is known: the region touches every border, and the plane
    // through the patch carries a linear sky out to them.
    let (w, h) = (120, 90);
    let sky = TestSky::Linear {
        base: [0.3, 0.4, 0.6],
        dx: [1e-3, 5e-4, 0.0],
        dy: [2e-3, 1e-3, 3e-4],
    };
    let truth = sky.image(w, h);
    let linear: Vec<[f32; 3]> = truth.iter().map(|c| c.map(|v| v as f32)).collect();
    let region: Vec<bool> = (0..w * h)
        .map(|p| !((50..70).contains(&(p % w)) && (35..55).contains(&(p / w))))
        .collect();
    let filled = fill_sky(&linear, w, h, &region).unwrap();
    let error = filled
        .iter()
        .zip(&truth)
        .map(|(a, b)| {
            (0..3)
                .map(|k| (f64::from(a[k]) - b[k]).abs())
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max);
    assert!(error < 1e-4, "error {error}");
    // And extrapolation is clamped at zero.
    let falling = TestSky::Linear {
        base: [0.3, 0.3, 0.3],
        dx: [-0.01, 0.0, 0.0],
        dy: [0.0; 3],
    };
    let linear: Vec<[f32; 3]> = falling
        .image(w, h)
        .iter()
        .map(|c| c.map(|v| v as f32))
        .collect();
    let region: Vec<bool> = (0..w * h).map(|p| p % w >= 20).collect();
    let filled = fill_sky(&linear, w, h, &region).unwrap();
    assert!(filled.iter().all(|c| c.iter().all(|&v| v >= 0.0)));
    assert!(
        (filled[w + 25][0] - 0.05).abs() < 1e-4,
        "{:?}",
        filled[w + 25]
    );
}

#[test]
fn sky_from_photo_decodes_the_photo_and_keeps_its_sky() {
    let (w, h) = (160, 120);
    let photo = Synthetic::render(w, h, TestSky::Constant(BLUE_SKY), &three_blobs(w), 0.0, 15);
    let mask = cloud_mask(&photo.codes, w, h, &synthetic_config()).unwrap();
    let sky = sky_image(sky_from_photo(&photo.codes, w, h, &mask).unwrap());
    // A sky pixel is the photo's code decoded with the sRGB curve.
    let p = 5 * w + 5;
    assert_eq!(mask.classes[p], PixelClass::Sky);
    let code = photo.codes[p];
    for k in 0..3 {
        let expected = ((f64::from(code[k]) / 255.0 + 0.055) / 1.055).powf(2.4);
        assert!((f64::from(sky[p][k]) - expected).abs() < 1e-6);
    }
    // Behind the big cloud's centre the constant sky is back to within the codes' rounding.
    let centre = three_blobs(w)[0].centre;
    let behind = sky[centre.1 as usize * w + centre.0 as usize];
    assert_eq!(
        mask.class(centre.0 as usize, centre.1 as usize),
        PixelClass::Cloud
    );
    for k in 0..3 {
        assert!(
            (f64::from(behind[k]) - BLUE_SKY[k]).abs() < 0.005,
            "{behind:?}"
        );
    }
}

/// The photos in the shared data folder, or None (and a note) when it is absent.
fn shared_photo(name: &str) -> Option<(Vec<[u8; 3]>, usize, usize)> {
    let path = format!(
        "{}/../../../shared/data/photos/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    if !std::path::Path::new(&path).exists() {
        println!("skipped: {path} is not there");
        return None;
    }
    let image = image::open(&path).expect("the photo decodes").to_rgb8();
    let (w, h) = (image.width() as usize, image.height() as usize);
    Some((image.pixels().map(|p| p.0).collect(), w, h))
}

/// The mask of a shared photo with the default config, and its class fractions.
fn real_mask(name: &str) -> Option<(CloudMask, [f64; 3], Vec<[u8; 3]>)> {
    let (codes, w, h) = shared_photo(name)?;
    let start = std::time::Instant::now();
    let mask = cloud_mask(&codes, w, h, &MaskConfig::default()).expect("a mask");
    let counts = mask.counts();
    let n = (w * h) as f64;
    let fractions = [
        counts.sky as f64 / n,
        counts.cloud as f64 / n,
        counts.other as f64 / n,
    ];
    println!(
        "{name}: sky, cloud, other fractions {fractions:.3?} in {:?}",
        start.elapsed()
    );
    dump_mask(name, &mask, &codes);
    Some((mask, fractions, codes))
}

/// With `CLOUDFIT_DUMP_MASKS=dir` set, writes the mask over the photo, a third of its size, to
/// `dir/name.png`: sky darkened blue, cloud tinted red, other tinted olive. For looking at.
fn dump_mask(name: &str, mask: &CloudMask, codes: &[[u8; 3]]) {
    let Ok(dir) = std::env::var("CLOUDFIT_DUMP_MASKS") else {
        return;
    };
    let (w, h) = (mask.width / 3, mask.height / 3);
    let mut image = image::RgbImage::new(w as u32, h as u32);
    for y in 0..h {
        for x in 0..w {
            let c = codes[3 * y * mask.width + 3 * x];
            let tinted = match mask.class(3 * x, 3 * y) {
                PixelClass::Sky => [c[0] / 3, c[1] / 3, c[2] / 3 + 60],
                PixelClass::Cloud => [255, c[1] / 2 + 100, c[2] / 2 + 100],
                PixelClass::Other => [c[0] / 4 + 90, c[1] / 4 + 70, c[2] / 4],
            };
            image.put_pixel(x as u32, y as u32, image::Rgb(tinted));
        }
    }
    image
        .save(format!("{dir}/{name}.png"))
        .expect("the mask image is written");
}

fn bottom_row_other(mask: &CloudMask) -> f64 {
    let y = mask.height - 1;
    (0..mask.width)
        .filter(|&x| mask.class(x, y) == PixelClass::Other)
        .count() as f64
        / mask.width as f64
}

#[test]
fn real_photo_cumulus_on_blue_sky() {
    let Some((mask, [sky, cloud, other], _)) = real_mask("kde_Kite_2560x1600.jpg") else {
        return;
    };
    assert!(
        sky > 0.55 && (0.1..0.4).contains(&cloud) && other < 0.02,
        "{sky} {cloud} {other}"
    );
    assert_eq!(
        mask.class(90, 750),
        PixelClass::Cloud,
        "the big cumulus on the left"
    );
    assert_eq!(
        mask.class(2100, 150),
        PixelClass::Cloud,
        "the cumulus top right"
    );
    assert_eq!(mask.class(750, 900), PixelClass::Sky, "deep blue sky");
    assert_eq!(mask.class(1725, 555), PixelClass::Other, "the kite");
}

#[test]
fn real_photo_meadow_horizon_with_cumulus() {
    let Some((mask, [sky, cloud, other], _)) = real_mask("humus_Meadow_negz.jpg") else {
        return;
    };
    assert!(
        other > 0.55 && cloud > 0.2 && sky > 0.04,
        "{sky} {cloud} {other}"
    );
    assert_eq!(bottom_row_other(&mask), 1.0);
    assert_eq!(mask.class(900, 240), PixelClass::Cloud);
    assert_eq!(mask.class(900, 645), PixelClass::Sky);
    assert_eq!(mask.class(600, 1500), PixelClass::Other, "grass");
}

#[test]
fn real_photo_sunset_over_a_lake() {
    let Some((mask, [sky, cloud, other], _)) = real_mask("kde_EveningGlow_2560x1600.jpg") else {
        return;
    };
    assert!(
        other > 0.55 && cloud > 0.1 && sky > 0.03,
        "{sky} {cloud} {other}"
    );
    // The lake, the boats and the shore below the hills are neither sky nor cloud.
    let lower = (mask.height * 2 / 5..mask.height)
        .flat_map(|y| (0..mask.width).map(move |x| (x, y)))
        .filter(|&(x, y)| mask.class(x, y) == PixelClass::Other)
        .count() as f64
        / (mask.width * (mask.height - mask.height * 2 / 5)) as f64;
    assert!(lower > 0.97, "{lower}");
}

#[test]
fn real_photo_storm_overcast_has_no_sky() {
    let Some((mask, [sky, cloud, other], codes)) = real_mask("mate_Storm.jpg") else {
        return;
    };
    assert!(
        sky == 0.0 && cloud > 0.5 && other > 0.2,
        "{sky} {cloud} {other}"
    );
    assert!(bottom_row_other(&mask) > 0.9);
    let error = sky_from_photo(&codes, mask.width, mask.height, &mask).unwrap_err();
    assert!(matches!(error, PhotoError::NoSky { .. }), "{error}");
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig {
            failure_persistence: None,
            ..ProptestConfig::with_cases(48)
        })]

        /// Any sky linear in the pixel coordinates comes back from any fill region that leaves
        /// sky enough to fix the plane (three corners, at least): the trend is that plane, and
        /// the harmonic part has nothing to add to it.
        #[test]
        fn fill_reproduces_linear_skies(
            width in 3_usize..40,
            height in 3_usize..40,
            base in prop::array::uniform3(0.1_f32..0.9),
            slope_x in prop::array::uniform3(-0.005_f32..0.005),
            slope_y in prop::array::uniform3(-0.005_f32..0.005),
            region_seed in any::<u64>(),
            density in 0.0_f64..0.95,
        ) {
            let mut rng = ChaCha8Rng::seed_from_u64(region_seed);
            let mut region: Vec<bool> = (0..width * height).map(|_| rng.random_bool(density)).collect();
            for corner in [0, width - 1, (height - 1) * width] {
                region[corner] = false;
            }
            let sky: Vec<[f32; 3]> = (0..width * height)
                .map(|p| {
                    let (x, y) = ((p % width) as f32, (p / width) as f32);
                    [0, 1, 2].map(|k| base[k] + slope_x[k] * x + slope_y[k] * y)
                })
                .collect();
            let filled = fill_sky(&sky, width, height, &region).unwrap();
            for ((a, b), &r) in filled.iter().zip(&sky).zip(&region) {
                for k in 0..3 {
                    // Known pixels come back as they were; filled ones are clamped at zero.
                    let expected = if r { b[k].max(0.0) } else { b[k] };
                    prop_assert!((a[k] - expected).abs() < 2e-4, "{a:?} vs {b:?}");
                }
            }
        }
    }
}
