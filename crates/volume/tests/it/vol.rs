//! Mitsuba `.vol` reading and writing; every test file is built by hand here.

use std::path::Path;

use cloudfit_volume::vol::{parse_vol, read_vol, write_vol};
use cloudfit_volume::{DensityGrid, VolumeError};
use glam::DVec3;
use proptest::prelude::*;

use crate::{TempDir, assert_mentions};

const PATH: &str = "clouds/hand-made.vol";

/// The header fields of a hand-made file.
struct Header {
    version: u8,
    encoding: i32,
    resolution: [i32; 3],
    channels: i32,
    bbox: [f32; 6],
}

impl Default for Header {
    fn default() -> Self {
        Self {
            version: 3,
            encoding: 1,
            resolution: [2, 3, 4],
            channels: 1,
            bbox: [-1.0, 0.0, 2.0, 0.0, 3.0, 3.0],
        }
    }
}

fn vol_file(header: &Header, values: &[f32]) -> Vec<u8> {
    let mut bytes = b"VOL".to_vec();
    bytes.push(header.version);
    bytes.extend_from_slice(&header.encoding.to_le_bytes());
    for n in header.resolution {
        bytes.extend_from_slice(&n.to_le_bytes());
    }
    bytes.extend_from_slice(&header.channels.to_le_bytes());
    for v in header.bbox {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    for v in values {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    bytes
}

fn parse(bytes: &[u8]) -> Result<DensityGrid, VolumeError> {
    parse_vol(bytes, Path::new(PATH))
}

/// The value the hand-made files store for voxel (x, y, z).
fn value(x: usize, y: usize, z: usize) -> f32 {
    (100 * x + 10 * y + z) as f32
}

/// The values of a 2 x 3 x 4 grid in the file's order, x fastest.
fn file_order_values() -> Vec<f32> {
    let mut values = Vec::new();
    for z in 0..4 {
        for y in 0..3 {
            for x in 0..2 {
                values.push(value(x, y, z));
            }
        }
    }
    values
}

#[test]
fn the_file_order_becomes_the_grid_order_and_the_bbox_its_placement() {
    let grid = parse(&vol_file(&Header::default(), &file_order_values())).unwrap();
    assert_eq!(grid.dims(), [2, 3, 4]);
    for x in 0..2 {
        for y in 0..3 {
            for z in 0..4 {
                assert_eq!(grid.get(x, y, z), value(x, y, z), "voxel ({x}, {y}, {z})");
            }
        }
    }
    assert_eq!(grid.origin(), DVec3::new(-1.0, 0.0, 2.0));
    assert_eq!(grid.voxel_size(), DVec3::new(0.5, 1.0, 0.25));
    assert_eq!(grid.world_bounds().max, DVec3::new(0.0, 3.0, 3.0));
}

#[test]
fn write_vol_writes_the_layout_and_reads_back() {
    let dir = TempDir::new("vol-write");
    let path = dir.join("cloud.vol");
    let grid = DensityGrid::from_fn([2, 3, 4], value)
        .unwrap()
        .with_transform(DVec3::new(-1.0, 0.0, 2.0), DVec3::new(0.5, 1.0, 0.25))
        .unwrap();
    write_vol(&path, &grid).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(bytes, vol_file(&Header::default(), &file_order_values()));
    assert_eq!(read_vol(&path).unwrap(), grid);
    assert_eq!(
        dir.entries(),
        vec!["cloud.vol".to_string()],
        "no temporary file left"
    );
}

#[test]
fn a_unit_grid_round_trips_through_write_and_read() {
    let dir = TempDir::new("vol-unit");
    let path = dir.join("unit.vol");
    let grid = DensityGrid::from_fn([5, 1, 3], |i, j, k| (i * 3 + j + k) as f32 / 7.0).unwrap();
    write_vol(&path, &grid).unwrap();
    assert_eq!(read_vol(&path).unwrap(), grid);
}

#[test]
fn read_vol_of_a_missing_file_is_an_io_error_naming_it() {
    let error = read_vol(Path::new("/nonexistent/cloudfit/cloud.vol")).unwrap_err();
    assert!(matches!(error, VolumeError::Io { .. }), "{error:?}");
    assert_mentions(&error, &["/nonexistent/cloudfit/cloud.vol"]);
}

#[track_caller]
fn check_error(header: &Header, values: &[f32], needles: &[&str]) -> VolumeError {
    let error = parse(&vol_file(header, values)).unwrap_err();
    assert_mentions(&error, &[&[PATH][..], needles].concat());
    error
}

#[test]
fn bad_headers_are_refused_with_their_offset() {
    let values = file_order_values();
    let error = parse(b"VOX\x03").unwrap_err();
    assert_mentions(&error, &[PATH, "'VOL' at byte 0"]);
    let error = parse(b"VOL\x03\x01\x00").unwrap_err();
    assert_mentions(&error, &[PATH, "inside the 48-byte header", "6 bytes"]);
    check_error(
        &Header {
            version: 2,
            ..Header::default()
        },
        &values,
        &["version 2 at byte 3"],
    );
    check_error(
        &Header {
            encoding: 2,
            ..Header::default()
        },
        &values,
        &["encoding 2 at byte 4", "1 = float32"],
    );
    check_error(
        &Header {
            encoding: 3,
            ..Header::default()
        },
        &values,
        &["encoding 3"],
    );
    check_error(
        &Header {
            channels: 3,
            ..Header::default()
        },
        &values,
        &["3 channels at byte 20"],
    );
    check_error(
        &Header {
            resolution: [2, -3, 4],
            ..Header::default()
        },
        &values,
        &["yres -3 at byte 12"],
    );
    check_error(
        &Header {
            resolution: [2, 3, 0],
            ..Header::default()
        },
        &[],
        &["zres 0 at byte 16"],
    );
}

#[test]
fn degenerate_or_non_finite_bounding_boxes_are_refused() {
    let values = file_order_values();
    let bbox = |bbox: [f32; 6]| Header {
        bbox,
        ..Header::default()
    };
    for bad in [
        [0.0, 0.0, 0.0, 1.0, 0.0, 1.0],
        [0.0, 0.0, 0.0, 1.0, 1.0, -1.0],
        [f32::NAN, 0.0, 0.0, 1.0, 1.0, 1.0],
        [0.0, 0.0, 0.0, 1.0, f32::INFINITY, 1.0],
    ] {
        let error = check_error(&bbox(bad), &values, &["bounding box", "at byte 24"]);
        assert!(matches!(error, VolumeError::Format { .. }), "{error:?}");
    }
}

#[test]
fn truncated_and_overlong_data_are_refused_with_sizes() {
    let mut values = file_order_values();
    values.pop();
    check_error(
        &Header::default(),
        &values,
        &[
            "truncated",
            "2x3x4",
            "need 96 bytes",
            "from byte 48",
            "has 92",
        ],
    );
    values.extend([1.0, 2.0]);
    check_error(
        &Header::default(),
        &values,
        &["bytes after the data", "has 100"],
    );
}

#[test]
fn hostile_huge_resolutions_are_refused_without_allocating() {
    let huge = Header {
        resolution: [i32::MAX, i32::MAX, i32::MAX],
        ..Header::default()
    };
    let error = check_error(&huge, &[1.0; 4], &["exceed the limit"]);
    assert!(matches!(error, VolumeError::Content { .. }), "{error:?}");
    let limit = Header {
        resolution: [2048, 1024, 1024],
        ..Header::default()
    };
    check_error(&limit, &[1.0; 4], &["truncated", "need 8589934592 bytes"]);
}

#[test]
fn bad_densities_are_refused_naming_the_voxel() {
    let mut values = file_order_values();
    values[(3 * 3 + 2) * 2 + 1] = f32::NAN; // x = 1, y = 2, z = 3
    let error = check_error(&Header::default(), &values, &["voxel (1, 2, 3)", "NaN"]);
    assert!(matches!(error, VolumeError::Content { .. }), "{error:?}");
    values[0] = -1.0;
    check_error(&Header::default(), &values, &["voxel (0, 0, 0)", "-1"]);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    /// Whatever the damage, the parser answers with a grid or an error, never a panic.
    #[test]
    fn parse_vol_never_panics_on_damaged_files(
        flips in prop::collection::vec((any::<prop::sample::Index>(), 0u8..8), 0..8),
        overwrite in prop::option::of((any::<prop::sample::Index>(), prop::collection::vec(any::<u8>(), 1..12))),
        truncate in prop::option::of(any::<prop::sample::Index>()),
    ) {
        let mut bytes = vol_file(&Header::default(), &file_order_values());
        for (index, bit) in flips {
            let n = index.index(bytes.len().min(56));
            bytes[n] ^= 1 << bit;
        }
        if let Some((index, patch)) = overwrite {
            let start = index.index(bytes.len());
            for (offset, byte) in patch.into_iter().enumerate() {
                if let Some(slot) = bytes.get_mut(start + offset) {
                    *slot = byte;
                }
            }
        }
        if let Some(index) = truncate {
            bytes.truncate(index.index(bytes.len() + 1));
        }
        if let Ok(grid) = parse(&bytes) {
            prop_assert_eq!(grid.data().len(), grid.dims().iter().product::<usize>());
        }
    }
}
