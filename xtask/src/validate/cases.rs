//! The validation cases: seeded draws of what a user varies (the volume, the framing, the sun,
//! the sky, the haze and the parameters), in a tuning set that defaults may be chosen on and a
//! held-out set that no default was chosen on.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use cloudfit_integrator::Params;
use cloudfit_volume::DensityGrid;
use glam::DVec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// Which set a case belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Set {
    /// Cases that defaults may be tuned on.
    Tuning,
    /// Cases that no default was chosen on: the figures to report.
    HeldOut,
}

impl Set {
    /// The table's label.
    pub fn label(self) -> &'static str {
        match self {
            Set::Tuning => "tuning",
            Set::HeldOut => "held-out",
        }
    }
}

/// The seeds of the tuning set.
pub const TUNING_SEEDS: [u64; 8] = [1, 2, 3, 4, 5, 6, 7, 8];

/// The seeds of the held-out set (docs/PERFORMANCE.md, "Validation", says which defaults each
/// part of it predates).
pub const HELD_OUT_SEEDS: [u64; 12] = [101, 102, 103, 104, 105, 106, 107, 108, 109, 110, 111, 112];

/// The seeds `--quick` runs: one of each volume kind that needs no data from outside the
/// repository, and one Disney cloud where it is present.
pub const QUICK_SEEDS: [u64; 3] = [1, 2, 3];

/// The cloud a case renders.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum VolumeKind {
    /// [`cloudfit_volume::procedural::cumulus`] of these dimensions.
    Cumulus {
        /// The generator's seed.
        seed: u64,
        /// Voxel counts.
        dims: [usize; 3],
    },
    /// [`cloudfit_volume::procedural::stratocumulus`] of these dimensions.
    Stratocumulus {
        /// The generator's seed.
        seed: u64,
        /// Voxel counts.
        dims: [usize; 3],
    },
    /// The Walt Disney Animation Studios cloud (sixteenth resolution), averaged down by 2 on
    /// each axis, at this voxel size: a thin (translucent) or a thick cloud.
    Disney {
        /// World units per voxel of the averaged grid.
        voxel_size: f64,
    },
}

impl VolumeKind {
    /// The table's label.
    pub fn label(&self) -> String {
        match self {
            VolumeKind::Cumulus { .. } => "cumulus".into(),
            VolumeKind::Stratocumulus { .. } => "strato".into(),
            VolumeKind::Disney { voxel_size } => format!("disney x{voxel_size}"),
        }
    }
}

/// Where the Disney cloud is read from: the clone's own copy in `examples/disney/data/` (where
/// the README says to put it, ignored by git), else `../shared/data/volumes/` beside the
/// repository where that exists. When neither holds it, the clone's path, for the message.
pub fn disney_path() -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let name = "wdas_cloud_sixteenth.vdb";
    let in_clone = root.join("examples/disney/data").join(name);
    let beside = root.join("../shared/data/volumes").join(name);
    if !in_clone.is_file() && beside.is_file() {
        beside
    } else {
        in_clone
    }
}

/// The density grid of `kind`, placed at the origin with its voxel size.
pub fn volume_grid(kind: &VolumeKind) -> anyhow::Result<DensityGrid> {
    use cloudfit_volume::procedural;
    Ok(match kind {
        VolumeKind::Cumulus { seed, dims } => procedural::cumulus(&procedural::CumulusConfig {
            dims: *dims,
            seed: *seed,
            ..procedural::CumulusConfig::default()
        }),
        VolumeKind::Stratocumulus { seed, dims } => {
            procedural::stratocumulus(&procedural::StratocumulusConfig {
                dims: *dims,
                seed: *seed,
                ..procedural::StratocumulusConfig::default()
            })
        }
        VolumeKind::Disney { voxel_size } => {
            let path = disney_path();
            if !path.is_file() {
                bail!("{} is absent", path.display());
            }
            let grid = cloudfit_volume::read_volume(&path, None)
                .with_context(|| format!("reading {}", path.display()))?;
            averaged_by_two(&grid)?.with_transform(DVec3::ZERO, DVec3::splat(*voxel_size))?
        }
    })
}

/// `grid` averaged over blocks of 2 x 2 x 2 voxels (a last odd voxel on an axis averaged with
/// nothing beyond it, as if it were zero).
fn averaged_by_two(grid: &DensityGrid) -> anyhow::Result<DensityGrid> {
    let [nx, ny, nz] = grid.dims();
    let half = [nx.div_ceil(2), ny.div_ceil(2), nz.div_ceil(2)];
    let at = |i: usize, j: usize, k: usize| -> f64 {
        if i < nx && j < ny && k < nz {
            f64::from(grid.get(i, j, k))
        } else {
            0.0
        }
    };
    Ok(DensityGrid::from_fn(half, |i, j, k| {
        let mut sum = 0.0;
        for (di, dj, dk) in (0..8).map(|b| (b & 1, (b >> 1) & 1, b >> 2)) {
            sum += at(2 * i + di, 2 * j + dj, 2 * k + dk);
        }
        (sum / 8.0) as f32
    })?)
}

/// How the camera looks at the cloud.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Framing {
    /// Vertical field of view.
    pub fov_y_deg: f64,
    /// The view's turn about the vertical, from +z.
    pub yaw_deg: f64,
    /// The view's tilt up (positive) or down.
    pub pitch_deg: f64,
    /// The camera's roll about its view direction (a tilted horizon).
    pub roll_deg: f64,
    /// Where the cloud's middle sits off the frame's centre, in the cloud's radii (right, up).
    pub offset: [f64; 2],
    /// The cloud's bounding sphere's angular diameter, in fields of view: below 1 it fits the
    /// frame, above it overflows it.
    pub extent: f64,
}

impl Framing {
    /// The table's label: near (the cloud overflows the frame) or far, centred or off-centre,
    /// tilted or level.
    pub fn label(&self) -> String {
        let distance = if self.extent > 1.0 {
            "near"
        } else if self.extent < 0.55 {
            "far"
        } else {
            "mid"
        };
        let centred = if self.offset[0].abs().max(self.offset[1].abs()) > 0.15 {
            "off"
        } else {
            "ctr"
        };
        let tilt = if self.roll_deg.abs() > 4.0 {
            "/tilt"
        } else {
            ""
        };
        format!("{distance}/{centred}{tilt} {:.0}deg", self.fov_y_deg)
    }

    /// The camera for a cloud whose non-empty part has bounds `[min, max]`.
    pub fn camera(&self, min: DVec3, max: DVec3) -> (DVec3, DVec3, DVec3) {
        let centre = 0.5 * (min + max);
        let radius = 0.5 * (max - min).length();
        let (yaw, pitch, roll) = (
            self.yaw_deg.to_radians(),
            self.pitch_deg.to_radians(),
            self.roll_deg.to_radians(),
        );
        let forward = DVec3::new(
            yaw.sin() * pitch.cos(),
            pitch.sin(),
            yaw.cos() * pitch.cos(),
        );
        let right = forward.cross(DVec3::Y).normalize();
        let up = right.cross(forward);
        let half_angle = 0.5 * self.extent * self.fov_y_deg.to_radians();
        // Outside the cloud's bounding sphere, however wide the view.
        let distance = (radius / half_angle.tan()).max(1.1 * radius);
        // The camera looks past the cloud's middle so that the middle lands off the centre.
        let look_at = centre - radius * (self.offset[0] * right + self.offset[1] * up);
        let position = look_at - forward * distance;
        let tilted_up = up * roll.cos() + right * roll.sin();
        (position, look_at, tilted_up)
    }
}

/// The sky behind the cloud.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum SkyKind {
    /// A constant colour, given in the scene.
    Constant([f64; 3]),
    /// The scene's gradient model, given in the scene.
    Gradient {
        /// Straight up.
        zenith: [f64; 3],
        /// At the horizon.
        horizon: [f64; 3],
    },
    /// A sky outside the scene's models, read from the photo by cloudfit (`"sky": "photo"`):
    /// the gradient plus a lateral ramp and a glow around the sun.
    FromPhoto {
        /// Straight up.
        zenith: [f64; 3],
        /// At the horizon.
        horizon: [f64; 3],
        /// Added times the ray direction's x.
        lateral: [f64; 3],
        /// Added times `exp(-(angle to the sun / width)^2)`.
        glow: [f64; 3],
        /// The glow's angular width.
        glow_width_deg: f64,
    },
}

impl SkyKind {
    /// The table's label.
    pub fn label(&self) -> &'static str {
        match self {
            SkyKind::Constant(_) => "const",
            SkyKind::Gradient { .. } => "grad",
            SkyKind::FromPhoto { .. } => "photo",
        }
    }
}

/// One validation case, fully described (its JSON is the key of its cached reference photo).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Case {
    /// `t<seed>` or `h<seed>`.
    pub name: String,
    /// The seed every draw comes from.
    pub seed: u64,
    /// Which draw of the seed (a draw whose photo is badly exposed is drawn again).
    pub attempt: u64,
    /// Tuning or held out.
    pub set: Set,
    /// The cloud.
    pub volume: VolumeKind,
    /// The photo's width.
    pub width: usize,
    /// The photo's height.
    pub height: usize,
    /// The camera.
    pub framing: Framing,
    /// Unit vector toward the sun.
    pub sun_direction: [f64; 3],
    /// Where the sun stands, for the table: front (behind the camera), side or back.
    pub sun_label: String,
    /// Linear RGB sun radiance.
    pub sun_color: [f64; 3],
    /// The sky.
    pub sky: SkyKind,
    /// The camera-to-cloud distance d_c.
    pub air_distance: f64,
    /// The parameters the photo is rendered with.
    pub truth: Params,
}

/// The case of `seed` (tuning below 100, held out from 100), draw `attempt`.
pub fn draw_case(seed: u64, attempt: u64) -> Case {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5EED_CA5E ^ seed ^ (attempt << 40));
    let mut draw = |lo: f64, hi: f64| lo + (hi - lo) * rng.random::<f64>();
    let set = if seed >= 100 {
        Set::HeldOut
    } else {
        Set::Tuning
    };
    let name = match set {
        Set::Tuning => format!("t{seed}"),
        Set::HeldOut => format!("h{seed}"),
    };
    let generator_seed = (draw(0.0, 1.0) * 1e6) as u64;
    let (volume, width, height) = match seed % 4 {
        1 => (
            VolumeKind::Cumulus {
                seed: generator_seed,
                dims: [112, 40, 74],
            },
            240,
            180,
        ),
        2 => (
            VolumeKind::Stratocumulus {
                seed: generator_seed,
                dims: [120, 28, 96],
            },
            240,
            180,
        ),
        3 => (VolumeKind::Disney { voxel_size: 1.0 }, 200, 150),
        _ => (VolumeKind::Disney { voxel_size: 0.3 }, 200, 150),
    };
    let framing = Framing {
        fov_y_deg: draw(20.0, 70.0),
        yaw_deg: draw(-30.0, 30.0),
        pitch_deg: draw(-10.0, 20.0),
        roll_deg: if draw(0.0, 1.0) < 0.4 {
            draw(-12.0, 12.0)
        } else {
            0.0
        },
        offset: if draw(0.0, 1.0) < 0.5 {
            [draw(-0.35, 0.35), draw(-0.3, 0.3)]
        } else {
            [0.0, 0.0]
        },
        extent: draw(0.4, 1.3),
    };
    // The sun's azimuth from the camera's side of the cloud: in front (behind the camera), at
    // the side, or behind the cloud.
    let (sun_label, relative) = match (seed + attempt) % 3 {
        0 => ("front", draw(-35.0, 35.0)),
        1 => (
            "side",
            draw(60.0, 110.0) * if draw(0.0, 1.0) < 0.5 { -1.0 } else { 1.0 },
        ),
        _ => ("back", 180.0 + draw(-30.0, 30.0)),
    };
    let elevation = draw(15.0, 65.0).to_radians();
    // Azimuth measured from the direction back toward the camera (-forward).
    let azimuth = (framing.yaw_deg + 180.0 + relative).to_radians();
    let sun_direction = [
        elevation.cos() * azimuth.sin(),
        elevation.sin(),
        elevation.cos() * azimuth.cos(),
    ];
    let sun_color = [draw(0.8, 1.0), draw(0.75, 1.0), draw(0.65, 1.0)];
    let zenith = [draw(0.12, 0.3), draw(0.3, 0.5), draw(0.7, 0.95)];
    let horizon = [draw(0.5, 0.75), draw(0.6, 0.8), draw(0.75, 0.95)];
    let sky = match seed % 3 {
        0 => SkyKind::Constant([draw(0.2, 0.4), draw(0.4, 0.6), draw(0.75, 0.95)]),
        1 => SkyKind::Gradient { zenith, horizon },
        _ => SkyKind::FromPhoto {
            zenith,
            horizon,
            lateral: [draw(-0.06, 0.06), draw(-0.06, 0.06), draw(-0.05, 0.05)],
            glow: [draw(0.05, 0.2), draw(0.04, 0.15), draw(0.0, 0.08)],
            glow_width_deg: draw(20.0, 45.0),
        },
    };
    let air_distance = draw(0.3, 3.0);
    // The haze's optical depth per channel, at most 1.8 (a transmittance of 0.17), as an
    // extinction in the search's range.
    let mut air_extinction = [0.0; 3];
    for air in &mut air_extinction {
        *air = (draw(0.15, 1.8) / air_distance).clamp(0.15, 1.9);
    }
    let truth = Params {
        extinction: draw(0.2, 0.8),
        albedo: draw(0.3, 0.9),
        ambient: draw(0.05, 0.4),
        air_extinction,
    };
    Case {
        name,
        seed,
        attempt,
        set,
        volume,
        width,
        height,
        framing,
        sun_direction,
        sun_label: sun_label.into(),
        sun_color,
        sky,
        air_distance,
        truth,
    }
}
