//! The pinhole camera, with rays through any point of the image plane.

use glam::DVec3;

use crate::ReferenceError;
use crate::error::finite_vector;

/// A pinhole camera: at `position`, looking at `look_at`, `up` as the up hint, a vertical field
/// of view of `fov_y_deg` degrees and an image of `width x height` pixels.
///
/// Frame: `forward = normalize(look_at - position)`, `right = normalize(forward x up)`, `up' =
/// right x forward`. The image point `(px, py)` (pixel `(x, y)` covers `[x, x + 1] x [y, y + 1]`,
/// `y = 0` at the top) looks along `normalize(forward + u right + v up')` with `u = (2 px / W - 1)
/// tan(fov / 2) W / H` and `v = (1 - 2 py / H) tan(fov / 2)`.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceCamera {
    /// Centre of projection, world coordinates.
    pub position: DVec3,
    /// A point the camera looks at.
    pub look_at: DVec3,
    /// The up hint; must not be parallel to the view direction.
    pub up: DVec3,
    /// Vertical field of view in degrees, in `(0, 180)`.
    pub fov_y_deg: f64,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
}

/// A [`ReferenceCamera`] turned into its frame, ready to give ray directions.
#[derive(Clone, Copy, Debug)]
pub(crate) struct CameraFrame {
    pub(crate) position: DVec3,
    forward: DVec3,
    right: DVec3,
    up: DVec3,
    tan_half_fov_y: f64,
    width: f64,
    height: f64,
}

impl ReferenceCamera {
    /// Unit direction of the ray through image point `(px, py)` (see the type's docs).
    ///
    /// # Errors
    /// As [`ReferenceCamera::validate`].
    pub fn direction(&self, px: f64, py: f64) -> Result<DVec3, ReferenceError> {
        Ok(self.frame()?.direction(px, py))
    }

    /// Checks the camera.
    ///
    /// # Errors
    /// [`ReferenceError::Value`] for a non-finite vector, a field of view outside `(0, 180)` or a
    /// zero side; [`ReferenceError::NoViewDirection`] when `position == look_at`;
    /// [`ReferenceError::UpParallel`] for a zero up hint or one parallel to the view direction.
    pub fn validate(&self) -> Result<(), ReferenceError> {
        self.frame().map(|_| ())
    }

    /// The camera's frame, after checking it.
    pub(crate) fn frame(&self) -> Result<CameraFrame, ReferenceError> {
        finite_vector("camera.position", self.position)?;
        finite_vector("camera.look_at", self.look_at)?;
        finite_vector("camera.up", self.up)?;
        if !(self.fov_y_deg.is_finite() && self.fov_y_deg > 0.0 && self.fov_y_deg < 180.0) {
            return Err(ReferenceError::Value {
                field: "camera.fov_y_deg",
                value: self.fov_y_deg.to_string(),
                requirement: "strictly between 0 and 180",
            });
        }
        for (field, size) in [("camera.width", self.width), ("camera.height", self.height)] {
            if size == 0 {
                return Err(ReferenceError::Value {
                    field,
                    value: "0".into(),
                    requirement: "at least 1",
                });
            }
        }
        let view = self.look_at - self.position;
        if view.length() == 0.0 {
            return Err(ReferenceError::NoViewDirection(self.position.to_string()));
        }
        let forward = view.normalize();
        let cross = forward.cross(self.up);
        if self.up.length() == 0.0 || cross.length() <= 1e-9 * self.up.length() {
            return Err(ReferenceError::UpParallel {
                up: self.up.to_string(),
                forward: forward.to_string(),
            });
        }
        let right = cross.normalize();
        Ok(CameraFrame {
            position: self.position,
            forward,
            right,
            up: right.cross(forward),
            tan_half_fov_y: (0.5 * self.fov_y_deg.to_radians()).tan(),
            width: self.width as f64,
            height: self.height as f64,
        })
    }
}

impl CameraFrame {
    /// Unit direction of the ray through image point `(px, py)`.
    #[inline]
    pub(crate) fn direction(&self, px: f64, py: f64) -> DVec3 {
        let u = (2.0 * px / self.width - 1.0) * self.tan_half_fov_y * self.width / self.height;
        let v = (1.0 - 2.0 * py / self.height) * self.tan_half_fov_y;
        (self.forward + u * self.right + v * self.up).normalize()
    }
}
