//! A case's photo, rendered by the independent reference renderer (cached under
//! `target/validate/cache`, keyed by the case's full description), its masks, and its input
//! files for `cloudfit estimate`.

use std::path::{Path, PathBuf};

use anyhow::Context;
use cloudfit_reference::{
    ReferenceCamera, ReferenceConfig, ReferenceImage, ReferenceParams, ReferenceScene, ReferenceSky,
};
use cloudfit_scene::{CameraSpec, SceneFile, SkySpec, SunSpec, VolumeSpec};
use cloudfit_volume::DensityGrid;
use glam::DVec3;

use super::cases::{Case, SkyKind};

/// Bump when the reference renderer or the photo's making changes what a cached photo holds.
const CACHE_VERSION: u32 = 1;

/// A case's photo and what is known about it.
pub struct CasePhoto {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// The photo's 8-bit sRGB codes, row major.
    pub codes: Vec<[u8; 3]>,
    /// Linear radiance (before rounding), row major.
    pub radiance: Vec<[f64; 3]>,
    /// The exact cloud mask: a pixel whose area a sub-pixel ray with tau > 0 samples.
    pub true_mask: Vec<bool>,
    /// Seconds the reference render took (0 when it came from the cache).
    pub render_seconds: f64,
}

/// The camera of `case` for its `grid`: position, look-at point and up.
pub fn camera_of(case: &Case, grid: &DensityGrid) -> anyhow::Result<(DVec3, DVec3, DVec3)> {
    let bounds = grid
        .nonempty_bounds()
        .with_context(|| format!("case {}: the volume is empty", case.name))?;
    Ok(case.framing.camera(bounds.min, bounds.max))
}

/// FNV-1a, 64 bits: a hash that stays the same from build to build.
fn fnv1a(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325, |hash, byte| {
        (hash ^ u64::from(byte)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Where the cached reference render of `case` lives.
fn cache_dir(root: &Path, case: &Case) -> anyhow::Result<PathBuf> {
    let key = format!(
        "{CACHE_VERSION} {:?} {}",
        ReferenceConfig::default(),
        serde_json::to_string(case)?
    );
    Ok(root.join(format!("{}-{:016x}", case.name, fnv1a(&key))))
}

fn write_f64s(path: &Path, values: impl Iterator<Item = f64>) -> anyhow::Result<()> {
    let bytes: Vec<u8> = values.flat_map(f64::to_le_bytes).collect();
    cloudfit_scene::write_bytes(path, &bytes)?;
    Ok(())
}

fn read_f64s(path: &Path, count: usize) -> Option<Vec<f64>> {
    let bytes = std::fs::read(path).ok()?;
    (bytes.len() == 8 * count).then(|| {
        bytes
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
            .collect()
    })
}

/// The reference render of `case`: from the cache when it holds it, else rendered and cached.
fn reference_image(
    case: &Case,
    grid: &DensityGrid,
    cache_root: &Path,
) -> anyhow::Result<(ReferenceImage, f64)> {
    let dir = cache_dir(cache_root, case)?;
    let n = case.width * case.height;
    let files = ["radiance.f64", "coverage.f64", "opacity.f64"].map(|f| dir.join(f));
    if let (Some(radiance), Some(coverage), Some(opacity)) = (
        read_f64s(&files[0], 3 * n),
        read_f64s(&files[1], n),
        read_f64s(&files[2], n),
    ) {
        return Ok((
            ReferenceImage {
                width: case.width,
                height: case.height,
                radiance: radiance
                    .chunks_exact(3)
                    .map(|c| [c[0], c[1], c[2]])
                    .collect(),
                coverage: coverage.iter().map(|&c| c as f32).collect(),
                opacity,
                mean_depth: vec![0.0; n],
            },
            0.0,
        ));
    }
    let (position, look_at, up) = camera_of(case, grid)?;
    let sky = match &case.sky {
        SkyKind::Constant(color) => ReferenceSky::Constant(*color),
        SkyKind::Gradient { zenith, horizon }
        | SkyKind::FromPhoto {
            zenith, horizon, ..
        } => ReferenceSky::Gradient {
            zenith: *zenith,
            horizon: *horizon,
        },
    };
    let scene = ReferenceScene {
        grid,
        camera: ReferenceCamera {
            position,
            look_at,
            up,
            fov_y_deg: case.framing.fov_y_deg,
            width: case.width,
            height: case.height,
        },
        sun_direction: DVec3::from_array(case.sun_direction),
        sun_color: case.sun_color,
        sky,
        air_distance: case.air_distance,
    };
    let params = ReferenceParams {
        extinction: case.truth.extinction,
        albedo: case.truth.albedo,
        ambient: case.truth.ambient,
        air_extinction: case.truth.air_extinction,
    };
    let start = std::time::Instant::now();
    let mut last = 0;
    let image = cloudfit_reference::render_with_progress(
        &scene,
        &params,
        &ReferenceConfig::default(),
        &mut |done, total| {
            let percent = 100 * done / total.max(1);
            if percent >= last + 10 {
                last = percent;
                eprint!("\r  reference photo of {}: {percent:3}%", case.name);
            }
        },
    )
    .with_context(|| format!("case {}: reference render", case.name))?;
    eprintln!();
    let seconds = start.elapsed().as_secs_f64();
    std::fs::create_dir_all(&dir)?;
    write_f64s(&files[0], image.radiance.iter().flatten().copied())?;
    write_f64s(&files[1], image.coverage.iter().map(|&c| f64::from(c)))?;
    write_f64s(&files[2], image.opacity.iter().copied())?;
    cloudfit_scene::write_bytes(
        &dir.join("case.json"),
        serde_json::to_string_pretty(case)?.as_bytes(),
    )?;
    Ok((image, seconds))
}

/// The sRGB code of linear `value`, rounded as a PNG writer would.
pub fn srgb_code(value: f64) -> u8 {
    let v = value.clamp(0.0, 1.0);
    let encoded = if v < 0.0031308 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    };
    (255.0 * encoded + 0.5).floor().clamp(0.0, 255.0) as u8
}

/// The photo of `case`: the reference render, plus, for a sky outside the scene's models, the
/// rest of that sky seen through the air and the cloud.
pub fn case_photo(case: &Case, grid: &DensityGrid, cache_root: &Path) -> anyhow::Result<CasePhoto> {
    let (image, render_seconds) = reference_image(case, grid, cache_root)?;
    let mut radiance = image.radiance.clone();
    if let SkyKind::FromPhoto {
        lateral,
        glow,
        glow_width_deg,
        ..
    } = &case.sky
    {
        // The rest of the sky is smooth: at each pixel's centre, seen through the cloud (its
        // opacity) and the air as eq. 4 sees the sky: I += S (1 - t_air opacity).
        let (position, look_at, up) = camera_of(case, grid)?;
        let camera = ReferenceCamera {
            position,
            look_at,
            up,
            fov_y_deg: case.framing.fov_y_deg,
            width: case.width,
            height: case.height,
        };
        let sun = DVec3::from_array(case.sun_direction).normalize();
        let air = case
            .truth
            .air_extinction
            .map(|a| (-a * case.air_distance).exp());
        for (p, pixel) in radiance.iter_mut().enumerate() {
            let (x, y) = ((p % case.width) as f64 + 0.5, (p / case.width) as f64 + 0.5);
            let direction = camera.direction(x, y)?;
            let angle = direction.angle_between(sun).to_degrees();
            let bump = (-(angle / glow_width_deg).powi(2)).exp();
            for c in 0..3 {
                let extra = lateral[c] * direction.x + glow[c] * bump;
                pixel[c] += extra * (1.0 - air[c] * image.opacity[p]);
            }
        }
    }
    Ok(CasePhoto {
        width: case.width,
        height: case.height,
        codes: radiance.iter().map(|p| p.map(srgb_code)).collect(),
        radiance,
        true_mask: image.cloud_mask(),
        render_seconds,
    })
}

/// `mask` eroded (`radius < 0`) or dilated (`radius > 0`) by `|radius|` pixels (a disc).
pub fn morphed(mask: &[bool], width: usize, height: usize, radius: i32) -> Vec<bool> {
    let r = radius.unsigned_abs() as isize;
    let grow = radius > 0;
    (0..width * height)
        .map(|p| {
            let (x, y) = ((p % width) as isize, (p / width) as isize);
            let mut hit = false;
            for dy in -r..=r {
                for dx in -r..=r {
                    if dx * dx + dy * dy > r * r {
                        continue;
                    }
                    let (xx, yy) = (x + dx, y + dy);
                    let inside =
                        xx >= 0 && yy >= 0 && (xx as usize) < width && (yy as usize) < height;
                    let value = inside && mask[yy as usize * width + xx as usize];
                    // Dilation: any cloud near; erosion: any sky near.
                    hit |= if grow { value } else { !value };
                }
            }
            if grow { hit } else { !hit }
        })
        .collect()
}

/// The input files of one case.
pub struct CaseFiles {
    /// `scene.json`.
    pub scene: PathBuf,
    /// `photo.png`.
    pub photo: PathBuf,
    /// `mask-true.png`, `mask-eroded.png`, `mask-dilated.png`.
    pub masks: [PathBuf; 3],
}

/// Writes `case`'s inputs into `dir`: the volume, the scene (the sky as the case gives it, or
/// `"photo"`), the photo and the three masks.
pub fn write_inputs(
    case: &Case,
    grid: &DensityGrid,
    photo: &CasePhoto,
    dir: &Path,
) -> anyhow::Result<CaseFiles> {
    std::fs::create_dir_all(dir)?;
    let (position, look_at, up) = camera_of(case, grid)?;
    cloudfit_volume::write_volume(&dir.join("volume.npy"), grid)?;
    let scene = SceneFile {
        path: dir.join("scene.json"),
        base_dir: dir.to_path_buf(),
        volume: VolumeSpec {
            path: PathBuf::from("volume.npy"),
            grid: None,
            voxel_size: Some(grid.voxel_size()),
            origin: Some(grid.origin()),
            density_scale: 1.0,
        },
        camera: CameraSpec {
            position,
            look_at,
            up,
            fov_y_deg: case.framing.fov_y_deg,
            width: Some(case.width),
            height: Some(case.height),
        },
        sun: SunSpec {
            direction: Some(DVec3::from_array(case.sun_direction)),
            color: case.sun_color,
        },
        sky: match &case.sky {
            SkyKind::Constant(color) => SkySpec::Constant(*color),
            SkyKind::Gradient { zenith, horizon } => SkySpec::Gradient {
                zenith: *zenith,
                horizon: *horizon,
            },
            SkyKind::FromPhoto { .. } => SkySpec::Photo,
        },
        atmosphere_distance: case.air_distance,
        ranges: Default::default(),
    };
    cloudfit_scene::write_scene(&scene.path, &scene)?;
    cloudfit_scene::write_params(&dir.join("truth.json"), &case.truth, None)?;
    let (w, h) = (photo.width, photo.height);
    let photo_path = dir.join("photo.png");
    cloudfit_scene::write_png_codes(&photo_path, w, h, &photo.codes)?;
    let masks = [
        ("mask-true.png", photo.true_mask.clone()),
        ("mask-eroded.png", morphed(&photo.true_mask, w, h, -2)),
        ("mask-dilated.png", morphed(&photo.true_mask, w, h, 2)),
    ];
    let mut paths = Vec::new();
    for (name, mask) in masks {
        let path = dir.join(name);
        cloudfit_scene::write_mask_png(&path, w, h, &mask)?;
        paths.push(path);
    }
    let [a, b, c]: [PathBuf; 3] = paths
        .try_into()
        .map_err(|_| anyhow::anyhow!("three masks"))?;
    Ok(CaseFiles {
        scene: scene.path,
        photo: photo_path,
        masks: [a, b, c],
    })
}
