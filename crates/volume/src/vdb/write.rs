//! Writing a [`DensityGrid`] as an OpenVDB file that OpenVDB itself, Blender and Houdini read.
//!
//! The file is what OpenVDB 10's `io::File::write` produces for one `FloatGrid` (file format
//! version 224, library version 10.0, grid offsets on): a `Tree_float_5_4_3` whose active
//! voxels are the grid's non-zero voxels, background 0, class `fog volume`, compressed with the
//! active mask and zip (zlib). Only leaves carry values: no tiles, so every internal node's
//! value mask is empty.
//!
//! Index space: voxel `(i, j, k)` of the grid is the OpenVDB voxel of index coordinate
//! `(i, j, k)`. OpenVDB puts a voxel's centre at its integer index coordinate, and the grid puts
//! voxel `(i, j, k)`'s centre at `origin + h * (i + 0.5, j + 0.5, k + 0.5)`, so the transform is
//! `world = h * index + origin + h / 2` (a `UniformScaleTranslateMap` when the voxel size is the
//! same on every axis, else a `ScaleTranslateMap`). A reader that densifies the active box
//! `[imin, imax]` with its minimum corner at `world_from_index(imin - 0.5)`, as
//! [`super::read_vdb`] does, gets the grid back trimmed to its non-zero voxels, each value to
//! the bit.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

use flate2::Compression;
use flate2::write::ZlibEncoder;

use crate::{DensityGrid, VolumeError};

/// The file format version written: 224, what OpenVDB 7 to 11 write.
const FILE_VERSION: u32 = 224;
/// The library version written beside it.
const LIBRARY_VERSION: [u32; 2] = [10, 0];
/// OpenVDB's magic number (little-endian i64).
const MAGIC: i64 = 0x5644_4220;
/// Per-grid compression flags: zip (0x1) and the active mask (0x2).
const COMPRESSION: u32 = 0x1 | 0x2;
/// Node log2 dimensions of the standard tree, from the root's children down to the leaves.
const LOG2: [u32; 3] = [5, 4, 3];
/// `NO_MASK_OR_INACTIVE_VALS`: every inactive value of a node is the background, so only the
/// active values follow.
const NO_MASK_OR_INACTIVE_VALS: u8 = 0;

/// Writes `grid` as an OpenVDB file holding one float grid named `grid_name`: what OpenVDB 10
/// writes for a `FloatGrid` (file version 224, `Tree_float_5_4_3`, class `fog volume`, background
/// 0, active-mask and zip compression), whose active voxels are the grid's non-zero voxels.
///
/// Voxel `(i, j, k)` is index coordinate `(i, j, k)`; OpenVDB puts a voxel's centre at its index
/// coordinate, so the transform is `world = h * index + origin + h / 2` (uniform or per-axis
/// scale and a translation), and the voxel centres land where the grid has them. Read back with
/// [`super::read_vdb`], the grid comes back trimmed to its non-zero voxels, every value to the
/// bit. The file is replaced atomically: written beside `path` and renamed over it.
///
/// # Errors
/// [`VolumeError::Format`] for an empty name or a grid wider than OpenVDB's 32-bit index
/// coordinates; [`VolumeError::Io`] naming the file when it cannot be written.
pub fn write_vdb(path: &Path, grid: &DensityGrid, grid_name: &str) -> Result<(), VolumeError> {
    let bytes = encode_vdb(grid, grid_name).map_err(|message| VolumeError::Format {
        path: path.to_path_buf(),
        message,
    })?;
    crate::io::write_atomically(path, |writer| writer.write_all(&bytes))
}

/// The bytes of the OpenVDB file [`write_vdb`] writes, or why there can be none.
///
/// # Errors
/// A message for an empty name or a grid wider than OpenVDB's 32-bit index coordinates.
pub fn encode_vdb(grid: &DensityGrid, grid_name: &str) -> Result<Vec<u8>, String> {
    if grid_name.is_empty() {
        return Err("the grid name is empty".to_owned());
    }
    if grid.dims().iter().any(|&n| n > i32::MAX as usize) {
        return Err(format!(
            "the grid's {:?} voxels exceed OpenVDB's 32-bit index coordinates",
            grid.dims()
        ));
    }
    let tree = Tree::from_grid(grid);
    let mut out = Out::default();
    out.i64(MAGIC);
    out.u32(FILE_VERSION);
    out.u32(LIBRARY_VERSION[0]);
    out.u32(LIBRARY_VERSION[1]);
    out.u8(1); // grid offsets follow each descriptor
    out.bytes(uuid(grid, grid_name).as_bytes());
    out.u32(0); // no file metadata
    out.i32(1); // one grid
    // The descriptor: name, type, instance parent, then three stream positions filled in below.
    out.string(grid_name);
    out.string("Tree_float_5_4_3");
    out.string("");
    let positions_at = out.buf.len();
    out.bytes(&[0; 24]);
    let grid_pos = out.buf.len();
    out.u32(COMPRESSION);
    write_grid_metadata(&mut out, grid_name, &tree);
    write_transform(&mut out, grid);
    tree.write_topology(&mut out);
    let block_pos = out.buf.len();
    tree.write_buffers(&mut out);
    let end_pos = out.buf.len();
    for (n, pos) in [grid_pos, block_pos, end_pos].into_iter().enumerate() {
        let at = positions_at + 8 * n;
        out.buf[at..at + 8].copy_from_slice(&(pos as i64).to_le_bytes());
    }
    Ok(out.buf)
}

/// A little-endian byte sink.
#[derive(Default)]
struct Out {
    buf: Vec<u8>,
}

impl Out {
    fn bytes(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }
    fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }
    fn i32(&mut self, v: i32) {
        self.bytes(&v.to_le_bytes());
    }
    fn i64(&mut self, v: i64) {
        self.bytes(&v.to_le_bytes());
    }
    fn f64s(&mut self, values: [f64; 3]) {
        for v in values {
            self.bytes(&v.to_le_bytes());
        }
    }
    /// OpenVDB's string: a u32 byte count, then the bytes.
    fn string(&mut self, text: &str) {
        self.u32(text.len() as u32);
        self.bytes(text.as_bytes());
    }
    /// One metadata entry: name, type name, byte count, value.
    fn meta(&mut self, name: &str, type_name: &str, value: &[u8]) {
        self.string(name);
        self.string(type_name);
        self.u32(value.len() as u32);
        self.bytes(value);
    }
    /// A value buffer as OpenVDB's `writeData` stores it under zip: the i64 size of the zlib
    /// stream and the stream, or, where zlib does not make it smaller, minus the raw size and
    /// the raw bytes.
    fn zipped(&mut self, raw: &[u8]) {
        let mut encoder = ZlibEncoder::new(Vec::new(), Compression::default());
        // Writing into a Vec cannot fail.
        let zipped = encoder
            .write_all(raw)
            .and_then(|()| encoder.finish())
            .unwrap_or_default();
        if !zipped.is_empty() && zipped.len() < raw.len() {
            self.i64(zipped.len() as i64);
            self.bytes(&zipped);
        } else {
            self.i64(-(raw.len() as i64));
            self.bytes(raw);
        }
    }
}

/// A UUID-shaped identifier (36 characters, as OpenVDB writes one), derived from the content so
/// that the same grid gives the same file.
fn uuid(grid: &DensityGrid, grid_name: &str) -> String {
    let mut hash: u128 = 0x6c62_272e_07bb_0142_62b8_2175_6295_c58d;
    let mut mix = |bytes: &[u8]| {
        for &b in bytes {
            hash ^= u128::from(b);
            hash = hash.wrapping_mul(0x0000_0000_0100_0000_0000_0000_0000_013b);
        }
    };
    mix(grid_name.as_bytes());
    for n in grid.dims() {
        mix(&(n as u64).to_le_bytes());
    }
    for v in grid.data() {
        mix(&v.to_bits().to_le_bytes());
    }
    let hex = format!("{hash:032x}");
    format!(
        "{}-{}-{}-{}-{}",
        &hex[0..8],
        &hex[8..12],
        &hex[12..16],
        &hex[16..20],
        &hex[20..32]
    )
}

/// The grid's metadata, sorted by name as OpenVDB's map keeps it: the class, the statistics
/// OpenVDB adds on writing, and the name.
fn write_grid_metadata(out: &mut Out, grid_name: &str, tree: &Tree) {
    let vec3i = |v: [i32; 3]| -> Vec<u8> { v.iter().flat_map(|c| c.to_le_bytes()).collect() };
    let (bbox_min, bbox_max) = tree.bbox.unwrap_or(([0; 3], [0; 3]));
    let mut entries: Vec<(&str, &str, Vec<u8>)> = vec![
        ("class", "string", b"fog volume".to_vec()),
        (
            "file_compression",
            "string",
            b"zip + active values".to_vec(),
        ),
        (
            "file_mem_bytes",
            "int64",
            tree.memory_bytes().to_le_bytes().to_vec(),
        ),
        (
            "file_voxel_count",
            "int64",
            tree.active_voxels.to_le_bytes().to_vec(),
        ),
        ("is_saved_as_half_float", "bool", vec![0]),
        ("name", "string", grid_name.as_bytes().to_vec()),
    ];
    if tree.bbox.is_some() {
        entries.push(("file_bbox_max", "vec3i", vec3i(bbox_max)));
        entries.push(("file_bbox_min", "vec3i", vec3i(bbox_min)));
    }
    entries.sort_by(|a, b| a.0.cmp(b.0));
    out.u32(entries.len() as u32);
    for (name, type_name, value) in &entries {
        out.meta(name, type_name, value);
    }
}

/// The transform `world = h * index + origin + h / 2`, with the derived vectors OpenVDB stores
/// after the scale (voxel size, inverse scale, its square, half of it).
fn write_transform(out: &mut Out, grid: &DensityGrid) {
    let h = grid.voxel_size();
    let translation = grid.origin() + 0.5 * h;
    let uniform = h.x == h.y && h.y == h.z;
    out.string(if uniform {
        "UniformScaleTranslateMap"
    } else {
        "ScaleTranslateMap"
    });
    out.f64s(translation.to_array());
    out.f64s(h.to_array());
    out.f64s(h.to_array());
    out.f64s(h.recip().to_array());
    out.f64s((h * h).recip().to_array());
    out.f64s((2.0 * h).recip().to_array());
}

/// One 8^3 leaf: its active mask and its 512 values (0 where inactive), x slowest.
struct Leaf {
    mask: [u64; 8],
    values: Box<[f32; 512]>,
}

/// The tree: root children (keyed by origin) holding level-1 nodes (keyed by their entry in the
/// root child) holding leaves (keyed by their entry in the level-1 node). Sorted maps give the
/// order OpenVDB writes children in: ascending entry index, x slowest.
struct Tree {
    roots: BTreeMap<[i32; 3], BTreeMap<usize, BTreeMap<usize, Leaf>>>,
    active_voxels: i64,
    leaf_count: usize,
    bbox: Option<([i32; 3], [i32; 3])>,
}

/// The entry index of local position `p` (in units of the children's span) in a node of log2
/// dimension `log2`: x slowest.
fn entry_index(p: [i32; 3], log2: u32) -> usize {
    ((p[0] as usize) << (2 * log2)) | ((p[1] as usize) << log2) | p[2] as usize
}

impl Tree {
    fn from_grid(grid: &DensityGrid) -> Self {
        let [nx, ny, nz] = grid.dims();
        let leaf_span = 1i32 << LOG2[2];
        let level1_span = leaf_span << LOG2[1];
        let root_span = level1_span << LOG2[0];
        let mut tree = Tree {
            roots: BTreeMap::new(),
            active_voxels: 0,
            leaf_count: 0,
            bbox: None,
        };
        let data = grid.data();
        for i in 0..nx {
            for j in 0..ny {
                let row = &data[(i * ny + j) * nz..(i * ny + j + 1) * nz];
                for (k, &value) in row.iter().enumerate() {
                    if value == 0.0 {
                        continue;
                    }
                    let c = [i as i32, j as i32, k as i32];
                    let root = c.map(|v| v - v.rem_euclid(root_span));
                    let in_root = [0, 1, 2].map(|a| (c[a] - root[a]) / level1_span);
                    let level1 = [0, 1, 2].map(|a| root[a] + in_root[a] * level1_span);
                    let in_level1 = [0, 1, 2].map(|a| (c[a] - level1[a]) / leaf_span);
                    let local = [0, 1, 2].map(|a| (c[a] - level1[a]) % leaf_span);
                    let leaves = tree
                        .roots
                        .entry(root)
                        .or_default()
                        .entry(entry_index(in_root, LOG2[0]))
                        .or_default();
                    let leaf = leaves
                        .entry(entry_index(in_level1, LOG2[1]))
                        .or_insert_with(|| Leaf {
                            mask: [0; 8],
                            values: Box::new([0.0; 512]),
                        });
                    let n = entry_index(local, LOG2[2]);
                    leaf.mask[n / 64] |= 1 << (n % 64);
                    leaf.values[n] = value;
                    tree.active_voxels += 1;
                    tree.bbox = Some(match tree.bbox {
                        None => (c, c),
                        Some((lo, hi)) => (
                            [0, 1, 2].map(|a| lo[a].min(c[a])),
                            [0, 1, 2].map(|a| hi[a].max(c[a])),
                        ),
                    });
                }
            }
        }
        tree.leaf_count = tree
            .roots
            .values()
            .flat_map(|r| r.values())
            .map(BTreeMap::len)
            .sum();
        tree
    }

    /// A rough in-memory size, for the `file_mem_bytes` statistic.
    fn memory_bytes(&self) -> i64 {
        (self.leaf_count * (512 * 4 + 64 + 16)) as i64
    }

    /// The topology: buffer count, background, the root's table (children only), then each node
    /// depth first: internal nodes with their child mask, empty value mask and (no) values, leaves
    /// with their value mask.
    fn write_topology(&self, out: &mut Out) {
        out.i32(1); // buffer count
        out.bytes(&0f32.to_le_bytes()); // background
        out.u32(0); // root tiles
        out.u32(self.roots.len() as u32);
        for (origin, level1s) in &self.roots {
            for c in origin {
                out.i32(*c);
            }
            write_internal_masks(out, LOG2[0], level1s.keys().copied());
            for leaves in level1s.values() {
                write_internal_masks(out, LOG2[1], leaves.keys().copied());
                for leaf in leaves.values() {
                    write_mask(out, &leaf.mask);
                }
            }
        }
    }

    /// The leaf buffers, in topology order: each leaf's value mask again, then its active
    /// values.
    fn write_buffers(&self, out: &mut Out) {
        let mut active = Vec::with_capacity(512 * 4);
        for leaf in self
            .roots
            .values()
            .flat_map(|r| r.values())
            .flat_map(|l| l.values())
        {
            write_mask(out, &leaf.mask);
            out.u8(NO_MASK_OR_INACTIVE_VALS);
            active.clear();
            for (n, value) in leaf.values.iter().enumerate() {
                if leaf.mask[n / 64] >> (n % 64) & 1 != 0 {
                    active.extend_from_slice(&value.to_le_bytes());
                }
            }
            out.zipped(&active);
        }
    }
}

fn write_mask(out: &mut Out, words: &[u64]) {
    for w in words {
        out.bytes(&w.to_le_bytes());
    }
}

/// An internal node of log2 dimension `log2` with children at `entries`: its child mask, its
/// value mask (empty: no tiles) and its values (none are active and every inactive one is the
/// background, so nothing but the metadata byte and an empty buffer).
fn write_internal_masks(out: &mut Out, log2: u32, entries: impl Iterator<Item = usize>) {
    let words = (1usize << (3 * log2)) / 64;
    let mut child_mask = vec![0u64; words];
    for n in entries {
        child_mask[n / 64] |= 1 << (n % 64);
    }
    write_mask(out, &child_mask);
    write_mask(out, &vec![0u64; words]);
    out.u8(NO_MASK_OR_INACTIVE_VALS);
    out.zipped(&[]);
}
