//! The crate's error type.

use std::path::PathBuf;

/// What can go wrong building or reading a volume.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VolumeError {
    /// The dimensions or value count are impossible.
    #[error("bad grid shape: {0}")]
    Shape(String),
    /// A density is negative, NaN or infinite.
    #[error("voxel ({}, {}, {}) has density {value}; densities must be finite and >= 0", voxel[0], voxel[1], voxel[2])]
    BadDensity {
        /// The voxel's index.
        voxel: [usize; 3],
        /// The offending value.
        value: f32,
    },
    /// The origin or voxel size is not usable.
    #[error("bad grid transform: {0}")]
    Transform(String),
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// A file's content is malformed.
    #[error("{}: {message}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong, with the byte offset where it helps.
        message: String,
    },
    /// A file's grid is valid but its values are not (wraps the grid error with the file).
    #[error("{}: {source}", path.display())]
    Content {
        /// The file.
        path: PathBuf,
        /// The grid error.
        #[source]
        source: Box<VolumeError>,
    },
}
