//! What the reference renderer refuses.

/// An input the reference renderer cannot render, naming the field and what is wrong with it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ReferenceError {
    /// A number or vector that is not finite, out of its range, or of the wrong sign.
    #[error("{field} is {value}; it must be {requirement}")]
    Value {
        /// The field, as `struct.field` (for example `camera.fov_y_deg`).
        field: &'static str,
        /// The value given, printed.
        value: String,
        /// What the field must be.
        requirement: &'static str,
    },
    /// The camera's position and `look_at` are the same point, so it has no view direction.
    #[error("camera.position and camera.look_at are the same point {0}")]
    NoViewDirection(String),
    /// The camera's up hint is zero or parallel to its view direction.
    #[error("camera.up {up} is zero or parallel to the view direction {forward}")]
    UpParallel {
        /// The up hint, printed.
        up: String,
        /// The unit view direction, printed.
        forward: String,
    },
    /// The image would need more rays (or pixels) than the renderer takes on.
    #[error(
        "{width}x{height} pixels with {subpixels}x{subpixels} sub-pixel rays exceed the limit of \
         {max_pixels} pixels and {max_rays} rays"
    )]
    TooLarge {
        /// Image width in pixels.
        width: usize,
        /// Image height in pixels.
        height: usize,
        /// Sub-pixel rays per pixel side.
        subpixels: usize,
        /// [`crate::MAX_PIXELS`].
        max_pixels: usize,
        /// [`crate::MAX_RAYS`].
        max_rays: usize,
    },
}

/// `Ok` when `value` is finite and `>= 0`, else [`ReferenceError::Value`] for `field`.
pub(crate) fn non_negative(field: &'static str, value: f64) -> Result<(), ReferenceError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ReferenceError::Value {
            field,
            value: value.to_string(),
            requirement: "finite and >= 0",
        })
    }
}

/// `Ok` when every channel of `color` is finite and `>= 0`, else [`ReferenceError::Value`].
pub(crate) fn non_negative_rgb(field: &'static str, color: [f64; 3]) -> Result<(), ReferenceError> {
    if color.iter().all(|c| c.is_finite() && *c >= 0.0) {
        Ok(())
    } else {
        Err(ReferenceError::Value {
            field,
            value: format!("{color:?}"),
            requirement: "finite and >= 0 in every channel",
        })
    }
}

/// `Ok` when every component of `vector` is finite, else [`ReferenceError::Value`].
pub(crate) fn finite_vector(
    field: &'static str,
    vector: glam::DVec3,
) -> Result<(), ReferenceError> {
    if vector.is_finite() {
        Ok(())
    } else {
        Err(ReferenceError::Value {
            field,
            value: vector.to_string(),
            requirement: "finite",
        })
    }
}
