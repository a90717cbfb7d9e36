//! A cumulus cloud's density volume modelled from one photograph, so that a user with only a
//! photo can estimate the cloud's rendering parameters and relight it.
//!
//! The primary thing provided by this crate is [`model_scene`]: from a photo's sRGB codes (and,
//! optionally, a cloud mask) to a scene folder that `cloudfit estimate` reads as it is: an
//! OpenVDB volume whose projection covers the photo's cloud pixel for pixel, a `scene.json`
//! whose camera frames it as the photo does (the sky read from the photo, the sun's direction
//! left to be estimated), the mask, a preview render and a report. [`run_model`] does the same
//! from files (`cloudfit model`), with the field of view from the photo's EXIF focal length.
//!
//! It is not a reconstruction: one photo cannot say what the far side of a cloud looks like.
//! The volume is a plausible cumulus that looks like the photo's cloud from the photo's
//! viewpoint, the way the paper's ref. 11 (Dobashi, Shinzo and Yamamoto, "Modeling of Clouds
//! from a Single Photograph", Pacific Graphics 2010) builds one. It models cumulus only (ref. 11
//! also treats cirrus as a texture and altocumulus as metaballs), and it estimates nothing about
//! the light: that is `cloudfit-estimate`'s job, on the volume modelled here.
//!
//! # The method
//!
//! 1. **Mask and sky.** The photo is reduced to a working size ([`ModelConfig::max_size`]); its
//!    cloud pixels come from the given mask or from `cloudfit-atmosphere`'s segmentation, which
//!    also marks ground and other non-sky pixels. The sky behind the cloud is filled in smoothly
//!    from the clear sky around it (`fill_sky_along`). A cloud that touches the frame's edge is
//!    cut off and refused, unless [`ModelConfig::allow_cut`] asks to model it as the frame cuts
//!    it.
//! 2. **Cloud image** (ref. 11's first step). Under single scattering a cloud pixel is the light
//!    the cloud sends plus the sky seen through it:
//!    `photo = intensity * colour + (1 - opacity) * sky`. The cloud's colour is one colour for the whole cloud (in the renderer's model every
//!    term of the cloud's light is proportional to the sun's colour), taken from its most opaque
//!    pixels; each pixel's three channels then give its opacity and intensity by least squares.
//!    Haze in front of the cloud lets some sky through everywhere, so opacities are divided by
//!    that of the cloud's most opaque tenth.
//! 3. **Shape** (ref. 11's cumulus, with the symmetric profile of its follow-ups). Each cloud
//!    (connected part of the mask) is inflated into a solid symmetric about a mid-plane
//!    perpendicular to the view: at distance `d` from the cloud's outline its depth is `2 sqrt(d
//!    (2R - d))`, the depth of a sphere of the cloud's inscribed radius `R` seen from the side.
//!    Only the sky counts as outline: ground in front of the cloud and the frame's edge do not
//!    thin it, and neither does the sky just below its lowest row, so it keeps its full depth
//!    down to a flat base: the plane through the camera and that row's lower edge (horizontal
//!    for a cloud at the camera's height), so that near and far side project onto that row. The photo gives the surface detail: a
//!    pixel brighter than the cloud around it makes the cloud deeper there (ref. 11's "thick
//!    where bright"), within [`ModelConfig::detail`].
//! 4. **Density.** A column's density is [`ModelConfig::core_density`] where the photo shows
//!    the cloud opaque; where it shows it translucent (its rim), the column carries just the
//!    mass that gives the photo's opacity at [`ModelConfig::reference_extinction`]. Densities
//!    rise smoothly over a voxel or two at every surface.
//! 5. **Placement.** The camera sits at the origin looking along +z, +y up, with the photo's
//!    field of view; the cloud's mid-plane lies at the distance where one voxel (one world unit)
//!    spans the working pixels that make the cloud's longer side [`ModelConfig::resolution`]
//!    voxels long (a voxel spans at least one pixel). Every voxel takes the density of the pixel it projects onto, so the volume's
//!    projection is the mask, pixel for pixel ([`ModelledScene::footprint_iou`] measures it).
//!
//! All of it takes a fraction of a second at the working size; it needs no sun direction.
//!
//! Conventions: world space is right-handed with y up, lengths in world units (one voxel), the
//! camera's right is -x. Photos hold sRGB codes, decoded with the standard curve; images are row
//! major with `y = 0` at the top.
//!
//! ```
//! use cloudfit_model::{ModelConfig, model_scene};
//! use cloudfit_scene::Photo;
//!
//! // A white puff on a blue sky, 96 x 64 pixels.
//! let (width, height) = (96, 64);
//! let codes = (0..width * height)
//!     .map(|p| {
//!         let (x, y) = ((p % width) as f64 - 48.0, (p / width) as f64 - 34.0);
//!         let puff = (x / 26.0).powi(2) + (y / 14.0).powi(2) < 1.0 && y < 8.0;
//!         if puff { [235, 235, 232] } else { [70, 120, (200 - p / width) as u8] }
//!     })
//!     .collect();
//! let photo = Photo { width, height, codes };
//! let out = std::env::temp_dir().join(format!("cloudfit-model-doc-{}", std::process::id()));
//! let config = ModelConfig { resolution: 48, ..ModelConfig::default() };
//! let scene = model_scene(&photo, None, 40.0, &out, &config)?;
//! assert!(scene.footprint_iou > 0.85, "{}", scene.footprint_iou);
//! assert!(scene.scene_path.is_file() && scene.volume_path.is_file());
//! let grid = cloudfit_volume::read_volume(&scene.volume_path, None)?;
//! assert!(grid.stats().max > 0.5);
//! # std::fs::remove_dir_all(&out)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

mod cloud_image;
mod distance;
mod error;
mod exif;
mod model;
mod output;
mod shape;
mod volume;

pub use cloud_image::CloudImage;
pub use error::ModelError;
pub use exif::{FovSource, exif_fov_y_deg};
pub use model::{ModelCamera, ModelTimings, ModelledCloud};
pub use output::{
    MASK_FILE, ModelJob, ModelledScene, PREVIEW_FILE, REPORT_FILE, SCENE_FILE, VOLUME_FILE,
    model_scene, run_model,
};
pub use volume::MAX_MODEL_VOXELS;

/// The settings of the modelling. The defaults suit photos and synthetic images alike.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ModelConfig {
    /// Longest side, in pixels, of the working image the cloud is modelled at (larger photos
    /// are reduced to it, as the estimate reduces them). Default 800; at least 16.
    pub max_size: usize,
    /// The cloud's bounding box's longer side, in voxels (at most its length in working
    /// pixels: a voxel spans at least one pixel). Default 160; 8 to 1024.
    pub resolution: usize,
    /// Model a cloud that touches the frame's edge as the frame cuts it, instead of refusing
    /// it. Default false.
    pub allow_cut: bool,
    /// The vertical field of view, in degrees, when neither the caller nor the photo's EXIF
    /// gives one. Default 50.
    pub default_fov_y_deg: f64,
    /// The extinction kappa at which a translucent column's opacity equals the photo's: the
    /// middle of the estimate's range, so that the estimate finds the cloud's own. Default 0.5.
    pub reference_extinction: f64,
    /// The density of the cloud's opaque core. Default 1.
    pub core_density: f32,
    /// How strongly the photo's brightness varies the cloud's depth: a pixel `r` times as
    /// bright as the cloud around it makes the cloud `1 + detail (r - 1)` times as deep (within
    /// 0.6 to 1.4). Default 0.3; 0 turns the detail off.
    pub detail: f64,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self {
            max_size: 800,
            resolution: 160,
            allow_cut: false,
            default_fov_y_deg: 50.0,
            reference_extinction: 0.5,
            core_density: 1.0,
            detail: 0.3,
        }
    }
}

impl ModelConfig {
    /// Checks every setting's range.
    ///
    /// # Errors
    /// [`ModelError::Config`] naming the first setting out of range.
    pub fn validate(&self) -> Result<(), ModelError> {
        let bad = |message: String| Err(ModelError::Config(message));
        if self.max_size < 16 {
            return bad(format!("max_size {} must be at least 16", self.max_size));
        }
        if !(8..=1024).contains(&self.resolution) {
            return bad(format!(
                "resolution {} must lie in 8..=1024 voxels",
                self.resolution
            ));
        }
        let fov = self.default_fov_y_deg;
        if !(fov.is_finite() && fov > 0.0 && fov < 180.0) {
            return bad(format!(
                "default_fov_y_deg {fov} must lie strictly between 0 and 180"
            ));
        }
        let kappa = self.reference_extinction;
        if !(kappa.is_finite() && kappa > 0.0) {
            return bad(format!("reference_extinction {kappa} must be > 0"));
        }
        if !(self.core_density.is_finite() && self.core_density > 0.0) {
            return bad(format!("core_density {} must be > 0", self.core_density));
        }
        if !(self.detail.is_finite() && (0.0..=1.0).contains(&self.detail)) {
            return bad(format!("detail {} must lie in [0, 1]", self.detail));
        }
        Ok(())
    }
}
