//! Reading and writing volumes by file extension.
use std::path::Path;

use crate::{DensityGrid, VolumeError};

/// Reads a volume, choosing the format by the extension (`.npy`, `.vol`, `.vdb`).
///
/// `grid_name` selects a grid in a file holding several (OpenVDB); other formats ignore it.
///
/// # Errors
/// A [`VolumeError`] naming the file and the problem.
pub fn read_volume(path: &Path, grid_name: Option<&str>) -> Result<DensityGrid, VolumeError> {
    let _ = grid_name;
    Err(VolumeError::Format {
        path: path.to_path_buf(),
        message: "not implemented yet".into(),
    })
}

/// Writes a volume, choosing the format by the extension (`.npy` or `.vol`).
///
/// # Errors
/// A [`VolumeError`] naming the file and the problem.
pub fn write_volume(path: &Path, grid: &DensityGrid) -> Result<(), VolumeError> {
    let _ = grid;
    Err(VolumeError::Format {
        path: path.to_path_buf(),
        message: "not implemented yet".into(),
    })
}
