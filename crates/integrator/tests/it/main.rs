//! Integration tests of the integrator: closed forms, a plain fine-step reference, the
//! independent reference renderer, extremes.
#![allow(missing_docs)]

mod against_reference;
mod closed_forms;
mod extremes;
mod from_samples;
mod grazing;
mod panels;
mod properties;
mod reference;

use cloudfit_atmosphere::Sky;
use cloudfit_integrator::{Image, Params, RenderConfig, Setup, render};
use cloudfit_lightpath::{Camera, Medium, SunDepth, SunDepthConfig};
use cloudfit_volume::{DensityGrid, Occupancy};
use glam::DVec3;

/// Everything a render needs, owned.
pub struct Scene {
    pub grid: DensityGrid,
    pub occupancy: Occupancy,
    pub camera: Camera,
    pub sun_direction: DVec3,
    pub sun_color: [f64; 3],
    pub sky: Sky,
    pub air_distance: f64,
}

impl Scene {
    pub fn render(&self, params: &Params, config: &RenderConfig) -> Image {
        let medium = Medium::new(&self.grid, Some(&self.occupancy));
        let sun_depth =
            SunDepth::new(&medium, self.sun_direction, &SunDepthConfig::default()).unwrap();
        let setup = Setup {
            medium: &medium,
            sun_depth: &sun_depth,
            camera: &self.camera,
            sun_color: self.sun_color,
            sky: &self.sky,
            air_distance: self.air_distance,
        };
        render(&setup, params, config).unwrap()
    }
}

/// A cube of `n^3` voxels of density `density`, voxel size 1 at the origin.
pub fn homogeneous_cube(n: usize, density: f32) -> DensityGrid {
    DensityGrid::new([n, n, n], vec![density; n * n * n]).unwrap()
}

/// A heterogeneous cloud: a few Gaussian puffs on an empty margin.
pub fn puffs(dims: [usize; 3]) -> DensityGrid {
    let [nx, ny, nz] = dims.map(|d| d as f64);
    let centres = [
        (0.35, 0.4, 0.45, 0.18, 1.0),
        (0.6, 0.45, 0.5, 0.2, 0.8),
        (0.5, 0.62, 0.4, 0.14, 1.2),
        (0.45, 0.35, 0.62, 0.12, 0.6),
    ];
    DensityGrid::from_fn(dims, |i, j, k| {
        let p = [
            (i as f64 + 0.5) / nx,
            (j as f64 + 0.5) / ny,
            (k as f64 + 0.5) / nz,
        ];
        let mut density = 0.0;
        for (cx, cy, cz, radius, peak) in centres {
            let d2 = (p[0] - cx).powi(2) + (p[1] - cy).powi(2) + (p[2] - cz).powi(2);
            density += peak * (-d2 / (radius * radius)).exp();
        }
        // A little high-frequency texture, and exact zeros at the edges.
        density *= 1.0 + 0.2 * (i as f64 * 0.9).sin() * (k as f64 * 0.7).cos();
        if density < 0.05 { 0.0 } else { density as f32 }
    })
    .unwrap()
}

/// Relative RMSE of `image` against `reference` over the pixels where `mask` holds.
pub fn relative_rmse(image: &[[f32; 3]], reference: &[[f64; 3]], mask: &[bool]) -> f64 {
    let (mut err, mut norm) = (0.0, 0.0);
    for ((a, b), &m) in image.iter().zip(reference).zip(mask) {
        if m {
            for c in 0..3 {
                err += (f64::from(a[c]) - b[c]).powi(2);
                norm += b[c] * b[c];
            }
        }
    }
    (err / norm).sqrt()
}
