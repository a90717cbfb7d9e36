//! The OpenVDB writer: read back by this crate's reader and by OpenVDB itself, to the bit.

use std::path::Path;
use std::process::Command;

use cloudfit_volume::{DensityGrid, read_volume, vdb, write_volume};
use glam::DVec3;

use crate::TempDir;

/// A grid with an empty border, values of every magnitude, and non-zero voxels that cross leaf
/// (8), level-1 (128) and root-child boundaries of the standard tree.
fn awkward_grid() -> DensityGrid {
    DensityGrid::from_fn([140, 11, 19], |i, j, k| {
        let inside = (2..138).contains(&i) && (1..10).contains(&j) && (3..17).contains(&k);
        let hole = (i + j + k) % 7 == 0;
        if !inside || hole {
            return 0.0;
        }
        match (i * 31 + j * 7 + k) % 5 {
            0 => 1e-30,
            1 => f32::MIN_POSITIVE / 4.0, // subnormal
            2 => 3.0e8,
            _ => (i as f32 * 0.37 + j as f32 * 1.1).sin().abs() + 0.001 * k as f32,
        }
    })
    .unwrap()
    .with_transform(DVec3::new(-12.25, 3.5, 1e3), DVec3::new(0.5, 0.75, 2.0))
    .unwrap()
}

/// `original`'s non-zero box, as a reader that densifies the active voxels returns it.
fn assert_same_nonempty_part(original: &DensityGrid, read: &DensityGrid) {
    let voxels = original.nonempty_voxels().unwrap();
    assert_eq!(read.dims(), voxels.dims());
    assert_eq!(read.voxel_size(), original.voxel_size());
    let min = voxels.min.map(|m| m as f64);
    let expected_origin = original.origin() + original.voxel_size() * DVec3::from_array(min);
    let off = (read.origin() - expected_origin).abs().max_element();
    assert!(
        off <= 1e-12 * expected_origin.abs().max_element().max(1.0),
        "origin {} against {expected_origin}",
        read.origin()
    );
    let [nx, ny, nz] = read.dims();
    for i in 0..nx {
        for j in 0..ny {
            for k in 0..nz {
                let want = original.get(i + voxels.min[0], j + voxels.min[1], k + voxels.min[2]);
                let got = read.get(i, j, k);
                assert_eq!(got.to_bits(), want.to_bits(), "voxel ({i}, {j}, {k})");
            }
        }
    }
}

#[test]
fn the_own_reader_reads_back_every_value_to_the_bit() {
    let dir = TempDir::new("vdb-write");
    let grid = awkward_grid();
    let path = dir.join("cloud.vdb");
    vdb::write_vdb(&path, &grid, "density").unwrap();
    assert_same_nonempty_part(&grid, &vdb::read_vdb(&path, None).unwrap());
    // By extension too, and under another name.
    let by_extension = dir.join("CLOUD.VDB");
    write_volume(&by_extension, &grid).unwrap();
    assert_same_nonempty_part(&grid, &read_volume(&by_extension, Some("density")).unwrap());
    let named = dir.join("named.vdb");
    vdb::write_vdb(&named, &grid, "smoke").unwrap();
    assert_same_nonempty_part(&grid, &vdb::read_vdb(&named, None).unwrap());
    assert!(dir.entries().iter().all(|name| !name.contains(".tmp")));
}

#[test]
fn the_listing_names_a_zipped_fog_volume_and_its_active_box() {
    let dir = TempDir::new("vdb-list");
    let grid = awkward_grid();
    let path = dir.join("cloud.vdb");
    vdb::write_vdb(&path, &grid, "density").unwrap();
    let grids = vdb::list_grids(&path).unwrap();
    assert_eq!(grids.len(), 1);
    let info = &grids[0];
    assert_eq!(info.name, "density");
    assert_eq!(info.value_type, "float");
    assert_eq!(info.tree_type, "Tree_float_5_4_3");
    assert_eq!(info.class, "fog volume");
    assert_eq!(info.compression, "zip + active values");
    assert!(!info.half_float);
    assert_eq!(info.map_type, "ScaleTranslateMap");
    let non_zero = grid.data().iter().filter(|&&v| v != 0.0).count() as u64;
    assert_eq!(info.active_voxels, Some(non_zero));
    let voxels = grid.nonempty_voxels().unwrap();
    let bbox = info.active_bbox.unwrap();
    assert_eq!(bbox.min, voxels.min.map(|m| m as i32));
    assert_eq!(bbox.max_inclusive, voxels.max_inclusive.map(|m| m as i32));
}

#[test]
fn a_uniform_voxel_size_writes_a_uniform_map_and_an_empty_grid_writes_a_valid_file() {
    let dir = TempDir::new("vdb-uniform");
    let grid = DensityGrid::from_fn([3, 2, 4], |i, j, k| (i + 2 * j + 3 * k) as f32 * 0.125)
        .unwrap()
        .with_transform(DVec3::new(1.0, 2.0, 3.0), DVec3::splat(0.25))
        .unwrap();
    let path = dir.join("small.vdb");
    vdb::write_vdb(&path, &grid, "density").unwrap();
    assert_eq!(
        vdb::list_grids(&path).unwrap()[0].map_type,
        "UniformScaleTranslateMap"
    );
    assert_same_nonempty_part(&grid, &vdb::read_vdb(&path, None).unwrap());

    let empty = DensityGrid::new([2, 2, 2], vec![0.0; 8]).unwrap();
    let path = dir.join("empty.vdb");
    vdb::write_vdb(&path, &empty, "density").unwrap();
    assert_eq!(vdb::list_grids(&path).unwrap()[0].active_voxels, Some(0));
    let error = vdb::read_vdb(&path, None).unwrap_err().to_string();
    assert!(error.contains("no active voxels"), "{error}");
    assert!(vdb::encode_vdb(&empty, "").is_err());
}

/// Reads a `.vdb` file with Debian's OpenVDB Python module and prints its class, name, active
/// voxel count, the world position of index (0, 0, 0) and of (1, 1, 1), then one line per
/// active value: `i j k hex(f32 bits)`.
const PYOPENVDB_DUMP: &str = r#"
import struct, sys
import pyopenvdb as vdb
grid = vdb.read(sys.argv[1], "density")
print(grid.gridClass, grid.name, grid.activeVoxelCount())
for corner in ((0, 0, 0), (1, 1, 1)):
    print(" ".join(repr(c) for c in grid.transform.indexToWorld(corner)))
for item in grid.citerOnValues():
    if item.count != 1:
        raise SystemExit("an active tile: %r" % (item,))
    i, j, k = item.min
    print(i, j, k, struct.pack("<f", item.value).hex())
"#;

/// Debian's `/usr/bin/python3` with `pyopenvdb`, or `None` (said loudly) where either is absent.
fn pyopenvdb_python() -> Option<&'static str> {
    let python = "/usr/bin/python3";
    let found = Path::new(python).is_file()
        && Command::new(python)
            .args(["-c", "import pyopenvdb"])
            .output()
            .is_ok_and(|out| out.status.success());
    if !found {
        eprintln!(
            "SKIPPED: OpenVDB's Python module is absent (apt-get install -y python3-openvdb gives \
             pyopenvdb for /usr/bin/python3); the OpenVDB round trip of the writer was not run"
        );
    }
    found.then_some(python)
}

#[test]
fn openvdb_itself_reads_back_every_value_to_the_bit() {
    let Some(python) = pyopenvdb_python() else {
        return;
    };
    let dir = TempDir::new("vdb-openvdb");
    let grid = awkward_grid();
    let path = dir.join("cloud.vdb");
    vdb::write_vdb(&path, &grid, "density").unwrap();
    let out = Command::new(python)
        .args(["-c", PYOPENVDB_DUMP])
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "pyopenvdb failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let mut lines = text.lines();
    let non_zero = grid.data().iter().filter(|&&v| v != 0.0).count();
    assert_eq!(
        lines.next().unwrap(),
        format!("fog volume density {non_zero}")
    );
    let world = |line: &str| -> DVec3 {
        let v: Vec<f64> = line.split(' ').map(|c| c.parse().unwrap()).collect();
        DVec3::new(v[0], v[1], v[2])
    };
    // Index (i, j, k) is voxel (i, j, k)'s centre.
    let centre = grid.voxel_centre(0, 0, 0);
    let next = grid.voxel_centre(1, 1, 1);
    assert!((world(lines.next().unwrap()) - centre).abs().max_element() < 1e-9);
    assert!((world(lines.next().unwrap()) - next).abs().max_element() < 1e-9);
    let mut seen = 0;
    for line in lines {
        let fields: Vec<&str> = line.split(' ').collect();
        let [i, j, k] = [0, 1, 2].map(|a| fields[a].parse::<usize>().unwrap());
        let bits = u32::from_le_bytes(
            (0..4)
                .map(|b| u8::from_str_radix(&fields[3][2 * b..2 * b + 2], 16).unwrap())
                .collect::<Vec<u8>>()
                .try_into()
                .unwrap(),
        );
        assert_eq!(bits, grid.get(i, j, k).to_bits(), "voxel ({i}, {j}, {k})");
        seen += 1;
    }
    assert_eq!(seen, non_zero);
}
