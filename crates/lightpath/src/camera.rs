//! The pinhole camera of docs/CONVENTIONS.md section 3.

use cloudfit_volume::Aabb;
use glam::DVec3;

use crate::LightpathError;

/// A pinhole camera: one ray per pixel through the pixel's centre.
///
/// Pixel `(x, y)` has `y = 0` at the top. Its ray leaves [`Camera::position`] in the direction
/// `normalize(forward + u * right + v * up')` with `u = (2 (x + 0.5) / W - 1) tan(fov_y / 2) W / H`
/// and `v = (1 - 2 (y + 0.5) / H) tan(fov_y / 2)`, where `right = normalize(forward x up)` and
/// `up' = right x forward`.
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    position: DVec3,
    forward: DVec3,
    right: DVec3,
    up: DVec3,
    tan_half_fov_y: f64,
    width: usize,
    height: usize,
}

impl Camera {
    /// A camera at `position` looking at `look_at`, with `up` as the up hint, a vertical field of
    /// view of `fov_y_deg` degrees and an image of `width x height` pixels.
    ///
    /// # Errors
    /// [`LightpathError::Camera`] when a vector is not finite, `position == look_at`, `up` is zero
    /// or parallel to the view direction, the field of view is not in `(0, 180)` degrees, or a size
    /// is zero.
    pub fn new(
        position: DVec3,
        look_at: DVec3,
        up: DVec3,
        fov_y_deg: f64,
        width: usize,
        height: usize,
    ) -> Result<Self, LightpathError> {
        let bad = |message: String| Err(LightpathError::Camera(message));
        if !(position.is_finite() && look_at.is_finite() && up.is_finite()) {
            return bad("position, look_at and up must be finite".into());
        }
        if !(fov_y_deg.is_finite() && fov_y_deg > 0.0 && fov_y_deg < 180.0) {
            return bad(format!(
                "fov_y_deg = {fov_y_deg}: must lie strictly between 0 and 180"
            ));
        }
        if width == 0 || height == 0 {
            return bad(format!("image size {width}x{height} has a zero side"));
        }
        let view = look_at - position;
        if view.length() == 0.0 {
            return bad("position and look_at are the same point".into());
        }
        let forward = view.normalize();
        let cross = forward.cross(up);
        if up.length() == 0.0 || cross.length() <= 1e-9 * up.length() {
            return bad(format!(
                "up {up} is parallel to the view direction {forward}"
            ));
        }
        let right = cross.normalize();
        let true_up = right.cross(forward);
        Ok(Self {
            position,
            forward,
            right,
            up: true_up,
            tan_half_fov_y: (fov_y_deg.to_radians() * 0.5).tan(),
            width,
            height,
        })
    }

    /// The same camera with an image of `width x height` pixels (the same view and field of
    /// view): `k` times the size on each side gives each pixel's `k x k` sub-pixel rays.
    ///
    /// # Errors
    /// [`LightpathError::Camera`] when a size is zero.
    pub fn with_size(&self, width: usize, height: usize) -> Result<Self, LightpathError> {
        if width == 0 || height == 0 {
            return Err(LightpathError::Camera(format!(
                "image size {width}x{height} has a zero side"
            )));
        }
        Ok(Self {
            width,
            height,
            ..self.clone()
        })
    }

    /// The centre of projection.
    pub fn position(&self) -> DVec3 {
        self.position
    }

    /// Unit view direction.
    pub fn forward(&self) -> DVec3 {
        self.forward
    }

    /// Image width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Image height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Number of pixels.
    pub fn pixel_count(&self) -> usize {
        self.width * self.height
    }

    /// Whether a ray of this camera (through any point of its image) may meet `bounds`: false
    /// only when the box lies wholly behind the camera or wholly beyond one side of the view
    /// frustum. Conservative: a box near a frustum's corner may be reported visible though no
    /// ray meets it.
    pub fn may_see(&self, bounds: &Aabb) -> bool {
        let tan_y = self.tan_half_fov_y;
        let tan_x = tan_y * self.width as f64 / self.height as f64;
        // Per plane, whether every corner so far is outside it: behind, right, left, top, bottom.
        let mut outside = [true; 5];
        for corner in bounds.corners() {
            let d = corner - self.position;
            let (x, y, z) = (d.dot(self.right), d.dot(self.up), d.dot(self.forward));
            let sides = [
                z <= 0.0,
                x > z * tan_x,
                x < -z * tan_x,
                y > z * tan_y,
                y < -z * tan_y,
            ];
            for (out, side) in outside.iter_mut().zip(sides) {
                *out &= side;
            }
        }
        !outside.iter().any(|&out| out)
    }

    /// Unit direction of the ray through the centre of pixel `(x, y)`.
    #[inline]
    pub fn ray_direction(&self, x: usize, y: usize) -> DVec3 {
        let (w, h) = (self.width as f64, self.height as f64);
        let u = (2.0 * (x as f64 + 0.5) / w - 1.0) * self.tan_half_fov_y * w / h;
        let v = (1.0 - 2.0 * (y as f64 + 0.5) / h) * self.tan_half_fov_y;
        (self.forward + u * self.right + v * self.up).normalize()
    }
}
