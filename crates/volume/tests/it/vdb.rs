//! The OpenVDB reader against files written by OpenVDB itself (`testdata/vdb`, made by
//! `scripts/make-vdb-testdata.sh`; its README lists what each file holds and the statistics
//! OpenVDB reports for it, which the expectations below repeat).

use std::path::{Path, PathBuf};

use cloudfit_volume::vdb::{self, VdbGridInfo, VdbIndexBox};
use cloudfit_volume::{DensityGrid, VolumeError};
use glam::DVec3;
use proptest::prelude::*;

use crate::assert_mentions;

fn testdata(name: &str) -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../testdata/vdb")).join(name)
}

/// The density the generator gives voxel (x, y, z): k / 32 for k in 1..=17.
fn formula(x: i64, y: i64, z: i64) -> f32 {
    ((7 * x + 13 * y + 3 * z).rem_euclid(17) + 1) as f32 / 32.0
}

/// The blob's shape: 4 dx^2 + 9 dy^2 + 16 dz^2 <= 144 around `centre`.
fn in_blob(p: [i64; 3], centre: [i64; 3]) -> bool {
    let d = [0, 1, 2].map(|a| p[a] - centre[a]);
    4 * d[0] * d[0] + 9 * d[1] * d[1] + 16 * d[2] * d[2] <= 144
}

const BLOB_CENTRE: [i64; 3] = [-8, -6, -5];
const BLOB_MIN: [i64; 3] = [-14, -10, -8];
const BLOB_DIMS: [usize; 3] = [13, 9, 7];
const BLOB_ACTIVE: usize = 287;
const BLOB_SUM: f64 = 81.5;

/// What a read grid must look like: the index of its first voxel, its dimensions, the number
/// of non-zero voxels (all active values are positive), the sum, and the transform.
struct Expected {
    index_min: [i64; 3],
    dims: [usize; 3],
    nonzero: usize,
    sum: f64,
    scale: DVec3,
    translation: DVec3,
}

impl Expected {
    fn blob() -> Self {
        Self {
            index_min: BLOB_MIN,
            dims: BLOB_DIMS,
            nonzero: BLOB_ACTIVE,
            sum: BLOB_SUM,
            scale: DVec3::ONE,
            translation: DVec3::ZERO,
        }
    }
}

/// The value of the voxel at index coordinate `p` (0 outside the grid).
fn at(grid: &DensityGrid, index_min: [i64; 3], p: [i64; 3]) -> f32 {
    let local = [0, 1, 2].map(|a| p[a] - index_min[a]);
    let dims = grid.dims();
    if (0..3).any(|a| local[a] < 0 || local[a] >= dims[a] as i64) {
        return 0.0;
    }
    grid.get(local[0] as usize, local[1] as usize, local[2] as usize)
}

#[track_caller]
fn read(file: &str, grid: Option<&str>) -> DensityGrid {
    vdb::read_vdb(&testdata(file), grid).unwrap_or_else(|e| panic!("{file}: {e}"))
}

#[track_caller]
fn check(file: &str, grid_name: Option<&str>, expected: &Expected) -> DensityGrid {
    let grid = read(file, grid_name);
    assert_eq!(grid.dims(), expected.dims, "{file}: dims");
    assert!(
        (grid.voxel_size() - expected.scale).abs().max_element() < 1e-12,
        "{file}: voxel size {} != {}",
        grid.voxel_size(),
        expected.scale
    );
    let corner = DVec3::new(
        expected.index_min[0] as f64,
        expected.index_min[1] as f64,
        expected.index_min[2] as f64,
    ) - 0.5;
    let origin = corner * expected.scale + expected.translation;
    assert!(
        (grid.origin() - origin).abs().max_element() < 1e-12,
        "{file}: origin {} != {origin}",
        grid.origin()
    );
    let nonzero = grid.data().iter().filter(|&&v| v > 0.0).count();
    assert_eq!(nonzero, expected.nonzero, "{file}: non-zero voxels");
    let sum = grid.stats().sum;
    assert!(
        (sum - expected.sum).abs() <= 1e-5 * expected.sum,
        "{file}: sum {sum} != {}",
        expected.sum
    );
    grid
}

/// Every voxel of a grid holding just the blob (at `centre`) has the formula's value inside
/// the blob and 0 outside.
#[track_caller]
fn check_blob_values(file: &str, grid: &DensityGrid, index_min: [i64; 3], centre: [i64; 3]) {
    let [nx, ny, nz] = grid.dims();
    for i in 0..nx {
        for j in 0..ny {
            for k in 0..nz {
                let p = [
                    index_min[0] + i as i64,
                    index_min[1] + j as i64,
                    index_min[2] + k as i64,
                ];
                let expected = if in_blob(p, centre) {
                    formula(p[0], p[1], p[2])
                } else {
                    0.0
                };
                assert_eq!(grid.get(i, j, k), expected, "{file}: voxel at index {p:?}");
            }
        }
    }
}

#[test]
fn every_compression_value_type_and_writer_reads_the_blob_exactly() {
    for file in [
        "zip.vdb",
        "mask.vdb",
        "zip_mask.vdb",
        "blosc.vdb",
        "blosc_zip_mask.vdb",
        "double_blosc_mask.vdb",
        "double_zip.vdb",
        "half_zip_mask.vdb",
        "half_blosc.vdb",
        "half_double_blosc_mask.vdb",
        "none_222.vdb",
        "none_double_222.vdb",
        "none_half_222.vdb",
        "py_blosc.vdb",
        "py_half_blosc.vdb",
        "stream.vdb",
    ] {
        let grid = check(file, None, &Expected::blob());
        check_blob_values(file, &grid, BLOB_MIN, BLOB_CENTRE);
    }
}

#[test]
fn a_blob_across_root_children_keeps_its_place() {
    let expected = Expected {
        index_min: [-5, -5, 1],
        sum: 80.84375,
        ..Expected::blob()
    };
    let grid = check("straddle.vdb", None, &expected);
    check_blob_values("straddle.vdb", &grid, [-5, -5, 1], [1, -1, 4]);
}

#[test]
fn every_mask_compression_variant_keeps_only_the_active_values() {
    for file in [
        "mask_variants.vdb",
        "mask_variants_zip.vdb",
        "mask_variants_blosc.vdb",
        "mask_variants_half.vdb",
        "mask_variants_half_zip.vdb",
    ] {
        let expected = Expected {
            dims: [134, 18, 16],
            nonzero: 994,
            sum: 280.1875,
            ..Expected::blob()
        };
        let grid = check(file, None, &expected);
        // Inside each variant's leaf: the active pattern, and 0 where the file keeps inactive
        // values of +-background (0.25) or others.
        for v in 0..7i64 {
            for i in 0..8 {
                for j in 0..8 {
                    for k in 0..8 {
                        let p = [64 + 8 * v + i, j, k];
                        let want = if (i + j + k) % 5 == 0 {
                            formula(p[0], p[1], p[2])
                        } else {
                            0.0
                        };
                        assert_eq!(at(&grid, BLOB_MIN, p), want, "{file}: leaf {v} voxel {p:?}");
                    }
                }
            }
        }
        assert_eq!(at(&grid, BLOB_MIN, [-8, -6, -5]), formula(-8, -6, -5));
        assert_eq!(
            at(&grid, BLOB_MIN, [30, 5, 5]),
            0.0,
            "{file}: between the leaves"
        );
    }
}

#[test]
fn tiles_of_the_standard_tree_fill_their_regions() {
    for file in ["tiles.vdb", "tiles_zip.vdb"] {
        let expected = Expected {
            dims: [270, 138, 136],
            nonzero: 2_097_951,
            sum: 1_573_201.5,
            ..Expected::blob()
        };
        let grid = check(file, None, &expected);
        let value = |p| at(&grid, BLOB_MIN, p);
        // The level-1 tile: 8^3 at (16, 0, 0).
        assert_eq!(value([16, 0, 0]), 0.5);
        assert_eq!(value([23, 7, 7]), 0.5);
        assert_eq!(value([24, 0, 0]), 0.0);
        assert_eq!(value([15, 0, 0]), 0.0);
        // The level-2 tile: 128^3 at (128, 0, 0); the inactive one beyond it is not read.
        assert_eq!(value([128, 0, 0]), 0.75);
        assert_eq!(value([255, 127, 127]), 0.75);
        assert_eq!(value([200, 64, 100]), 0.75);
        assert_eq!(value([127, 64, 64]), 0.0);
        assert_eq!(value([-8, -6, -5]), formula(-8, -6, -5));
    }
}

#[test]
fn tiles_at_every_level_including_the_root_fill_their_regions() {
    for file in [
        "tiles_222.vdb",
        "tiles_none_222.vdb",
        "tiles_half_zip_222.vdb",
    ] {
        let expected = Expected {
            dims: [142, 74, 72],
            nonzero: 266_591,
            sum: 67_705.5,
            ..Expected::blob()
        };
        let grid = check(file, None, &expected);
        let value = |p| at(&grid, BLOB_MIN, p);
        // Root tile: 64^3 at (64, 0, 0).
        assert_eq!(value([64, 0, 0]), 0.25);
        assert_eq!(value([127, 63, 63]), 0.25);
        // Level-2 tile: 16^3 at (16, 16, 16); level-1 tile: 4^3 at (8, 8, 8).
        assert_eq!(value([16, 16, 16]), 0.5);
        assert_eq!(value([31, 31, 31]), 0.5);
        assert_eq!(value([32, 16, 16]), 0.0);
        assert_eq!(value([8, 8, 8]), 0.625);
        assert_eq!(value([11, 11, 11]), 0.625);
        assert_eq!(value([12, 8, 8]), 0.0);
        assert_eq!(value([-8, -6, -5]), formula(-8, -6, -5));
    }
}

#[test]
fn grids_are_chosen_by_name_by_density_or_as_the_only_scalar() {
    // multi.vdb: temperature, velocity, density, heat.
    let grid = check("multi.vdb", None, &Expected::blob());
    check_blob_values("multi.vdb", &grid, BLOB_MIN, BLOB_CENTRE);
    let temperature = check(
        "multi.vdb",
        Some("temperature"),
        &Expected {
            index_min: [-32, -8, -8],
            dims: [24, 8, 8],
            nonzero: 576,
            sum: 273.25,
            ..Expected::blob()
        },
    );
    let value = |p| at(&temperature, [-32, -8, -8], p);
    assert_eq!(value([-32, -8, -8]), 0.5, "the level-1 tile");
    assert_eq!(value([-25, -1, -1]), 0.5);
    assert_eq!(value([-12, -4, -4]), formula(-12, -4, -4), "the cube");
    assert_eq!(value([-9, -1, -1]), formula(-9, -1, -1));
    assert_eq!(value([-20, -4, -4]), 0.0);
    let cube = Expected {
        index_min: [-4, -4, -4],
        dims: [4, 4, 4],
        nonzero: 64,
        sum: 18.75,
        ..Expected::blob()
    };
    let heat = check(
        "multi.vdb",
        Some("heat"),
        &Expected {
            scale: DVec3::splat(2.0),
            ..cube
        },
    );
    assert_eq!(heat.get(3, 2, 1), formula(-1, -2, -3));
    check("two_scalars.vdb", Some("fuel"), &cube);
    check("two_scalars.vdb", Some("smoke"), &Expected::blob());
    check("one_scalar.vdb", None, &Expected::blob());
}

#[test]
fn instanced_grids_read_their_parents_tree() {
    check("instance.vdb", None, &Expected::blob());
    check("instance.vdb", Some("density_instance"), &Expected::blob());
}

#[test]
fn transforms_place_and_size_the_voxels() {
    let with = |scale: DVec3, translation: DVec3| Expected {
        scale,
        translation,
        ..Expected::blob()
    };
    let axes = DVec3::new(0.5, 0.25, 2.0);
    let shift = DVec3::new(10.0, -5.0, 3.0);
    check("scale_translate.vdb", None, &with(axes, shift));
    check("scale.vdb", None, &with(axes, DVec3::ZERO));
    check(
        "uniform_scale_translate.vdb",
        None,
        &with(DVec3::splat(0.1), DVec3::new(1.0, 2.0, 3.0)),
    );
    check("translation.vdb", None, &with(DVec3::ONE, shift));
    check(
        "blosc_mask.vdb",
        None,
        &with(DVec3::splat(0.5), DVec3::ZERO),
    );
    // A voxel centre lands where OpenVDB's index-to-world map puts the index coordinate.
    let grid = read("scale_translate.vdb", None);
    let centre = grid.voxel_centre(0, 0, 0);
    let index = DVec3::new(-14.0, -10.0, -8.0);
    assert!((centre - (index * axes + shift)).abs().max_element() < 1e-12);
}

#[track_caller]
fn read_error(file: &str, grid: Option<&str>) -> VolumeError {
    match vdb::read_vdb(&testdata(file), grid) {
        Ok(_) => panic!("{file} should not read"),
        Err(e) => e,
    }
}

#[test]
fn unreadable_grids_are_clear_errors() {
    let e = read_error("rotated.vdb", None);
    assert_mentions(&e, &["rotated.vdb", "AffineMap", "rotates", "at byte"]);
    let e = read_error("root_tile.vdb", None);
    assert_mentions(&e, &["root_tile.vdb", "more than 2147483648 voxels"]);
    let e = read_error("empty.vdb", None);
    assert_mentions(&e, &["empty.vdb", "no active voxels"]);
    let e = read_error("level_set.vdb", None);
    assert!(
        matches!(&e, VolumeError::Content { source, .. }
        if matches!(**source, VolumeError::BadDensity { .. })),
        "{e:?}"
    );
    assert_mentions(&e, &["level_set.vdb", "must be finite and >= 0"]);
}

#[test]
fn grid_choices_that_fail_say_what_the_file_holds() {
    let e = read_error("vector_only.vdb", None);
    assert_mentions(&e, &["vector_only.vdb", "no scalar", "velocity (vec3s)"]);
    let e = read_error("two_scalars.vdb", None);
    assert_mentions(&e, &["2 scalar grids (smoke, fuel)", "volume.grid"]);
    let e = read_error("multi.vdb", Some("velocity"));
    assert_mentions(
        &e,
        &[
            "\"velocity\" holds vec3s values",
            "temperature, density, heat",
        ],
    );
    let e = read_error("multi.vdb", Some("smoke"));
    assert_mentions(
        &e,
        &[
            "no grid named \"smoke\"",
            "velocity (vec3s)",
            "heat (double)",
        ],
    );
}

#[test]
fn files_that_are_not_vdb_are_errors_naming_the_file() {
    let e = read_error("README.md", None);
    assert_mentions(&e, &["README.md", "not a VDB file"]);
    let e = read_error("no_such_file.vdb", None);
    assert!(matches!(e, VolumeError::Io { .. }), "{e:?}");
    let e = vdb::parse_vdb(&[], None, Path::new("empty.bin")).unwrap_err();
    assert_mentions(&e, &["empty.bin", "not a VDB file", "at byte 0"]);
    // A header with a future-proof version but nothing after it.
    let mut header = 0x5644_4220i64.to_le_bytes().to_vec();
    header.extend_from_slice(&221u32.to_le_bytes());
    let e = vdb::parse_vdb(&header, None, Path::new("old.vdb")).unwrap_err();
    assert_mentions(
        &e,
        &["old.vdb", "version 221 is not supported", "at byte 8"],
    );
}

#[track_caller]
fn info<'a>(infos: &'a [VdbGridInfo], name: &str) -> &'a VdbGridInfo {
    infos
        .iter()
        .find(|i| i.name == name)
        .unwrap_or_else(|| panic!("no grid {name} in {infos:?}"))
}

fn bbox(min: [i32; 3], max_inclusive: [i32; 3]) -> Option<VdbIndexBox> {
    Some(VdbIndexBox { min, max_inclusive })
}

#[test]
fn listing_reports_every_grid() {
    let infos = vdb::list_grids(&testdata("multi.vdb")).unwrap();
    let names: Vec<&str> = infos.iter().map(|i| i.name.as_str()).collect();
    assert_eq!(names, ["temperature", "velocity", "density", "heat"]);
    let velocity = info(&infos, "velocity");
    assert_eq!(velocity.value_type, "vec3s");
    assert_eq!(velocity.tree_type, "Tree_vec3s_5_4_3");
    assert!(!velocity.scalar);
    assert_eq!(velocity.active_voxels, Some(2));
    assert_eq!(velocity.active_bbox, bbox([-9, -20, -3], [-1, -2, -3]));
    let density = info(&infos, "density");
    assert_eq!(density.class, "fog volume");
    assert_eq!(density.compression, "blosc + active values");
    assert!(density.scalar && !density.half_float);
    assert_eq!(density.active_voxels, Some(287));
    assert_eq!(density.active_bbox, bbox([-14, -10, -8], [-2, -2, -2]));
    assert_eq!(density.active_bbox.unwrap().dims(), [13, 9, 7]);
    assert_eq!(density.voxel_size, Some(DVec3::ONE));
    assert_eq!(density.map_type, "UniformScaleMap");
    let heat = info(&infos, "heat");
    assert_eq!(heat.value_type, "double");
    assert_eq!(heat.voxel_size, Some(DVec3::splat(2.0)));
    assert_eq!(info(&infos, "temperature").active_voxels, Some(576));

    let root = vdb::list_grids(&testdata("root_tile.vdb")).unwrap();
    assert_eq!(root[0].active_voxels, Some(68_719_477_023));
    assert_eq!(
        root[0].active_bbox,
        bbox([-14, -10, -8], [8191, 4095, 4095])
    );

    let stream = vdb::list_grids(&testdata("stream.vdb")).unwrap();
    assert_eq!(stream.len(), 2);
    assert!(info(&stream, "density").half_float);

    let instance = vdb::list_grids(&testdata("instance.vdb")).unwrap();
    let copy = info(&instance, "density_instance");
    assert_eq!(copy.instance_of.as_deref(), Some("density"));
    assert_eq!(copy.active_voxels, Some(287));

    let rotated = vdb::list_grids(&testdata("rotated.vdb")).unwrap();
    assert_eq!(rotated[0].map_type, "AffineMap");
    assert!(
        (rotated[0].voxel_size.unwrap() - DVec3::ONE)
            .abs()
            .max_element()
            < 1e-12
    );

    let scaled = vdb::list_grids(&testdata("scale_translate.vdb")).unwrap();
    assert_eq!(scaled[0].map_type, "ScaleTranslateMap");
    assert_eq!(scaled[0].voxel_size, Some(DVec3::new(0.5, 0.25, 2.0)));

    assert_eq!(
        vdb::list_grids(&testdata("level_set.vdb")).unwrap()[0].class,
        "level set"
    );
    assert_eq!(
        vdb::list_grids(&testdata("zip.vdb")).unwrap()[0].compression,
        "zip"
    );
    assert_eq!(
        vdb::list_grids(&testdata("none_222.vdb")).unwrap()[0].compression,
        "none"
    );
    let empty = vdb::list_grids(&testdata("empty.vdb")).unwrap();
    assert_eq!(
        (empty[0].active_voxels, empty[0].active_bbox),
        (Some(0), None)
    );
}

#[test]
fn the_disney_cloud() {
    let path = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/data/volumes/wdas_cloud_sixteenth.vdb"
    ));
    if !path.exists() {
        eprintln!("skipping: {} is absent", path.display());
        return;
    }
    let grid = vdb::read_vdb(path, None).unwrap();
    assert_eq!(grid.dims(), [126, 86, 154]);
    // vdb_print shows "3.33"; the map holds 10/3 rounded to a float.
    let h = f64::from(10.0f32 / 3.0);
    assert_eq!(grid.voxel_size(), DVec3::splat(h));
    let corner = (DVec3::new(-66.0, -21.0, -90.0) - 0.5) * h;
    assert!((grid.origin() - corner).abs().max_element() < 1e-9);
    let stats = grid.stats();
    assert!(stats.min >= 0.0 && stats.max <= 1.0, "{stats:?}");
    assert_eq!(stats.max, 1.0);
    // OpenVDB's own sum over the active values (testdata/vdb's generator, `stats` mode).
    assert!(
        (stats.sum - 188_542.104).abs() < 1e-5 * 188_542.104,
        "{stats:?}"
    );
    let infos = vdb::list_grids(path).unwrap();
    assert_eq!(infos[0].active_voxels, Some(415_642));
    assert_eq!(infos[0].active_bbox, bbox([-66, -21, -90], [59, 64, 63]));
    assert_eq!(infos[0].compression, "active values");
}

/// Every valid test file, read once.
fn valid_files() -> &'static [(String, Vec<u8>)] {
    static FILES: std::sync::OnceLock<Vec<(String, Vec<u8>)>> = std::sync::OnceLock::new();
    FILES.get_or_init(|| {
        let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(testdata(""))
            .expect("list testdata/vdb")
            .filter_map(|entry| {
                let path = entry.ok()?.path();
                let name = path.file_name()?.to_str()?.to_owned();
                name.ends_with(".vdb")
                    .then(|| (name, std::fs::read(&path).expect("read a test file")))
            })
            .collect();
        files.sort();
        files
    })
}

/// Parsing damaged bytes may fail, but must return (not panic, hang or abort).
fn parse_damaged(name: &str, bytes: &[u8]) {
    let path = Path::new(name);
    let _ = vdb::parse_vdb(bytes, None, path);
    if let Err(e) = vdb::parse_grid_list(bytes, path) {
        assert!(e.to_string().contains(name), "{e}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 160, ..ProptestConfig::default() })]

    #[test]
    fn truncated_files_never_panic(file in any::<prop::sample::Index>(), cut in any::<prop::sample::Index>()) {
        let (name, bytes) = file.get(valid_files());
        let cut = cut.index(bytes.len());
        parse_damaged(name, &bytes[..cut]);
        if let Err(e) = vdb::parse_vdb(&bytes[..cut], None, Path::new(name)) {
            prop_assert!(e.to_string().contains(name.as_str()));
        }
    }

    #[test]
    fn flipped_bits_never_panic(
        file in any::<prop::sample::Index>(),
        flips in prop::collection::vec((any::<prop::sample::Index>(), 0u8..8), 1..4),
    ) {
        let (name, bytes) = file.get(valid_files());
        let mut damaged = bytes.clone();
        for (at, bit) in &flips {
            damaged[at.index(bytes.len())] ^= 1 << bit;
        }
        parse_damaged(name, &damaged);
    }
}

/// Regression (found by `fuzz_vdb`): a few damaged bytes marked whole tiles active and the reader
/// densified 1.2 billion empty voxels (4.6 GB). Such grids are now refused before allocating.
#[test]
fn hostile_active_boxes_are_refused_before_allocating() {
    for name in ["vdb_large_active_box.vdb", "vdb_larger_active_box.vdb"] {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../fuzz/regressions")
            .join(name);
        let bytes = std::fs::read(&path).unwrap();
        let error = cloudfit_volume::vdb::parse_vdb(&bytes, None, &path).unwrap_err();
        let message = error.to_string();
        assert!(message.contains("exceeds the limit"), "{message}");
        assert!(message.contains(name), "{message}");
    }
}
