//! Mitsuba `.vol` volumes (little-endian).
//!
//! Layout: the bytes `VOL`, the version byte 3, then `int32` encoding (only 1 = `float32` is
//! readable), `int32` `xres`, `yres`, `zres`, `int32` channels (only 1 is readable), six `float32`
//! bounding-box values `xmin, ymin, zmin, xmax, ymax, zmax`, then the values, indexed
//! `((z * yres + y) * xres + x) * channels + c` (x fastest, the reverse of this crate's order).
//!
//! The grid covers the bounding box with cell-centred voxels: the origin is the box's minimum
//! corner and the voxel size is `(max - min) / res` per axis. (Mitsuba 0.5 treated the values as
//! samples at the box's corners instead; a scene's `origin` and `voxel_size` can override the
//! placement either way.)
//!
//! ```
//! use cloudfit_volume::{DensityGrid, vol};
//! use glam::DVec3;
//!
//! let grid = DensityGrid::from_fn([2, 3, 4], |i, j, k| (i + j + k) as f32)?
//!     .with_transform(DVec3::new(-1.0, 0.0, 2.0), DVec3::new(0.5, 1.0, 0.25))?;
//! let path = std::env::temp_dir().join(format!("vol-doc-{}.vol", std::process::id()));
//! vol::write_vol(&path, &grid)?;
//! assert_eq!(vol::read_vol(&path)?, grid);
//! # std::fs::remove_file(&path)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::io::Write;
use std::path::Path;

use glam::DVec3;

use crate::io::{read_file, write_atomically};
use crate::{DensityGrid, VolumeError, checked_voxel_count};

/// Bytes before the data: magic and version (4), encoding, three resolutions and the channel count
/// (5 x 4), the bounding box (6 x 4).
const HEADER_LEN: usize = 48;

/// Byte offset of the bounding box.
const BBOX_OFFSET: usize = 24;

/// Reads a Mitsuba `.vol` file of one `float32` channel (see the module docs).
///
/// # Errors
/// [`VolumeError::Io`] when the file cannot be read; [`VolumeError::Format`] when it is not a
/// readable `.vol` volume (bad magic or version, an encoding other than `float32`, several
/// channels, non-positive resolutions, a degenerate or non-finite bounding box, truncated or
/// over-long data), with the byte offset; [`VolumeError::Content`] wrapping the grid's error for
/// impossible dimensions or a negative, NaN or infinite value.
pub fn read_vol(path: &Path) -> Result<DensityGrid, VolumeError> {
    parse_vol(&read_file(path)?, path)
}

/// Parses the bytes of a `.vol` file; `path` only names the file in errors.
///
/// The value count is checked against the bytes present before anything is allocated for it.
///
/// # Errors
/// As [`read_vol`], but never [`VolumeError::Io`].
pub fn parse_vol(bytes: &[u8], path: &Path) -> Result<DensityGrid, VolumeError> {
    let format_error = |message: String| VolumeError::Format {
        path: path.to_path_buf(),
        message,
    };
    if bytes.len() < 3 || &bytes[..3] != b"VOL" {
        return Err(format_error(
            "not a Mitsuba .vol file: it does not start with the bytes 'VOL' at byte 0".into(),
        ));
    }
    if bytes.len() < HEADER_LEN {
        return Err(format_error(format!(
            "the file ends inside the {HEADER_LEN}-byte header ({} bytes in all)",
            bytes.len()
        )));
    }
    let version = bytes[3];
    if version != 3 {
        return Err(format_error(format!(
            "unsupported .vol version {version} at byte 3 (readable: 3)"
        )));
    }
    let int_at = |offset: usize| {
        let mut raw = [0u8; 4];
        raw.copy_from_slice(&bytes[offset..offset + 4]);
        i32::from_le_bytes(raw)
    };
    let float_at = |offset: usize| {
        let mut raw = [0u8; 4];
        raw.copy_from_slice(&bytes[offset..offset + 4]);
        f32::from_le_bytes(raw)
    };
    let encoding = int_at(4);
    if encoding != 1 {
        return Err(format_error(format!(
            "unsupported .vol encoding {encoding} at byte 4 (readable: 1 = float32)"
        )));
    }
    let mut resolution = [0usize; 3];
    for (axis, name) in ["xres", "yres", "zres"].into_iter().enumerate() {
        let offset = 8 + 4 * axis;
        let value = int_at(offset);
        resolution[axis] = usize::try_from(value)
            .ok()
            .filter(|&n| n > 0)
            .ok_or_else(|| {
                format_error(format!("{name} {value} at byte {offset} must be positive"))
            })?;
    }
    let channels = int_at(20);
    if channels != 1 {
        return Err(format_error(format!(
            "{channels} channels at byte 20; only single-channel (density) volumes are readable"
        )));
    }
    let bbox: [f32; 6] = std::array::from_fn(|n| float_at(BBOX_OFFSET + 4 * n));
    let min = DVec3::new(bbox[0].into(), bbox[1].into(), bbox[2].into());
    let max = DVec3::new(bbox[3].into(), bbox[4].into(), bbox[5].into());
    if !(min.is_finite() && max.is_finite() && max.cmpgt(min).all()) {
        return Err(format_error(format!(
            "bounding box min {min}, max {max} at byte {BBOX_OFFSET} must be finite with max > \
             min on every axis"
        )));
    }
    let [nx, ny, nz] = resolution;
    let count = checked_voxel_count(resolution).map_err(|error| content_error(path, error))?;

    // Check the data's size against the file before allocating anything for it.
    let data = &bytes[HEADER_LEN..];
    let expected = count * 4;
    if data.len() != expected {
        let problem = if data.len() < expected {
            "the data is truncated"
        } else {
            "the file has bytes after the data"
        };
        return Err(format_error(format!(
            "{problem}: {nx}x{ny}x{nz} float32 values need {expected} bytes after the header \
             (from byte {HEADER_LEN}), the file has {}",
            data.len()
        )));
    }

    // The file runs x fastest; the grid runs z fastest.
    let mut values = vec![0.0f32; count];
    for (source, chunk) in data.chunks_exact(4).enumerate() {
        let x = source % nx;
        let y = (source / nx) % ny;
        let z = source / (nx * ny);
        let mut raw = [0u8; 4];
        raw.copy_from_slice(chunk);
        values[(x * ny + y) * nz + z] = f32::from_le_bytes(raw);
    }
    let voxel_size = (max - min) / DVec3::new(nx as f64, ny as f64, nz as f64);
    DensityGrid::new(resolution, values)
        .and_then(|grid| grid.with_transform(min, voxel_size))
        .map_err(|error| content_error(path, error))
}

/// Writes `grid` as a version 3 `.vol` file of one `float32` channel whose bounding box is the
/// grid's world bounds (in `f32`, so an origin or voxel size that `f32` cannot hold is rounded),
/// replacing `path` atomically (a temporary file beside it is renamed over it).
///
/// # Errors
/// [`VolumeError::Io`] naming the file when it cannot be written; [`VolumeError::Format`] when a
/// resolution exceeds `i32::MAX` (the format's limit).
pub fn write_vol(path: &Path, grid: &DensityGrid) -> Result<(), VolumeError> {
    let [nx, ny, nz] = grid.dims();
    let mut header = Vec::with_capacity(HEADER_LEN);
    header.extend_from_slice(b"VOL\x03");
    header.extend_from_slice(&1i32.to_le_bytes());
    for n in [nx, ny, nz] {
        let n = i32::try_from(n).map_err(|_| VolumeError::Format {
            path: path.to_path_buf(),
            message: format!(
                "resolution {nx}x{ny}x{nz} exceeds the .vol limit of {}",
                i32::MAX
            ),
        })?;
        header.extend_from_slice(&n.to_le_bytes());
    }
    header.extend_from_slice(&1i32.to_le_bytes());
    let bounds = grid.world_bounds();
    for value in bounds
        .min
        .to_array()
        .into_iter()
        .chain(bounds.max.to_array())
    {
        header.extend_from_slice(&(value as f32).to_le_bytes());
    }
    write_atomically(path, |writer| {
        writer.write_all(&header)?;
        for z in 0..nz {
            for y in 0..ny {
                for x in 0..nx {
                    writer.write_all(&grid.get(x, y, z).to_le_bytes())?;
                }
            }
        }
        Ok(())
    })
}

fn content_error(path: &Path, error: VolumeError) -> VolumeError {
    VolumeError::Content {
        path: path.to_path_buf(),
        source: Box::new(error),
    }
}
