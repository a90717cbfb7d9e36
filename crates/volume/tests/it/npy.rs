//! NumPy `.npy` reading and writing; every test file is built by hand here.

use std::path::Path;

use cloudfit_volume::npy::{parse_npy, read_npy, write_npy};
use cloudfit_volume::{DensityGrid, VolumeError};
use glam::DVec3;
use proptest::prelude::*;

use crate::{TempDir, assert_mentions};

const PATH: &str = "clouds/hand-made.npy";

/// A `.npy` file of format `major`.0 holding the header dict `dict` and the bytes `data`,
/// padded as NumPy pads (the data starts at a multiple of 64).
fn npy_file(major: u8, dict: &str, data: &[u8]) -> Vec<u8> {
    let length_bytes = if major == 1 { 2 } else { 4 };
    let unpadded = 8 + length_bytes + dict.len() + 1;
    let padding = unpadded.next_multiple_of(64) - unpadded;
    let header_len = dict.len() + padding + 1;
    let mut bytes = b"\x93NUMPY".to_vec();
    bytes.extend_from_slice(&[major, 0]);
    if major == 1 {
        bytes.extend_from_slice(&(header_len as u16).to_le_bytes());
    } else {
        bytes.extend_from_slice(&(header_len as u32).to_le_bytes());
    }
    bytes.extend_from_slice(dict.as_bytes());
    bytes.extend(std::iter::repeat_n(b' ', padding));
    bytes.push(b'\n');
    bytes.extend_from_slice(data);
    bytes
}

fn dict(descr: &str, fortran_order: &str, shape: &str) -> String {
    format!("{{'descr': '{descr}', 'fortran_order': {fortran_order}, 'shape': {shape}, }}")
}

fn parse(bytes: &[u8]) -> Result<DensityGrid, VolumeError> {
    parse_npy(bytes, Path::new(PATH))
}

/// The values 0, 1, ..., 23 of a 2 x 3 x 4 grid in C order, through `map`.
fn expected(map: impl Fn(usize) -> f32) -> DensityGrid {
    DensityGrid::from_fn([2, 3, 4], |i, j, k| map((i * 3 + j) * 4 + k)).unwrap()
}

/// Checks that `data` (24 values of `descr`) reads back as `expected(map)`.
#[track_caller]
fn check_dtype(descr: &str, data: Vec<u8>, map: impl Fn(usize) -> f32) {
    let bytes = npy_file(1, &dict(descr, "False", "(2, 3, 4)"), &data);
    let grid = parse(&bytes).unwrap_or_else(|e| panic!("{descr}: {e}"));
    assert_eq!(grid, expected(map), "{descr}");
}

#[test]
fn every_dtype_and_byte_order_reads_back() {
    let n = 0..24usize;
    let quarter = |n: usize| n as f32 * 0.25;
    check_dtype(
        "<f4",
        n.clone().flat_map(|n| quarter(n).to_le_bytes()).collect(),
        quarter,
    );
    check_dtype(
        ">f4",
        n.clone().flat_map(|n| quarter(n).to_be_bytes()).collect(),
        quarter,
    );
    let f8 = |n: usize| f64::from(quarter(n));
    check_dtype(
        "<f8",
        n.clone().flat_map(|n| f8(n).to_le_bytes()).collect(),
        quarter,
    );
    check_dtype(
        ">f8",
        n.clone().flat_map(|n| f8(n).to_be_bytes()).collect(),
        quarter,
    );
    let byte = |n: usize| (n * 10) as u8;
    check_dtype("|u1", n.clone().map(byte).collect(), |n| f32::from(byte(n)));
    check_dtype("<u1", n.clone().map(byte).collect(), |n| f32::from(byte(n)));
    let word = |n: usize| (n * 2000 + 7) as u16;
    check_dtype(
        "<u2",
        n.clone().flat_map(|n| word(n).to_le_bytes()).collect(),
        |n| f32::from(word(n)),
    );
    check_dtype(
        ">u2",
        n.clone().flat_map(|n| word(n).to_be_bytes()).collect(),
        |n| f32::from(word(n)),
    );
    check_dtype(
        "=u2",
        n.clone().flat_map(|n| word(n).to_ne_bytes()).collect(),
        |n| f32::from(word(n)),
    );
}

#[test]
fn versions_two_and_three_read_back() {
    let data: Vec<u8> = (0..24).flat_map(|n| (n as f32).to_le_bytes()).collect();
    for major in [2, 3] {
        let bytes = npy_file(major, &dict("<f4", "False", "(2, 3, 4)"), &data);
        assert_eq!(
            parse(&bytes).unwrap(),
            expected(|n| n as f32),
            "version {major}"
        );
    }
}

#[test]
fn header_variants_numpy_or_python_may_write() {
    let data: Vec<u8> = (0..24).flat_map(|n| (n as f32).to_le_bytes()).collect();
    for header in [
        // Keys in another order, double quotes, no trailing comma, Python 2 long integers.
        "{'shape': (2, 3, 4), 'fortran_order': False, 'descr': '<f4'}",
        "{\"descr\": \"<f4\", \"fortran_order\": False, \"shape\": (2,3,4)}",
        "{'descr': '<f4', 'fortran_order': False, 'shape': (2L, 3L, 4L), }",
        "  {  'descr' : '<f4' ,'fortran_order':False,'shape':( 2 , 3 , 4 , ) }  ",
    ] {
        assert_eq!(
            parse(&npy_file(1, header, &data)).unwrap(),
            expected(|n| n as f32),
            "{header}"
        );
    }
}

#[test]
fn write_npy_writes_a_numpy_v1_f4_file_and_reads_it_back() {
    let dir = TempDir::new("npy-write");
    let path = dir.join("cloud.npy");
    let grid = expected(|n| n as f32 * 0.5)
        .with_transform(DVec3::new(1.0, 2.0, 3.0), DVec3::splat(0.5))
        .unwrap();
    write_npy(&path, &grid).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
    let header_len = usize::from(u16::from_le_bytes([bytes[8], bytes[9]]));
    let data_start = 10 + header_len;
    assert_eq!(
        data_start % 64,
        0,
        "the data starts at a multiple of 64 (and so of 16)"
    );
    let header = std::str::from_utf8(&bytes[10..data_start]).unwrap();
    assert_eq!(
        header.trim_end(),
        "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3, 4), }"
    );
    assert!(header.ends_with('\n'));
    let data: Vec<u8> = grid.data().iter().flat_map(|v| v.to_le_bytes()).collect();
    assert_eq!(&bytes[data_start..], &data[..]);
    // The placement is not stored: the grid reads back at the origin with unit voxels.
    let back = read_npy(&path).unwrap();
    assert_eq!(back.data(), grid.data());
    assert_eq!(back.dims(), grid.dims());
    assert_eq!(
        (back.origin(), back.voxel_size()),
        (DVec3::ZERO, DVec3::ONE)
    );
    assert_eq!(
        dir.entries(),
        vec!["cloud.npy".to_string()],
        "no temporary file left"
    );
}

#[test]
fn write_npy_replaces_an_existing_file() {
    let dir = TempDir::new("npy-replace");
    let path = dir.join("cloud.npy");
    std::fs::write(&path, vec![7u8; 10_000]).unwrap();
    let grid = DensityGrid::new([1, 1, 2], vec![0.5, 1.5]).unwrap();
    write_npy(&path, &grid).unwrap();
    assert_eq!(read_npy(&path).unwrap(), grid);
}

#[test]
fn write_npy_into_a_missing_folder_is_an_io_error_naming_the_file() {
    let dir = TempDir::new("npy-missing");
    let path = dir.join("no/such/folder/cloud.npy");
    let grid = DensityGrid::new([1, 1, 1], vec![1.0]).unwrap();
    let error = write_npy(&path, &grid).unwrap_err();
    assert!(matches!(error, VolumeError::Io { .. }), "{error:?}");
    assert_mentions(&error, &["no/such/folder/cloud.npy"]);
}

#[test]
fn read_npy_of_a_missing_file_is_an_io_error_naming_it() {
    let error = read_npy(Path::new("/nonexistent/cloudfit/cloud.npy")).unwrap_err();
    assert!(matches!(error, VolumeError::Io { .. }), "{error:?}");
    assert_mentions(&error, &["/nonexistent/cloudfit/cloud.npy"]);
}

/// Asserts that `bytes` fail with a `Format` error naming the file and mentioning `needles`.
#[track_caller]
fn check_format_error(bytes: &[u8], needles: &[&str]) {
    let error = parse(bytes).unwrap_err();
    assert!(matches!(error, VolumeError::Format { .. }), "{error:?}");
    assert_mentions(&error, &[&[PATH][..], needles].concat());
}

/// Asserts that `bytes` fail with a `Content` error naming the file and mentioning `needles`;
/// returns the wrapped grid error.
#[track_caller]
fn check_content_error(bytes: &[u8], needles: &[&str]) -> Box<VolumeError> {
    let error = parse(bytes).unwrap_err();
    assert_mentions(&error, &[&[PATH][..], needles].concat());
    match error {
        VolumeError::Content { source, .. } => source,
        other => panic!("expected a Content error, got {other:?}"),
    }
}

fn f4_data(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

#[test]
fn fortran_order_is_refused_clearly() {
    let bytes = npy_file(1, &dict("<f4", "True", "(1, 1, 2)"), &f4_data(&[1.0, 2.0]));
    check_format_error(&bytes, &["fortran_order is True", "C order"]);
}

#[test]
fn shapes_that_are_not_3d_are_refused() {
    let data = f4_data(&[1.0; 6]);
    check_format_error(
        &npy_file(1, &dict("<f4", "False", "(2, 3)"), &data),
        &["(2, 3)", "2 dimensions", "needs 3"],
    );
    check_format_error(
        &npy_file(1, &dict("<f4", "False", "(6,)"), &data),
        &["(6,)", "1 dimensions"],
    );
    check_format_error(
        &npy_file(1, &dict("<f4", "False", "()"), &data[..4]),
        &["()", "0 dimensions"],
    );
    check_format_error(
        &npy_file(1, &dict("<f4", "False", "(1, 2, 3, 1)"), &data),
        &["4 dimensions"],
    );
}

#[test]
fn a_zero_dimension_is_a_shape_error() {
    let bytes = npy_file(1, &dict("<f4", "False", "(0, 3, 3)"), &[]);
    let inner = check_content_error(&bytes, &["zero axis"]);
    assert!(matches!(*inner, VolumeError::Shape(_)));
}

#[test]
fn truncated_and_overlong_data_are_refused_with_sizes() {
    let dict = dict("<f4", "False", "(2, 2, 2)");
    let full = f4_data(&[1.0; 8]);
    let data_start = npy_file(1, &dict, &[]).len();
    let from = format!("from byte {data_start}");
    check_format_error(
        &npy_file(1, &dict, &full[..31]),
        &["truncated", "needs 32 bytes", &from, "has 31"],
    );
    check_format_error(&npy_file(1, &dict, &[]), &["truncated", "has 0"]);
    let mut long = full.clone();
    long.push(0);
    check_format_error(
        &npy_file(1, &dict, &long),
        &["bytes after the data", "has 33"],
    );
}

#[test]
fn a_truncated_preamble_or_header_is_refused_with_its_offset() {
    let bytes = npy_file(1, &dict("<f4", "False", "(1, 1, 1)"), &f4_data(&[1.0]));
    check_format_error(&bytes[..7], &["version bytes at byte 6"]);
    check_format_error(&bytes[..9], &["header length at byte 8"]);
    let header_len = format!("header length {} (at byte 8)", bytes.len() - 4 - 10);
    check_format_error(
        &bytes[..40],
        &[
            &header_len,
            "runs past the end",
            "only 30 bytes follow byte 10",
        ],
    );
    check_format_error(&[], &["magic"]);
    check_format_error(b"\x93NUMPX\x01\x00", &["magic", "byte 0"]);
    let mut v4 = bytes.clone();
    v4[6] = 4;
    check_format_error(&v4, &["version 4.0", "byte 6"]);
}

#[test]
fn hostile_huge_shapes_are_refused_without_allocating() {
    // 10^15 voxels: refused by the voxel limit, before the data size is even looked at.
    let bytes = npy_file(
        1,
        &dict("<f4", "False", "(100000, 100000, 100000)"),
        &f4_data(&[1.0; 4]),
    );
    let inner = check_content_error(&bytes, &["100000x100000x100000", "exceed the limit"]);
    assert!(matches!(*inner, VolumeError::Shape(_)));
    // Exactly the voxel limit (8 GiB of f4): refused by the file's size instead.
    let bytes = npy_file(1, &dict("<f8", "False", "(2048, 1024, 1024)"), &[0; 64]);
    check_format_error(&bytes, &["truncated", "needs 17179869184 bytes", "has 64"]);
    // A dimension that overflows 64 bits.
    let header = dict("<f4", "False", "(99999999999999999999, 1, 1)");
    let offset = format!("at byte {}", 10 + header.find("999").unwrap());
    check_format_error(
        &npy_file(1, &header, &[]),
        &["dimension too large", &offset],
    );
    let bytes = npy_file(
        1,
        &dict("<f4", "False", "(4294967296, 4294967296, 4294967296)"),
        &[],
    );
    check_content_error(&bytes, &["exceed the limit"]);
}

#[test]
fn nan_infinite_and_negative_values_are_refused_naming_the_voxel() {
    let mut values = [0.5f32; 8];
    values[5] = f32::NAN; // voxel (1, 0, 1) of a 2 x 2 x 2 grid
    let bytes = npy_file(1, &dict("<f4", "False", "(2, 2, 2)"), &f4_data(&values));
    let inner = check_content_error(&bytes, &["voxel (1, 0, 1)", "NaN"]);
    assert!(matches!(
        *inner,
        VolumeError::BadDensity {
            voxel: [1, 0, 1],
            ..
        }
    ));
    values[5] = -2.0;
    let bytes = npy_file(1, &dict("<f4", "False", "(2, 2, 2)"), &f4_data(&values));
    check_content_error(&bytes, &["voxel (1, 0, 1)", "-2"]);
    values[5] = f32::INFINITY;
    let bytes = npy_file(1, &dict("<f4", "False", "(2, 2, 2)"), &f4_data(&values));
    check_content_error(&bytes, &["voxel (1, 0, 1)", "inf"]);
    // An f8 beyond the f32 range is infinite once stored.
    let bytes = npy_file(
        1,
        &dict(">f8", "False", "(1, 1, 1)"),
        &1e300f64.to_be_bytes(),
    );
    check_content_error(&bytes, &["voxel (0, 0, 0)", "inf"]);
}

#[test]
fn unsupported_element_types_are_refused() {
    let one =
        |descr: &str, size: usize| npy_file(1, &dict(descr, "False", "(1, 1, 1)"), &vec![0; size]);
    check_format_error(
        &one("<i4", 4),
        &["unsupported element type '<i4'", "at byte 20"],
    );
    check_format_error(&one("<f2", 2), &["'<f2'"]);
    check_format_error(&one("|f4", 4), &["'|f4'", "no byte order"]);
    check_format_error(&one("", 4), &["unsupported element type ''"]);
    check_format_error(&one("<U8", 32), &["'<U8'"]);
}

#[test]
fn malformed_headers_name_the_byte_offset() {
    let data = f4_data(&[1.0]);
    let at = |header: &str, needle: &str| 10 + header.find(needle).unwrap();
    let check = |header: &str, needle: &str, message: &str| {
        let offset = format!("at byte {}", at(header, needle));
        check_format_error(&npy_file(1, header, &data), &[message, &offset]);
    };
    let missing_comma = "{'descr': '<f4' 'fortran_order': False, 'shape': (1, 1, 1), }";
    check(missing_comma, "'fortran", "expected ',' or '}'");
    let bad_bool = "{'descr': '<f4', 'fortran_order': Flase, 'shape': (1, 1, 1), }";
    check(
        bad_bool,
        "Flase",
        "expected a string, True, False or a tuple",
    );
    let negative = "{'descr': '<f4', 'fortran_order': False, 'shape': (1, -1, 1), }";
    check(negative, "-1", "negative dimension");
    let float_dim = "{'descr': '<f4', 'fortran_order': False, 'shape': (1, 1.5, 1), }";
    check(float_dim, ".5", "expected ',' or ')'");
    let extra_key = "{'descr': '<f4', 'fortran_order': False, 'shape': (1, 1, 1), 'x': 1}";
    check(extra_key, "'x'", "unexpected header key 'x'");
    let repeated = "{'descr': '<f4', 'descr': '<f4', 'fortran_order': False, 'shape': (1, 1, 1)}";
    check(repeated, "'descr': '<f4', 'f", "repeated");
    let wrong_type = "{'descr': '<f4', 'fortran_order': 'no', 'shape': (1, 1, 1)}";
    check(wrong_type, "'no'", "should be True or False");
    let unclosed = "{'descr': '<f4";
    check(unclosed, "'<f4", "is not closed");
    let trailing = "{'descr': '<f4', 'fortran_order': False, 'shape': (1, 1, 1)} x";
    check(trailing, "x", "after the header dict");
    let no_brace = "'descr': '<f4'";
    check(no_brace, "'descr'", "expected '{'");
    let missing_shape = "{'descr': '<f4', 'fortran_order': False}";
    check_format_error(&npy_file(1, missing_shape, &data), &["no 'shape' key"]);
}

/// A valid file to mutate: `descr` values of a 3 x 2 x 2 grid.
fn valid_file(descr: &str) -> Vec<u8> {
    let size = match &descr[1..] {
        "f4" => 4,
        "f8" => 8,
        "u1" => 1,
        _ => 2,
    };
    let data: Vec<u8> = (0..12 * size).map(|n| (n % 7) as u8).collect();
    npy_file(1, &dict(descr, "False", "(3, 2, 2)"), &data)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    /// Whatever the damage, the parser answers with a grid or an error, never a panic.
    #[test]
    fn parse_npy_never_panics_on_damaged_files(
        descr in prop::sample::select(vec!["<f4", ">f8", "|u1", "<u2"]),
        flips in prop::collection::vec((any::<prop::sample::Index>(), 0u8..8), 0..8),
        overwrite in prop::option::of((any::<prop::sample::Index>(), prop::collection::vec(any::<u8>(), 1..12))),
        truncate in prop::option::of(any::<prop::sample::Index>()),
    ) {
        let mut bytes = valid_file(descr);
        // Most damage goes into the header, where the parser has the most to get wrong.
        for (index, bit) in flips {
            let n = index.index(bytes.len().min(80));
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
