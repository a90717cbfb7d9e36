//! Reading and writing volumes by file extension, and the file helpers the formats share.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::{DensityGrid, VolumeError, npy, vdb, vol};

/// The extensions [`read_volume`] understands, as its errors list them.
const READ_EXTENSIONS: &str = ".npy, .vol, .vdb";

/// The extensions [`write_volume`] understands, as its errors list them.
const WRITE_EXTENSIONS: &str = ".npy, .vol, .vdb";

/// Reads a volume, choosing the format by the extension, case-insensitively: `.npy` (NumPy, see
/// [`npy::read_npy`]), `.vol` (Mitsuba, see [`vol::read_vol`]) or `.vdb` (OpenVDB, see
/// [`vdb::read_vdb`]).
///
/// `grid_name` selects a grid in a file holding several (OpenVDB); other formats ignore it.
///
/// # Errors
/// A [`VolumeError`] naming the file and the problem; [`VolumeError::Format`] for an unknown or
/// missing extension, listing the supported ones.
pub fn read_volume(path: &Path, grid_name: Option<&str>) -> Result<DensityGrid, VolumeError> {
    match extension(path).as_deref() {
        Some("npy") => npy::read_npy(path),
        Some("vol") => vol::read_vol(path),
        Some("vdb") => vdb::read_vdb(path, grid_name),
        other => Err(unsupported_extension(path, other, READ_EXTENSIONS)),
    }
}

/// Writes a volume, choosing the format by the extension, case-insensitively: `.npy` (see
/// [`npy::write_npy`]), `.vol` (see [`vol::write_vol`]) or `.vdb` (see [`vdb::write_vdb`]: one
/// float grid named `density`). The file is replaced atomically: the
/// data goes to a temporary file beside it, which is then renamed over it.
///
/// # Errors
/// [`VolumeError::Io`] naming the file when it cannot be written; [`VolumeError::Format`] for
/// an unknown or missing extension, listing the supported ones.
pub fn write_volume(path: &Path, grid: &DensityGrid) -> Result<(), VolumeError> {
    match extension(path).as_deref() {
        Some("npy") => npy::write_npy(path, grid),
        Some("vol") => vol::write_vol(path, grid),
        Some("vdb") => vdb::write_vdb(path, grid, "density"),
        other => Err(unsupported_extension(path, other, WRITE_EXTENSIONS)),
    }
}

/// The lowercased extension of `path`, if it has one.
fn extension(path: &Path) -> Option<String> {
    path.extension()
        .map(|extension| extension.to_string_lossy().to_ascii_lowercase())
}

fn unsupported_extension(path: &Path, extension: Option<&str>, supported: &str) -> VolumeError {
    let message = match extension {
        Some(extension) => {
            format!("unknown volume file extension '.{extension}' (supported: {supported})")
        }
        None => {
            format!("the file name has no extension to choose a format by (supported: {supported})")
        }
    };
    VolumeError::Format {
        path: path.to_path_buf(),
        message,
    }
}

/// Reads a whole file, naming it in the error.
pub(crate) fn read_file(path: &Path) -> Result<Vec<u8>, VolumeError> {
    std::fs::read(path).map_err(|source| VolumeError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes a file atomically: `write` fills `<path>.tmp-<pid>` beside it, which is flushed, synced
/// and renamed over `path`. On failure the temporary file is removed and `path` is untouched.
pub(crate) fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> Result<(), VolumeError> {
    let temporary = temporary_path(path);
    let result = (|| {
        let mut writer = BufWriter::new(File::create(&temporary)?);
        write(&mut writer)?;
        let file = writer.into_inner().map_err(|error| error.into_error())?;
        file.sync_all()?;
        drop(file);
        std::fs::rename(&temporary, path)
    })();
    result.map_err(|source| {
        // Best effort: the original error is the one worth reporting.
        let _ = std::fs::remove_file(&temporary);
        VolumeError::Io {
            path: path.to_path_buf(),
            source,
        }
    })
}

/// `<path>.tmp-<pid>`, in the same folder so that the rename stays on one file system.
fn temporary_path(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_os_string();
    name.push(format!(".tmp-{}", std::process::id()));
    PathBuf::from(name)
}
