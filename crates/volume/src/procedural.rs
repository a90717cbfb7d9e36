//! Seeded procedural clouds: a cumulus generator for the built-in demo, a broken stratocumulus
//! layer for validating on another cloud type, and simple test volumes.
//!
//! [`cumulus`] builds a cumulus-like cloud in the voxel frame of its grid (y up): a flat base,
//! a domed body of overlapping spheres with smaller spheres budding from them (the cauliflower
//! top), its surface pushed in and out by a few octaves of seeded "billow" gradient noise
//! (`|noise|`, whose rounded crests and sharp creases read as separate puffs), and a density that
//! rises smoothly from 0 at the surface to about 1 inside. Everything derives from the seed, so a
//! configuration always gives the same grid, whatever the number of threads.
//!
//! [`stratocumulus`] builds another cloud type, to validate on more than one: a wide, thin,
//! broken layer of convective cells over a flat base, with holes and soft edges.
//!
//! ```
//! use cloudfit_volume::procedural::{CumulusConfig, cumulus};
//!
//! let config = CumulusConfig { dims: [56, 20, 38], ..CumulusConfig::default() };
//! let cloud = cumulus(&config);
//! assert_eq!(cloud.dims(), [56, 20, 38]);
//! assert_eq!(cloud, cumulus(&config)); // deterministic
//! assert!(cloud.stats().max <= 1.0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use glam::DVec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::{DensityGrid, VolumeError, checked_voxel_count};

/// The knobs of [`cumulus`]. Lengths are fractions of the cloud's height (from its flat base to
/// the grid's top margin), so that a configuration keeps its look at any resolution.
#[derive(Clone, Debug, PartialEq)]
pub struct CumulusConfig {
    /// Voxel counts `[nx, ny, nz]`; y is up. The default is the paper's 280 x 100 x 186.
    pub dims: [usize; 3],
    /// Seed of every random choice (puff placement, sizes, noise tables).
    pub seed: u64,
    /// Number of large puffs forming the main body, each of which buds smaller ones (the coverage
    /// knob: more puffs fill the footprint more evenly). Default 26.
    pub n_puffs: usize,
    /// Height of the flat base above the grid's bottom face, as a fraction of `ny`. Default 0.12.
    pub base_height: f64,
    /// Thickness of the soft edge over which the density rises from 0 to its full value, as a
    /// fraction of the cloud's height. Default 0.035.
    pub edge_softness: f64,
    /// How far the billow noise moves the surface in and out, as a fraction of the cloud's height
    /// (the surface moves by between -0.5 and 1.5 times this). Default 0.06.
    pub noise_amplitude: f64,
    /// Voxels left empty at every face of the grid. Default 4.
    pub margin: usize,
}

impl Default for CumulusConfig {
    fn default() -> Self {
        Self {
            dims: [280, 100, 186],
            seed: 1,
            n_puffs: 26,
            base_height: 0.12,
            edge_softness: 0.035,
            noise_amplitude: 0.06,
            margin: 4,
        }
    }
}

/// A cumulus-like cloud (see the module docs) at the origin with voxel size 1: densities in
/// `[0, 1]`, zero in the `margin` voxels next to every face.
///
/// A grid too small to hold anything inside its margins comes back empty.
///
/// # Panics
/// When a dimension is zero or the voxel count exceeds [`crate::MAX_VOXELS`], or when
/// `base_height`, `edge_softness` or `noise_amplitude` is negative or not finite.
pub fn cumulus(config: &CumulusConfig) -> DensityGrid {
    let count = checked_voxel_count(config.dims).unwrap_or_else(|error| panic!("{error}"));
    for (name, value) in [
        ("base_height", config.base_height),
        ("edge_softness", config.edge_softness),
        ("noise_amplitude", config.noise_amplitude),
    ] {
        assert!(
            value.is_finite() && value >= 0.0,
            "CumulusConfig::{name} is {value}; it must be finite and >= 0"
        );
    }
    let model = CloudModel::new(config);
    let [_, ny, nz] = config.dims;
    let mut data = vec![0.0f32; count];
    data.par_chunks_mut(ny * nz)
        .enumerate()
        .for_each(|(i, slice)| model.fill_x_slice(i, slice));
    DensityGrid::new(config.dims, data).expect("cumulus densities are finite and within [0, 1]")
}

/// A grid whose every voxel holds `density`, at the origin with voxel size 1.
///
/// # Errors
/// As [`DensityGrid::new`]: bad dimensions, or a negative or non-finite density.
pub fn homogeneous_box(dims: [usize; 3], density: f32) -> Result<DensityGrid, VolumeError> {
    let count = checked_voxel_count(dims)?;
    DensityGrid::new(dims, vec![density; count])
}

/// The knobs of [`stratocumulus`]. Heights are fractions of `ny`, the cell size a fraction of
/// `nx`, so that a configuration keeps its look at any resolution.
#[derive(Clone, Debug, PartialEq)]
pub struct StratocumulusConfig {
    /// Voxel counts `[nx, ny, nz]`; y is up. Default 256 x 40 x 192: a wide, shallow box.
    pub dims: [usize; 3],
    /// Seed of every random choice (cell places, which cells are holes, noise tables).
    pub seed: u64,
    /// Spacing of the convective cells, as a fraction of `nx`. Default 0.2.
    pub cell_size: f64,
    /// Fraction of the cells that hold cloud; the others are holes. Default 0.75.
    pub cover: f64,
    /// Height of the flat base above the grid's bottom face. Default 0.25.
    pub base_height: f64,
    /// Thickness of the layer at the middle of a full cell. Default 0.45.
    pub thickness: f64,
    /// Voxels over which the density rises from 0 at the layer's faces to its full value.
    /// Default 2.5.
    pub edge_softness: f64,
    /// Voxels left empty at every face of the grid. Default 2.
    pub margin: usize,
}

impl Default for StratocumulusConfig {
    fn default() -> Self {
        Self {
            dims: [256, 40, 192],
            seed: 1,
            cell_size: 0.2,
            cover: 0.75,
            base_height: 0.25,
            thickness: 0.45,
            edge_softness: 2.5,
            margin: 2,
        }
    }
}

/// A broken stratocumulus layer at the origin with voxel size 1: a flat-based slab of convective
/// cells on a jittered lattice, each a low dome that thins toward its neighbours (bridged where
/// both hold cloud), some cells missing as holes, the top and the density stirred by gradient
/// noise; densities in `[0, 1]` (about 0.4 to 0.75 inside), zero in the `margin` voxels next to
/// every face. Deterministic for a configuration, whatever the number of threads.
///
/// ```
/// use cloudfit_volume::procedural::{StratocumulusConfig, stratocumulus};
///
/// let config = StratocumulusConfig { dims: [64, 12, 48], ..StratocumulusConfig::default() };
/// let layer = stratocumulus(&config);
/// assert_eq!(layer, stratocumulus(&config)); // deterministic
/// assert!(layer.stats().max <= 1.0);
/// ```
///
/// # Panics
/// When a dimension is zero or the voxel count exceeds [`crate::MAX_VOXELS`], or when a
/// fraction or the softness is negative or not finite, or `cell_size` is 0.
pub fn stratocumulus(config: &StratocumulusConfig) -> DensityGrid {
    let count = checked_voxel_count(config.dims).unwrap_or_else(|error| panic!("{error}"));
    for (name, value) in [
        ("cell_size", config.cell_size),
        ("cover", config.cover),
        ("base_height", config.base_height),
        ("thickness", config.thickness),
        ("edge_softness", config.edge_softness),
    ] {
        assert!(
            value.is_finite() && value >= 0.0 && (name != "cell_size" || value > 0.0),
            "StratocumulusConfig::{name} is {value}; it must be finite and >= 0 (> 0 for cell_size)"
        );
    }
    let [nx, ny, nz] = config.dims;
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let spacing = (config.cell_size * nx as f64).max(2.0);
    // Two rings of cells beyond the grid, so that every column finds its two nearest cells
    // among the 5 x 5 around its own.
    let [cells_x, cells_z] = [nx, nz].map(|n| (n as f64 / spacing).ceil() as usize + 4);
    let cells: Vec<(f64, f64, f64)> = (0..cells_x * cells_z)
        .map(|n| {
            let x = ((n / cells_z) as f64 - 2.0 + rng.random_range(0.15..0.85)) * spacing;
            let z = ((n % cells_z) as f64 - 2.0 + rng.random_range(0.15..0.85)) * spacing;
            let present = rng.random_range(0.0..1.0) < config.cover;
            (
                x,
                z,
                if present {
                    rng.random_range(0.6..1.0)
                } else {
                    0.0
                },
            )
        })
        .collect();
    let noise = GradientNoise::new(&mut rng);
    let margin = config.margin as f64;
    let softness = config.edge_softness.max(0.5);
    let base = (config.base_height * ny as f64).max(margin);
    let ceiling = ny as f64 - margin;
    let thickness = config.thickness * ny as f64;
    let frequency = (1.0 / spacing) as f32;
    // The top and base of the layer over the column (x, z), in voxels.
    let column = |x: f64, z: f64| -> (f64, f64) {
        let (ci, ck) = ((x / spacing) as usize + 2, (z / spacing) as usize + 2);
        let mut nearest = [(f64::INFINITY, 0.0); 2];
        for i in ci - 2..(ci + 3).min(cells_x) {
            for k in ck - 2..(ck + 3).min(cells_z) {
                let (cx, cz, strength) = cells[i * cells_z + k];
                let distance = ((cx - x).powi(2) + (cz - z).powi(2)).sqrt();
                if distance < nearest[0].0 {
                    nearest = [(distance, strength), nearest[0]];
                } else if distance < nearest[1].0 {
                    nearest[1] = (distance, strength);
                }
            }
        }
        // The layer thins to nothing over half a cell next to the margins.
        let from_face = (x - margin).min(nx as f64 - margin - x);
        let from_face = from_face.min(z - margin).min(nz as f64 - margin - z);
        let window = smoothstep((from_face / (0.5 * spacing)).clamp(0.0, 1.0));
        // 0 on the boundary between two cells, 1 well inside the nearer one.
        let inside = smoothstep(((nearest[1].0 - nearest[0].0) / (0.4 * spacing)).clamp(0.0, 1.0));
        let dome = 1.0 - 0.35 * (nearest[0].0 / spacing).powi(2);
        let cell = nearest[0].1 * inside * dome + 0.3 * nearest[0].1.min(nearest[1].1);
        let shape = window * cell;
        let q = [x as f32 * frequency * 3.0, 0.0, z as f32 * frequency * 3.0];
        let lumps = 1.0 + 0.3 * f64::from(noise.sample(q));
        // The base frays upward only, so that a column without cloud stays empty.
        let fray = 0.3 * (1.0 + f64::from(noise.sample([q[0] + 71.0, 5.5, q[2] + 13.0])));
        (
            (base + thickness * shape * lumps).min(ceiling - softness),
            base + fray,
        )
    };
    let mut data = vec![0.0f32; count];
    data.par_chunks_mut(ny * nz)
        .enumerate()
        .for_each(|(i, slice)| {
            let x = i as f64 + 0.5;
            if x < margin || x > nx as f64 - margin {
                return;
            }
            for k in config.margin..nz.saturating_sub(config.margin) {
                let z = k as f64 + 0.5;
                let (top, bottom) = column(x, z);
                for j in config.margin..ny.saturating_sub(config.margin) {
                    let y = j as f64 + 0.5;
                    let depth = (y - bottom).min(top - y);
                    if depth > 0.0 {
                        let p = [x as f32, y as f32, z as f32].map(|c| c * frequency * 4.0);
                        let interior = 0.58 + 0.17 * f64::from(noise.sample(p).clamp(-1.0, 1.0));
                        let edge = smoothstep((depth / softness).min(1.0));
                        slice[j * nz + k] = (edge * interior).clamp(0.0, 1.0) as f32;
                    }
                }
            }
        });
    DensityGrid::new(config.dims, data).expect("stratocumulus densities are finite, in [0, 1]")
}

/// A sphere of the cloud's body, in voxel coordinates.
#[derive(Clone, Copy, Debug)]
struct Puff {
    centre: DVec3,
    radius: f64,
}

/// Everything [`cumulus`] derives from its configuration before filling voxels; filling reads it
/// only, so any split of the work gives the same values.
struct CloudModel {
    dims: [usize; 3],
    puffs: Vec<Puff>,
    /// Height (voxel coordinate) of the flat base.
    base_y: f64,
    /// Voxels over which the density rises from 0 to full.
    softness: f64,
    /// Voxels by which the billow noise moves the surface (scaled by -0.5..1.5).
    amplitude: f64,
    /// Signed distances beyond this from every puff cannot become cloud after displacement.
    reach: f64,
    margin: f64,
    /// Voxels over which the density fades in from the margins (a safety net: the body is sized
    /// to stay inside them).
    taper: f64,
    noise: GradientNoise,
    /// Noise-lattice units per voxel of the first octave.
    frequency: f32,
    octave_offsets: [[f32; 3]; OCTAVES],
    base_offset: [f32; 3],
}

/// Octaves of billow noise on the surface.
const OCTAVES: usize = 4;

impl CloudModel {
    fn new(config: &CumulusConfig) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let [nx, ny, nz] = config.dims.map(|n| n as f64);
        let margin = config.margin as f64;
        let top_y = ny - margin;
        let base_y = (config.base_height * ny).max(margin);
        let height = (top_y - base_y).max(0.0);
        let softness = (config.edge_softness * height).max(0.5);
        let amplitude = config.noise_amplitude * height;
        let reach = 1.5 * amplitude + 1.0;
        // Room a puff's surface must leave to the margins: what the noise can add, and a little.
        let clearance = 1.5 * amplitude + 0.5;
        let noise = GradientNoise::new(&mut rng);
        let mut offset = || std::array::from_fn(|_| rng.random_range(0.0..256.0f32));
        let octave_offsets = std::array::from_fn(|_| offset());
        let base_offset = offset();
        let frequency = (1.0 / (0.22 * height).max(2.0)) as f32;

        let footprint = Footprint {
            centre: DVec3::new(nx / 2.0, 0.0, nz / 2.0),
            semi_x: nx / 2.0 - margin - clearance,
            semi_z: nz / 2.0 - margin - clearance,
            base_y,
            top_y: top_y - clearance,
            margin: margin + clearance,
            upper: DVec3::new(nx, ny, nz) - margin - clearance,
        };
        let puffs = if footprint.semi_x > 1.0 && footprint.semi_z > 1.0 && height > 2.0 {
            footprint.puffs(config.n_puffs, &mut rng)
        } else {
            Vec::new()
        };
        Self {
            dims: config.dims,
            puffs,
            base_y,
            softness,
            amplitude,
            reach,
            margin,
            taper: softness.max(1.0),
            noise,
            frequency,
            octave_offsets,
            base_offset,
        }
    }

    /// Fills the voxels of x-slice `i` (`ny * nz` values, z fastest).
    fn fill_x_slice(&self, i: usize, slice: &mut [f32]) {
        let [nx, ny, nz] = self.dims;
        let x = i as f64 + 0.5;
        let window_x = self.window(x, nx);
        if window_x <= 0.0 {
            return;
        }
        let grown = |puff: &Puff| puff.radius + self.reach;
        let candidates: Vec<&Puff> = self
            .puffs
            .iter()
            .filter(|puff| (puff.centre.x - x).abs() < grown(puff))
            .collect();
        if candidates.is_empty() {
            return;
        }
        // Signed distance to the union of the puffs, for one row of z.
        let mut row_distance = vec![f64::INFINITY; nz];
        for (j, row) in slice.chunks_exact_mut(nz).enumerate() {
            let y = j as f64 + 0.5;
            let window_xy = window_x * self.window(y, ny);
            if window_xy <= 0.0 || y < self.base_y - self.reach {
                continue;
            }
            row_distance.fill(f64::INFINITY);
            let mut any = false;
            for puff in &candidates {
                let dx = puff.centre.x - x;
                let dy = puff.centre.y - y;
                let planar = dx * dx + dy * dy;
                let grown_sq = grown(puff) * grown(puff);
                if planar >= grown_sq {
                    continue;
                }
                // Only the voxels within the grown sphere's chord on this row can change.
                let half_chord = (grown_sq - planar).sqrt();
                let k_lo = (puff.centre.z - half_chord - 0.5).floor().max(0.0) as usize;
                let k_hi =
                    ((puff.centre.z + half_chord - 0.5).ceil().max(0.0) as usize).min(nz - 1);
                for (k, distance) in row_distance
                    .iter_mut()
                    .enumerate()
                    .take(k_hi + 1)
                    .skip(k_lo)
                {
                    let dz = puff.centre.z - (k as f64 + 0.5);
                    let signed = (planar + dz * dz).sqrt() - puff.radius;
                    *distance = distance.min(signed);
                }
                any = true;
            }
            if !any {
                continue;
            }
            for (k, (value, &distance)) in row.iter_mut().zip(&row_distance).enumerate() {
                if distance >= self.reach {
                    continue;
                }
                let z = k as f64 + 0.5;
                let window = window_xy * self.window(z, nz);
                if window > 0.0 {
                    *value = self.density(DVec3::new(x, y, z), distance) * window as f32;
                }
            }
        }
    }

    /// Density at voxel-frame point `p`, whose signed distance to the puffs' union is `distance`.
    fn density(&self, p: DVec3, distance: f64) -> f32 {
        let q = [p.x as f32, p.y as f32, p.z as f32].map(|c| c * self.frequency);
        let octave = |octave: usize| {
            let scale = (1u32 << octave) as f32;
            let offset = self.octave_offsets[octave];
            self.noise.sample([
                q[0] * scale + offset[0],
                q[1] * scale + offset[1],
                q[2] * scale + offset[2],
            ])
        };
        let first_octave = octave(0);
        // Noise moves the surface by -0.5 to 1.5 amplitudes, so deep inside the body (or well
        // above the base) the value is already known to be on the full side of the soft edge:
        // skipping the noise there changes nothing.
        let body = if distance + 0.5 * self.amplitude <= -self.softness {
            f64::NEG_INFINITY
        } else {
            // Billow noise: a sum of |gradient noise| over octaves, in [0, 1].
            let mut billow = first_octave.abs();
            let mut weight = 1.0f32;
            let mut total_weight = 1.0f32;
            for n in 1..OCTAVES {
                weight *= 0.5;
                billow += weight * octave(n).abs();
                total_weight += weight;
            }
            let billow = f64::from((billow / total_weight).clamp(0.0, 1.0));
            // Crests push the surface out by up to 1.5 amplitudes, creases pull it in by 0.5.
            distance - self.amplitude * (2.0 * billow - 0.5)
        };
        // The base is a plane, frayed a little.
        let base_fray = 0.2 * self.amplitude;
        let base = if self.base_y - p.y + base_fray <= -self.softness {
            f64::NEG_INFINITY
        } else {
            let base_noise = self.noise.sample([
                q[0] * 2.0 + self.base_offset[0],
                q[1] * 2.0 + self.base_offset[1],
                q[2] * 2.0 + self.base_offset[2],
            ]);
            self.base_y - p.y + base_fray * f64::from(base_noise.clamp(-1.0, 1.0))
        };
        let signed = body.max(base);
        let edge = smoothstep((-signed / self.softness).clamp(0.0, 1.0));
        // Inside, the density varies slowly around 0.85.
        let interior = 0.85 + 0.15 * f64::from(first_octave.clamp(-1.0, 1.0));
        (edge * interior).clamp(0.0, 1.0) as f32
    }

    /// 0 on voxels whose centre `c` lies in the margin next to either face of an axis of `n`
    /// voxels, rising smoothly to 1 over `taper` voxels inside it.
    fn window(&self, c: f64, n: usize) -> f64 {
        let from_face = (c - (self.margin - 0.5)).min(n as f64 - self.margin + 0.5 - c);
        smoothstep((from_face / self.taper).clamp(0.0, 1.0))
    }
}

/// Where the puffs may go, in voxel coordinates.
struct Footprint {
    /// Centre of the cloud's elliptic footprint (its y is unused).
    centre: DVec3,
    /// Semi-axes of the footprint on x and z.
    semi_x: f64,
    semi_z: f64,
    base_y: f64,
    /// The highest a puff's top may reach.
    top_y: f64,
    /// The lowest coordinate a puff's surface may reach on x and z.
    margin: f64,
    /// The highest coordinate a puff's surface may reach on each axis.
    upper: DVec3,
}

impl Footprint {
    /// Main puffs on a domed envelope, then two generations of smaller buds on their upper sides.
    fn puffs(&self, n_puffs: usize, rng: &mut ChaCha8Rng) -> Vec<Puff> {
        let height = self.top_y - self.base_y;
        // The tallest tower sits somewhere near the middle of the footprint.
        let tower = disk_point(rng, 0.35);
        let mut puffs = Vec::new();
        for _ in 0..n_puffs {
            let (u, w) = disk_point(rng, 0.78);
            let r2 = u * u + w * w;
            let tower_d2 = (u - tower.0).powi(2) + (w - tower.1).powi(2);
            // Dome envelope: full height at the tower, falling toward the footprint's rim.
            let dome = (1.0 - r2) * (0.55 + 0.45 * (-tower_d2 / 0.12).exp());
            let top = self.base_y + height * dome * rng.random_range(0.85..1.0);
            let radius = (height * rng.random_range(0.26..0.36))
                .min(self.semi_z * 0.45)
                .min(top - self.base_y + 0.15 * height);
            let centre = DVec3::new(
                self.centre.x + u * self.semi_x,
                top - radius,
                self.centre.z + w * self.semi_z,
            );
            puffs.push(Puff { centre, radius });
        }
        // Buds: each puff of a generation grows a few smaller ones out of its upper side.
        let mut generation_start = 0;
        for (shrink, buds) in [(0.5, 3), (0.5, 2)] {
            let generation_end = puffs.len();
            for parent_index in generation_start..generation_end {
                let parent = puffs[parent_index];
                for _ in 0..buds {
                    let direction = upward_direction(rng);
                    let radius = parent.radius * shrink * rng.random_range(0.8..1.2);
                    let centre = parent.centre + direction * (parent.radius - 0.35 * radius);
                    puffs.push(Puff { centre, radius });
                }
            }
            generation_start = generation_end;
        }
        // Keep every surface inside the room left by the margins and below the top.
        let lower = DVec3::new(self.margin, f64::NEG_INFINITY, self.margin);
        let upper = DVec3::new(self.upper.x, self.top_y, self.upper.z);
        puffs
            .into_iter()
            .filter_map(|puff| {
                let room = (puff.centre - lower).min(upper - puff.centre).min_element();
                let radius = puff.radius.min(room);
                (radius >= 1.0).then_some(Puff {
                    centre: puff.centre,
                    radius,
                })
            })
            .collect()
    }
}

/// A uniform point in the disk of `radius` about the origin.
fn disk_point(rng: &mut ChaCha8Rng, radius: f64) -> (f64, f64) {
    loop {
        let u: f64 = rng.random_range(-1.0..1.0);
        let w: f64 = rng.random_range(-1.0..1.0);
        if u * u + w * w <= 1.0 {
            return (u * radius, w * radius);
        }
    }
}

/// A random unit vector pointing up or sideways, more often up.
fn upward_direction(rng: &mut ChaCha8Rng) -> DVec3 {
    let y: f64 = rng
        .random_range(-0.15..1.0f64)
        .max(rng.random_range(-0.15..1.0));
    let angle = rng.random_range(0.0..std::f64::consts::TAU);
    let planar = (1.0 - y * y).max(0.0).sqrt();
    DVec3::new(planar * angle.cos(), y, planar * angle.sin())
}

/// `3t^2 - 2t^3` for `t` in `[0, 1]`.
fn smoothstep(t: f64) -> f64 {
    t * t * (3.0 - 2.0 * t)
}

/// Seeded 3D gradient noise (Perlin's improved noise with a permutation drawn from the seed),
/// values in about `[-1, 1]`, 0 at every lattice point.
struct GradientNoise {
    permutation: [u8; 512],
}

impl GradientNoise {
    fn new(rng: &mut ChaCha8Rng) -> Self {
        let mut table: [u8; 256] = std::array::from_fn(|n| n as u8);
        // Fisher-Yates, written out so the table depends only on the random stream.
        for n in (1..256).rev() {
            let m = rng.random_range(0..=n);
            table.swap(n, m);
        }
        Self {
            permutation: std::array::from_fn(|n| table[n % 256]),
        }
    }

    fn sample(&self, p: [f32; 3]) -> f32 {
        let cell = p.map(floor);
        let [x, y, z] = [0, 1, 2].map(|axis| p[axis] - cell[axis] as f32);
        // Lattice coordinates wrap at 256 (the permutation's period); two's complement keeps
        // negative ones consistent.
        let [ix, iy, iz] = cell.map(|c| (c & 255) as usize);
        let [u, v, w] = [x, y, z].map(fade);
        let perm = &self.permutation;
        let hash = |dx: usize, dy: usize, dz: usize| {
            let a = usize::from(perm[ix + dx]) + iy + dy;
            let b = usize::from(perm[a]) + iz + dz;
            perm[b]
        };
        let corner = |dx: usize, dy: usize, dz: usize| {
            gradient(
                hash(dx, dy, dz),
                x - dx as f32,
                y - dy as f32,
                z - dz as f32,
            )
        };
        let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
        let x00 = lerp(corner(0, 0, 0), corner(1, 0, 0), u);
        let x10 = lerp(corner(0, 1, 0), corner(1, 1, 0), u);
        let x01 = lerp(corner(0, 0, 1), corner(1, 0, 1), u);
        let x11 = lerp(corner(0, 1, 1), corner(1, 1, 1), u);
        lerp(lerp(x00, x10, v), lerp(x01, x11, v), w)
    }
}

/// `x.floor()` as an integer, without the library call `f32::floor` becomes on baseline x86-64
/// (the noise's hottest line). Saturates far outside the `i32` range, where the noise wraps
/// anyway.
fn floor(x: f32) -> i32 {
    let truncated = x as i32;
    truncated - i32::from((truncated as f32) > x)
}

/// Perlin's quintic fade `6t^5 - 15t^4 + 10t^3`.
fn fade(t: f32) -> f32 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

/// Dot product of `(x, y, z)` with one of the twelve cube-edge gradients, picked by `hash`.
fn gradient(hash: u8, x: f32, y: f32, z: f32) -> f32 {
    let h = hash & 15;
    let u = if h < 8 { x } else { y };
    let v = if h < 4 {
        y
    } else if h == 12 || h == 14 {
        x
    } else {
        z
    };
    (if h & 1 == 0 { u } else { -u }) + (if h & 2 == 0 { v } else { -v })
}
