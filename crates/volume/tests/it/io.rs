//! Choosing the format by extension.

use std::path::Path;

use cloudfit_volume::{DensityGrid, VolumeError, read_volume, write_volume};
use glam::DVec3;

use crate::{TempDir, assert_mentions};

fn grid() -> DensityGrid {
    DensityGrid::from_fn([3, 2, 4], |i, j, k| (i + 2 * j + 3 * k) as f32 * 0.125).unwrap()
}

#[test]
fn npy_and_vol_round_trip_whatever_the_extensions_case() {
    let dir = TempDir::new("io-case");
    for name in ["a.npy", "b.NPY", "c.Npy", "d.vol", "e.VOL"] {
        let path = dir.join(name);
        write_volume(&path, &grid()).unwrap();
        assert_eq!(read_volume(&path, None).unwrap(), grid(), "{name}");
        // Other formats ignore a grid name.
        assert_eq!(
            read_volume(&path, Some("density")).unwrap(),
            grid(),
            "{name}"
        );
    }
}

#[test]
fn the_extension_not_the_content_picks_the_format() {
    let dir = TempDir::new("io-content");
    let vol = dir.join("cloud.vol");
    let placed = grid()
        .with_transform(DVec3::new(1.0, 2.0, 3.0), DVec3::splat(2.0))
        .unwrap();
    write_volume(&vol, &placed).unwrap();
    assert_eq!(read_volume(&vol, None).unwrap(), placed);
    let disguised = dir.join("cloud.npy");
    std::fs::copy(&vol, &disguised).unwrap();
    let error = read_volume(&disguised, None).unwrap_err();
    assert_mentions(&error, &["cloud.npy", "magic"]);
}

#[test]
fn unknown_or_missing_extensions_name_the_supported_ones() {
    let error = read_volume(Path::new("clouds/cloud.raw"), None).unwrap_err();
    assert!(matches!(error, VolumeError::Format { .. }), "{error:?}");
    assert_mentions(&error, &["clouds/cloud.raw", "'.raw'", ".npy, .vol, .vdb"]);
    let error = read_volume(Path::new("clouds/cloud"), None).unwrap_err();
    assert_mentions(
        &error,
        &["clouds/cloud", "no extension", ".npy, .vol, .vdb"],
    );
    let error = write_volume(Path::new("clouds/cloud.txt"), &grid()).unwrap_err();
    assert_mentions(&error, &["clouds/cloud.txt", "'.txt'", ".npy, .vol, .vdb"]);
}

#[test]
fn vdb_paths_go_to_the_vdb_reader() {
    // The VDB reader's own error (it could not open the file), not an unknown extension.
    let path = Path::new("/nonexistent/cloudfit/cloud.VDB");
    let error = read_volume(path, Some("density")).unwrap_err();
    assert!(matches!(error, VolumeError::Io { .. }), "{error:?}");
    assert_mentions(&error, &["/nonexistent/cloudfit/cloud.VDB"]);

    let shared = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared"));
    let file = shared.join("data/volumes/wdas_cloud_sixteenth.vdb");
    if !shared.exists() {
        eprintln!(
            "note: {} is absent; skipping the shared OpenVDB file",
            shared.display()
        );
        return;
    }
    let grid = read_volume(&file, None).unwrap();
    assert_eq!(grid, cloudfit_volume::vdb::read_vdb(&file, None).unwrap());
    assert!(grid.stats().max > 0.0);
}

#[test]
fn a_failed_write_leaves_neither_the_file_nor_a_temporary() {
    let dir = TempDir::new("io-fail");
    // A folder where the file should go: the rename over it fails.
    let path = dir.join("cloud.npy");
    std::fs::create_dir(&path).unwrap();
    std::fs::write(path.join("keep"), b"x").unwrap();
    let error = write_volume(&path, &grid()).unwrap_err();
    assert!(matches!(error, VolumeError::Io { .. }), "{error:?}");
    assert_mentions(&error, &["cloud.npy"]);
    assert_eq!(dir.entries(), vec!["cloud.npy".to_string()]);
    assert!(dir.path().join("cloud.npy/keep").exists());
}
