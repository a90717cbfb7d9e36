//! The crate's error type.

use std::path::PathBuf;

/// What can go wrong modelling a cloud from a photo.
///
/// Each message names the photo (or mask) and says what is wrong with it and, where the user can
/// do something about it, what.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The photo shows no cloud (the automatic mask found none).
    #[error(
        "{photo}: the photo shows no cloud to model (no pixel departs from the sky as a cloud does); give a --mask if the cloud is there"
    )]
    NoCloud {
        /// The photo, as named in messages.
        photo: String,
    },
    /// The given mask has no cloud pixel (or none left at the working size).
    #[error("{mask}: the cloud mask has no cloud pixels (white = cloud){detail}")]
    EmptyMask {
        /// The mask, as named in messages.
        mask: String,
        /// Why, where more can be said (starts with "; " or is empty).
        detail: String,
    },
    /// The cloud reaches the frame's edge: part of it is cut off, so its shape is unknown.
    #[error("{photo}: the cloud touches the frame's {edges} edge{plural}, so part of it is cut off and its shape cannot be modelled; give a --mask that holds only clouds inside the frame, or --allow-cut to model the cloud as the frame cuts it", plural = if edges.contains(" and ") { "s" } else { "" })]
    CloudAtEdge {
        /// The photo, as named in messages.
        photo: String,
        /// The edges touched: "left", "top and right", ...
        edges: String,
    },
    /// The photo holds no clear sky to read the sky behind the cloud from.
    #[error(
        "{photo}: the photo shows no clear sky around the cloud (overcast?), so the cloud's opacity cannot be read from it"
    )]
    NoSky {
        /// The photo, as named in messages.
        photo: String,
    },
    /// A setting is out of its range.
    #[error("bad model setting: {0}")]
    Config(String),
    /// Reading the photo or the mask, or encoding an output, failed.
    #[error(transparent)]
    Scene(#[from] cloudfit_scene::SceneError),
    /// The sky or mask computation refused the photo.
    #[error("{photo}: {source}")]
    Photo {
        /// The photo, as named in messages.
        photo: String,
        /// The error.
        source: cloudfit_atmosphere::PhotoError,
    },
    /// The volume could not be built or written.
    #[error(transparent)]
    Volume(#[from] cloudfit_volume::VolumeError),
    /// The preview render failed.
    #[error("the preview render failed: {0}")]
    Render(String),
    /// An output could not be written (nothing of the outputs is left behind).
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
}
