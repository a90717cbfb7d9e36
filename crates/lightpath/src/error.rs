//! The crate's error type.

/// What can be wrong with a camera or a sun.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LightpathError {
    /// The camera's parameters are unusable.
    #[error("camera: {0}")]
    Camera(String),
    /// The sun direction or its lattice is unusable.
    #[error("sun: {0}")]
    Sun(String),
    /// The view samples would exceed what the index types can hold.
    #[error("view samples: {0}")]
    TooLarge(String),
}
