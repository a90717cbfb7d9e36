//! Every file a user hands cloudfit or gets back, read and written as docs/CONVENTIONS.md fixes them.
//!
//! The primary thing provided by this crate is [`load_scene`], which reads a `scene.json` (the
//! volume, camera, sun, sky and air of one job) into a [`Scene`] with its density grid loaded and
//! placed. Around it: the parameters file ([`load_params`], [`write_params`]), photographs and
//! masks ([`load_photo`], [`load_mask`]), and the outputs ([`write_exr`], [`write_png_linear`],
//! [`write_png_codes`], [`write_mask_png`], [`write_json`], [`write_bytes`]), each written whole
//! through a temporary file and a rename, and [`check_output_not_input`].
//!
//! It renders nothing and estimates nothing: it turns files into checked values and back.
//!
//! Conventions:
//! - World space is right-handed with y up, lengths in world units. Paths in a scene file are
//!   relative to the scene file's folder.
//! - The sun's `direction` points from the scene toward the sun and is normalised on load. It may
//!   be given as `"azimuth_deg"` and `"elevation_deg"` instead: direction = `(cos(el) sin(az),
//!   sin(el), cos(el) cos(az))`, so azimuth 0 looks toward +z, 90 toward +x, elevation 90 is
//!   straight up ([`sun_direction_from_angles`]). Written files always hold `direction`.
//! - Radiance is linear RGB. An 8-bit image holds sRGB code values: photos are kept as codes
//!   ([`Photo`]); a linear image written as PNG is clamped to [0, 1], sRGB-encoded (`12.92 c` below
//!   0.0031308, else `1.055 c^(1/2.4) - 0.055`) and stored as `floor(255 v + 0.5)`. EXR is linear
//!   f32.
//! - Images are row major, pixel `(x, y)` at `y * width + x`, `y = 0` at the top.
//! - JSON files are strict: an unknown key, a key given twice or a missing required key is an
//!   error naming the key and the object holding it.
//!
//! ```
//! use std::path::Path;
//! use cloudfit_scene::{SkySpec, parse_scene};
//!
//! let json = r#"{
//!   "volume": {"path": "cloud.npy", "voxel_size": 1.0, "origin": [0, 0, 0], "density_scale": 1.0},
//!   "camera": {"position": [140, 50, -320], "look_at": [140, 50, 93], "up": [0, 1, 0],
//!              "fov_y_deg": 40, "width": 640, "height": 480},
//!   "sun":    {"direction": [0.4, 0.8, -0.45], "color": [1.0, 0.97, 0.92]},
//!   "sky":    {"color": [0.30, 0.50, 0.85]},
//!   "atmosphere": {"distance": 1.0}
//! }"#;
//! let scene = parse_scene(json, Path::new("/jobs/a"), Path::new("/jobs/a/scene.json"))?;
//! assert_eq!(scene.volume_path(), Path::new("/jobs/a/cloud.npy"));
//! assert!((scene.sun.direction.unwrap().length() - 1.0).abs() < 1e-12);
//! assert_eq!(scene.sky, SkySpec::Constant([0.30, 0.50, 0.85]));
//! assert_eq!(scene.camera.resolve_size(None)?, (640, 480));
//!
//! let bad = json.replace("fov_y_deg", "fov");
//! let error = parse_scene(&bad, Path::new("."), Path::new("scene.json")).unwrap_err();
//! assert!(error.to_string().starts_with(r#"scene.json: unknown key "fov" in "camera""#));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

mod de;
mod error;
mod output;
mod params;
mod photo;
mod scene;

pub use error::SceneError;
pub use output::{
    check_output_not_input, read_exr, write_bytes, write_exr, write_json, write_mask_png,
    write_png_codes, write_png_linear,
};
pub use params::{load_params, parse_params, write_params};
pub use photo::{Photo, load_mask, load_photo, resize_mask, working_size};
pub use scene::{
    CameraSpec, RangesSpec, Scene, SceneFile, SkySpec, SunSpec, VolumeSpec, load_scene,
    parse_scene, sun_direction_from_angles, write_scene,
};

/// Most pixels an image may have, read or written (100 megapixels); also the most a camera's
/// `width x height` may ask for.
pub const MAX_PIXELS: usize = 100_000_000;
