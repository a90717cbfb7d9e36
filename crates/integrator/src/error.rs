//! The crate's error type.

/// What can be wrong with a render's inputs.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum IntegratorError {
    /// A parameter is negative or not finite.
    #[error("bad parameters: {0}")]
    Params(String),
    /// The light, sky or distance does not fit the camera.
    #[error("bad render setup: {0}")]
    Setup(String),
}
