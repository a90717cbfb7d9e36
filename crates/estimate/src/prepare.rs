//! The scene made ready to render: empty-space structure, camera, sky and sun depths.

use cloudfit_atmosphere::Sky;
use cloudfit_integrator::{Image, Params, RenderConfig, Setup, render};
use cloudfit_lightpath::{
    Camera, Medium, SunDepth, SunDepthConfig, ViewConfig, ViewPaths, ViewSamples,
};
use cloudfit_scene::Scene;
use cloudfit_volume::{DensityGrid, Occupancy};
use glam::DVec3;

use crate::EstimateError;

/// Settings of the precomputation shared by rendering and estimating.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PrecomputeConfig {
    /// Skip empty blocks with the occupancy grid (off: march every step of the box).
    pub skip_empty: bool,
    /// Voxels per occupancy block edge.
    pub occupancy_block: usize,
    /// The sun depth lattice.
    pub sun: SunDepthConfig,
    /// The view samples of the search.
    pub view: ViewConfig,
    /// The estimate's final full-quality render.
    pub render: RenderConfig,
    /// Make the final render from the search's view samples when they hold its light paths (all
    /// pixels, marched at the render's step, at the photo's size): the same segments and sun
    /// depths, so no ray is marched again ([`cloudfit_integrator::render_samples`]); `false`
    /// marches every ray again.
    pub final_render_from_samples: bool,
}

impl Default for PrecomputeConfig {
    fn default() -> Self {
        Self {
            skip_empty: true,
            occupancy_block: 8,
            sun: SunDepthConfig::default(),
            view: ViewConfig { step: 0.125 },
            render: RenderConfig::default(),
            final_render_from_samples: true,
        }
    }
}

/// A scene's cloud with its occupancy, its camera and its light: what every render needs.
///
/// It borrows the scene's density grid rather than copying it (a paper-scale grid padded to
/// twice its size is 167 MB).
#[derive(Debug)]
pub struct Stage<'a> {
    /// The density grid.
    pub grid: &'a DensityGrid,
    /// Empty-space blocks of the grid (`None` when skipping is off).
    pub occupancy: Option<Occupancy>,
    /// The camera at the image's size.
    pub camera: Camera,
    /// Sun radiance I_l.
    pub sun_color: [f64; 3],
    /// The sky behind each pixel.
    pub sky: Sky,
    /// Camera-to-cloud distance d_c.
    pub air_distance: f64,
}

impl<'a> Stage<'a> {
    /// Builds the stage of `scene` for an image of `width x height` pixels under `sky`.
    ///
    /// # Errors
    /// [`EstimateError::Setup`] for an unusable camera.
    pub fn new(
        scene: &'a Scene,
        width: usize,
        height: usize,
        sky: Sky,
        config: &PrecomputeConfig,
    ) -> Result<Self, EstimateError> {
        let spec = &scene.camera;
        let camera = Camera::new(
            spec.position,
            spec.look_at,
            spec.up,
            spec.fov_y_deg,
            width,
            height,
        )
        .map_err(|e| EstimateError::Setup(format!("{}: {e}", scene.path.display())))?;
        let occupancy = config
            .skip_empty
            .then(|| Occupancy::new(&scene.volume, config.occupancy_block));
        Ok(Self {
            grid: &scene.volume,
            occupancy,
            camera,
            sun_color: scene.sun.color,
            sky,
            air_distance: scene.atmosphere_distance,
        })
    }

    /// This stage with `k` times the image size on each side, under `sky` (of that size, or
    /// a model): each pixel's `k x k` sub-pixel rays.
    ///
    /// # Errors
    /// [`EstimateError::Setup`] for a zero `k`.
    pub fn scaled(&self, k: usize, sky: Sky) -> Result<Stage<'a>, EstimateError> {
        let camera = self
            .camera
            .with_size(k * self.camera.width(), k * self.camera.height())
            .map_err(|e| EstimateError::Setup(e.to_string()))?;
        Ok(Stage {
            grid: self.grid,
            occupancy: self.occupancy.clone(),
            camera,
            sun_color: self.sun_color,
            sky,
            air_distance: self.air_distance,
        })
    }

    /// The full-quality render as a camera records it: each pixel the mean of its `k x k`
    /// sub-pixel rays, each seeing this stage's sky model along its own direction (`k` = 1:
    /// [`Stage::render`]).
    ///
    /// # Errors
    /// [`EstimateError::Setup`] for bad parameters or light, or an image sky (which has no
    /// value between its pixels).
    pub fn render_area(
        &self,
        sun_depth: &SunDepth,
        params: &Params,
        config: &RenderConfig,
        k: usize,
    ) -> Result<Image, EstimateError> {
        if k <= 1 {
            return self.render(sun_depth, params, config);
        }
        if matches!(self.sky, Sky::Image { .. }) {
            return Err(EstimateError::Setup(
                "a render over pixel areas needs a sky model, not an image".into(),
            ));
        }
        let fine = self.scaled(k, self.sky.clone())?;
        Ok(fine.render(sun_depth, params, config)?.box_filtered(k))
    }

    /// The medium for marching.
    pub fn medium(&self) -> Medium<'_> {
        Medium::new(self.grid, self.occupancy.as_ref())
    }

    /// The sun density depth for `sun_direction`, at every point this stage's camera can see.
    ///
    /// # Errors
    /// [`EstimateError::Setup`] for a zero or non-finite direction.
    pub fn sun_depth(
        &self,
        sun_direction: DVec3,
        config: &SunDepthConfig,
    ) -> Result<SunDepth, EstimateError> {
        SunDepth::new_in_view(&self.medium(), sun_direction, config, &self.camera)
            .map_err(|e| EstimateError::Setup(e.to_string()))
    }

    /// The view samples of every pixel under `sun_depth`.
    ///
    /// # Errors
    /// [`EstimateError::Setup`] when there are too many samples.
    pub fn view_samples(
        &self,
        sun_depth: &SunDepth,
        config: &ViewConfig,
    ) -> Result<ViewSamples, EstimateError> {
        ViewSamples::new(&self.medium(), &self.camera, sun_depth, config)
            .map_err(|e| EstimateError::Setup(e.to_string()))
    }

    /// The view samples of the pixels `pixels` (row-major indices) under `sun_depth`: those
    /// whose ray meets the cloud, in the order given.
    ///
    /// # Errors
    /// [`EstimateError::Setup`] when there are too many samples.
    pub fn view_samples_of(
        &self,
        sun_depth: &SunDepth,
        pixels: &[u32],
        config: &ViewConfig,
    ) -> Result<ViewSamples, EstimateError> {
        let paths = ViewPaths::new(&self.medium(), &self.camera, pixels, config)
            .map_err(|e| EstimateError::Setup(e.to_string()))?;
        Ok(paths.samples(self.grid, sun_depth))
    }

    /// Which pixels see the cloud, row major (an early-stopping march, see
    /// [`cloudfit_lightpath::cloud_pixels`]).
    pub fn cloud_pixels(&self, config: &ViewConfig) -> Vec<bool> {
        cloudfit_lightpath::cloud_pixels(&self.medium(), &self.camera, config)
    }

    /// The full-quality render for `params` under `sun_depth`.
    ///
    /// # Errors
    /// [`EstimateError::Setup`] for bad parameters or light.
    pub fn render(
        &self,
        sun_depth: &SunDepth,
        params: &Params,
        config: &RenderConfig,
    ) -> Result<Image, EstimateError> {
        self.with_setup(sun_depth, |setup| render(setup, params, config))
    }

    /// Calls `draw` with this stage's render setup under `sun_depth`.
    fn with_setup(
        &self,
        sun_depth: &SunDepth,
        draw: impl FnOnce(&Setup<'_>) -> Result<Image, cloudfit_integrator::IntegratorError>,
    ) -> Result<Image, EstimateError> {
        let medium = self.medium();
        let setup = Setup {
            medium: &medium,
            sun_depth,
            camera: &self.camera,
            sun_color: self.sun_color,
            sky: &self.sky,
            air_distance: self.air_distance,
        };
        draw(&setup).map_err(|e| EstimateError::Setup(e.to_string()))
    }

    /// [`Stage::render`]'s image from `samples`, which must be this stage's view samples of
    /// every pixel under `sun_depth` at `config.step` ([`cloudfit_integrator::render_samples`]).
    ///
    /// # Errors
    /// [`EstimateError::Setup`] for bad parameters or light, or samples of another size.
    pub fn render_samples(
        &self,
        sun_depth: &SunDepth,
        samples: &ViewSamples,
        params: &Params,
        config: &RenderConfig,
    ) -> Result<Image, EstimateError> {
        self.with_setup(sun_depth, |setup| {
            cloudfit_integrator::render_samples(setup, samples, params, config)
        })
    }

    /// The sky radiance behind every pixel, row major.
    pub fn sky_image(&self) -> Vec<[f32; 3]> {
        let (w, h) = (self.camera.width(), self.camera.height());
        let mut out = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                let r = self.sky.radiance(x, y, self.camera.ray_direction(x, y));
                out.push(r.map(|v| v as f32));
            }
        }
        out
    }
}

/// The report of `cloudfit info`: dimensions, voxel size, world bounds, non-empty bounds and
/// density statistics, one item a line.
pub fn volume_info(grid: &DensityGrid) -> String {
    use std::fmt::Write;
    let [nx, ny, nz] = grid.dims();
    let stats = grid.stats();
    let b = grid.world_bounds();
    let mut out = String::new();
    let _ = writeln!(
        out,
        "dims          {nx} x {ny} x {nz} ({} voxels)",
        nx * ny * nz
    );
    let h = grid.voxel_size();
    let _ = writeln!(out, "voxel size    [{}, {}, {}]", h.x, h.y, h.z);
    let _ = writeln!(
        out,
        "world bounds  [{}, {}, {}] .. [{}, {}, {}]",
        b.min.x, b.min.y, b.min.z, b.max.x, b.max.y, b.max.z
    );
    match (grid.nonempty_voxels(), grid.nonempty_bounds()) {
        (Some(v), Some(nb)) => {
            let _ = writeln!(
                out,
                "non-empty     voxels [{}, {}, {}] .. [{}, {}, {}], world [{:.4}, {:.4}, {:.4}] .. [{:.4}, {:.4}, {:.4}]",
                v.min[0],
                v.min[1],
                v.min[2],
                v.max_inclusive[0],
                v.max_inclusive[1],
                v.max_inclusive[2],
                nb.min.x,
                nb.min.y,
                nb.min.z,
                nb.max.x,
                nb.max.y,
                nb.max.z
            );
        }
        _ => {
            let _ = writeln!(out, "non-empty     none (every density is 0)");
        }
    }
    let _ = writeln!(
        out,
        "density       min {} max {} mean {:.6}",
        stats.min, stats.max, stats.mean
    );
    let _ = writeln!(
        out,
        "empty         {:.2}% of voxels",
        100.0 * stats.empty_fraction
    );
    out
}
