//! The crate's error type.

use std::path::{Path, PathBuf};

use cloudfit_volume::VolumeError;

/// What can go wrong reading or writing one of cloudfit's files.
///
/// Every message names the file and the problem and is complete on its own: an underlying error
/// (from the operating system, the JSON parser, an image decoder or the volume reader) is part of
/// the message rather than a separate `source()`, so `{}` and anyhow's `{:#}` print it once.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SceneError {
    /// A file could not be opened, read, written or renamed.
    #[error("{}: {error}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        error: std::io::Error,
    },
    /// A JSON file is not valid JSON (the message has the line and column), or a value could not
    /// be encoded.
    #[error("{}: {error}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The parser's error.
        error: serde_json::Error,
    },
    /// A JSON object holds a key that this format does not have.
    #[error(
        "{}: unknown key \"{key}\" {} (expected one of: {})",
        path.display(),
        place_phrase(place),
        expected.join(", ")
    )]
    UnknownKey {
        /// The file.
        path: PathBuf,
        /// The key as written.
        key: String,
        /// The object holding it, as a dotted path (`"camera"`, `"sky.gradient"`); empty for the
        /// top level.
        place: String,
        /// The keys that object may hold.
        expected: Vec<String>,
    },
    /// A JSON object holds a key twice.
    #[error(
        "{}: duplicate key \"{key}\" {} (line {line}, column {column})",
        path.display(),
        place_phrase(place)
    )]
    DuplicateKey {
        /// The file.
        path: PathBuf,
        /// The key as written.
        key: String,
        /// The object holding it (dotted path, empty for the top level).
        place: String,
        /// The line of the second occurrence, from 1.
        line: usize,
        /// The column where serde found it, from 1.
        column: usize,
    },
    /// A JSON object lacks a required key.
    #[error("{}: missing key \"{key}\" {}", path.display(), place_phrase(place))]
    MissingKey {
        /// The file.
        path: PathBuf,
        /// The missing key.
        key: String,
        /// The object that should hold it (dotted path, empty for the top level).
        place: String,
    },
    /// A value has the wrong type or is out of its range, or (with an empty `field`) the file as a
    /// whole is not a JSON text cloudfit reads (too large, not UTF-8).
    #[error("{}: {}{message}", path.display(), field_phrase(field))]
    InvalidValue {
        /// The file.
        path: PathBuf,
        /// The value's dotted path (`"camera.fov_y_deg"`, `"volume.voxel_size[1]"`); empty when
        /// the problem is the whole file.
        field: String,
        /// What is wrong with it.
        message: String,
    },
    /// A parameter set is out of range (the message names the key).
    #[error("{}: {message}", path.display())]
    InvalidParams {
        /// The params file.
        path: PathBuf,
        /// What is wrong, from `Params::validate`.
        message: String,
    },
    /// The scene's volume could not be read or does not accept the scene's overrides.
    #[error("{}: {}", scene.display(), volume_phrase(volume, error))]
    Volume {
        /// The scene file.
        scene: PathBuf,
        /// The volume file.
        volume: PathBuf,
        /// The volume crate's error.
        error: VolumeError,
    },
    /// An image file is not a PNG, JPEG or EXR image, is truncated or otherwise cannot be decoded.
    #[error("{}: {message}", path.display())]
    Image {
        /// The file.
        path: PathBuf,
        /// What is wrong, with the decoder's own words where it has them.
        message: String,
    },
    /// An image's header claims more pixels than cloudfit decodes.
    #[error(
        "{}: the image claims {width}x{height} pixels, over the limit of {} megapixels",
        path.display(),
        crate::MAX_PIXELS / 1_000_000
    )]
    ImageTooLarge {
        /// The file.
        path: PathBuf,
        /// The width the header claims.
        width: u64,
        /// The height the header claims.
        height: u64,
    },
    /// A mask's size differs from the photo's.
    #[error(
        "{}: the mask is {}x{} pixels but the photo is {}x{}",
        path.display(),
        found.0,
        found.1,
        expected.0,
        expected.1
    )]
    MaskSize {
        /// The mask file.
        path: PathBuf,
        /// The photo's width and height.
        expected: (usize, usize),
        /// The mask's width and height.
        found: (usize, usize),
    },
    /// A mask marks no pixel as cloud.
    #[error("{}: empty mask: no pixel is white (code >= 128), so no pixel is cloud", path.display())]
    EmptyMask {
        /// The mask file.
        path: PathBuf,
    },
    /// The render size cannot be decided: the camera and the photo disagree, or neither gives it.
    #[error("{}{message}", scene_prefix(scene.as_deref()))]
    ImageSize {
        /// The scene file, where known.
        scene: Option<PathBuf>,
        /// What disagrees, with both sizes.
        message: String,
    },
    /// A pixel buffer handed to a writer does not match the image size.
    #[error("{}: {message}", path.display())]
    Buffer {
        /// The file that was to be written.
        path: PathBuf,
        /// What does not match.
        message: String,
    },
    /// An output file would overwrite one of the inputs.
    #[error("{}: the output would overwrite the input {}", output.display(), input.display())]
    OutputIsInput {
        /// The output as given.
        output: PathBuf,
        /// The input it would overwrite, as given.
        input: PathBuf,
    },
}

impl SceneError {
    pub(crate) fn io(path: &Path, error: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            error,
        }
    }

    pub(crate) fn image(path: &Path, message: impl Into<String>) -> Self {
        Self::Image {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }

    pub(crate) fn buffer(path: &Path, message: impl Into<String>) -> Self {
        Self::Buffer {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }
}

/// `volume <file>: <problem>`, naming the volume file once: a reader's error already starts with
/// it, an error of the scene's overrides does not.
fn volume_phrase(volume: &Path, error: &VolumeError) -> String {
    let message = error.to_string();
    let named = format!("{}: ", volume.display());
    if message.starts_with(&named) {
        format!("volume {message}")
    } else {
        format!("volume {named}{message}")
    }
}

fn field_phrase(field: &str) -> String {
    if field.is_empty() {
        String::new()
    } else {
        format!("\"{field}\": ")
    }
}

fn place_phrase(place: &str) -> String {
    if place.is_empty() {
        "at the top level".to_string()
    } else {
        format!("in \"{place}\"")
    }
}

fn scene_prefix(scene: Option<&Path>) -> String {
    scene.map_or_else(String::new, |path| format!("{}: ", path.display()))
}
