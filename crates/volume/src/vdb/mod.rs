//! Reading OpenVDB `.vdb` files: a scalar grid as a [`DensityGrid`] ([`read_vdb`],
//! [`parse_vdb`]) and a listing of a file's grids ([`list_grids`]); and writing a grid as one
//! ([`write_vdb`], [`encode_vdb`]: one float grid, fog volume, active mask and zip, read back
//! by OpenVDB 10 and by [`read_vdb`] to the bit).
//!
//! The reader is written from OpenVDB's file format (files of format version 222 and later,
//! OpenVDB 3.0 onwards), not bound to the C++ library. It reads:
//!
//! - float, double and half grids (`Tree_float_5_4_3`, ...; any tree configuration of up to
//!   five levels with node log2 dimensions 1 to 6), stored as full floats or as half floats (the
//!   grid's `is_saved_as_half_float` metadata, else the `_HalfFloat` type suffix);
//! - every compression OpenVDB writes and their combinations: none, active-mask (all seven
//!   per-node metadata variants), zip (zlib) and Blosc (its own decoder of Blosc1 frames: BloscLZ,
//!   LZ4, zlib; byte and bit shuffle);
//! - active tiles at every level (root tiles and internal-node tiles fill their whole region);
//! - several grids in one file, with or without grid offsets (files written by `io::File` or
//!   `io::Stream`), and instanced grids (which share another grid's tree);
//! - the transforms `UniformScaleMap`, `ScaleMap`, `UniformScaleTranslateMap`,
//!   `ScaleTranslateMap`, `TranslationMap`, and an `AffineMap` without rotation or shear.
//!
//! Conventions (docs/CONVENTIONS.md section 2): the grid becomes the dense grid over the inclusive
//! bounding box `[imin, imax]` of its active voxels and active tiles. OpenVDB puts voxel centres
//! at integer index coordinates, so the dense grid's minimum corner is
//! `world_from_index(imin - 0.5)` and its voxel size is the map's scale. Active values are
//! copied; every other voxel of the dense grid is 0, whatever the grid's background or inactive
//! values (a fog volume's background is 0; a grid with a nonzero background, such as a level
//! set, therefore reads as its active values on a zero background). Negative, NaN or infinite
//! active values are an error ([`VolumeError::Content`] wrapping the grid's
//! [`VolumeError::BadDensity`]).
//!
//! Which grid: `grid_name` when given; else the grid named `density`; else the only scalar grid.
//! A vector grid, a grid of another type or an ambiguous choice is an error that lists the
//! file's scalar grids.
//!
//! Robustness: every length and count is checked against the bytes that remain before anything
//! is read or allocated, decompressed sizes are fixed by the node sizes, and malformed input of
//! any kind is a [`VolumeError::Format`] naming the file, the problem and the byte offset, never
//! a panic. The dense grid is refused when it would exceed [`MAX_VDB_DENSE_VOXELS`], or when it would be
//! larger than 2^24 voxels and more than 32 times the number of active voxels (an active box
//! that sparse is more likely a damaged file than a cloud, and would cost memory out of all
//! proportion to the data).
//!
//! Not supported (each a clear error): file versions before 222, rotated, sheared, mirrored or
//! frustum transforms, point, bool, mask and string grids as densities, and Blosc's Snappy and
//! Zstd codecs.
//!
//! ```no_run
//! use std::path::Path;
//! use cloudfit_volume::vdb;
//!
//! for grid in vdb::list_grids(Path::new("cloud.vdb"))? {
//!     println!("{} ({}, {} voxels)", grid.name, grid.value_type, grid.active_voxels.unwrap_or(0));
//! }
//! let density = vdb::read_vdb(Path::new("cloud.vdb"), None)?;
//! println!("{:?} voxels of {}", density.dims(), density.voxel_size());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod blosc;
mod bytes;
mod codec;
mod header;
mod tree;
mod write;

use std::path::Path;

use glam::DVec3;

use crate::{DensityGrid, MAX_VOXELS, VolumeError};
use bytes::{Cursor, ParseError, ParseResult};
use header::{Descriptor, GridMetadata, IndexToWorld};
use tree::{Topology, TreeReader, TreeType, ValueKind, entry_position, set_bits};
pub use write::{encode_vdb, write_vdb};

/// The most voxels a grid read from OpenVDB may densify into (2^27: 512 MiB of f32). A few
/// damaged bytes can mark whole 128^3 tiles active, so the active count alone cannot bound the
/// memory a hostile file asks for; this does, well under 1 GiB.
pub const MAX_VDB_DENSE_VOXELS: u64 = 1 << 27;

/// A dense grid may always hold this many voxels, however sparse the active voxels are.
const FREE_DENSE_VOXELS: u64 = 1 << 24;
/// Beyond [`FREE_DENSE_VOXELS`], a dense grid may hold at most this many voxels per active one.
const MAX_DENSE_PER_ACTIVE: u64 = 32;

/// A box of voxels in a grid's index space, both corners included.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct VdbIndexBox {
    /// Smallest index coordinate on each axis.
    pub min: [i32; 3],
    /// Largest index coordinate on each axis (inclusive).
    pub max_inclusive: [i32; 3],
}

impl VdbIndexBox {
    /// Voxel counts along each axis.
    pub fn dims(&self) -> [u64; 3] {
        [0, 1, 2].map(|a| (i64::from(self.max_inclusive[a]) - i64::from(self.min[a]) + 1) as u64)
    }
}

/// What [`list_grids`] reports about one grid of a file (as `cloudfit info` prints it).
#[derive(Clone, Debug, PartialEq)]
pub struct VdbGridInfo {
    /// The grid's name; `name[N]` where several grids share a name, as OpenVDB prints it.
    pub name: String,
    /// The value type: `float`, `double`, `half`, `vec3s`, `int32`, `bool`, ...
    pub value_type: String,
    /// The full tree type, e.g. `Tree_float_5_4_3`.
    pub tree_type: String,
    /// The grid class: `fog volume`, `level set`, `staggered` or `unknown`.
    pub class: String,
    /// Whether floating-point values are stored as 16-bit half floats.
    pub half_float: bool,
    /// The compression, as OpenVDB names it: `none`, `blosc + active values`, ...
    pub compression: String,
    /// Whether [`read_vdb`] can read the grid's values: a float, double or half grid.
    pub scalar: bool,
    /// Active voxels, each voxel of an active tile included; from the file's metadata (or
    /// `None`) for a tree this reader does not walk.
    pub active_voxels: Option<u64>,
    /// The index box of the active voxels and tiles; `None` for an empty grid, or as
    /// `active_voxels`.
    pub active_bbox: Option<VdbIndexBox>,
    /// World-space voxel edge lengths; `None` for a frustum transform.
    pub voxel_size: Option<DVec3>,
    /// The transform's map type, e.g. `UniformScaleMap`.
    pub map_type: String,
    /// The grid whose tree this grid shares (an instance), if any.
    pub instance_of: Option<String>,
}

/// Reads one scalar grid of the `.vdb` file at `path` as a dense density grid.
///
/// `grid_name` selects the grid; without it the grid named `density`, else the only scalar
/// grid, is read. See the [module docs](self) for the conventions.
///
/// # Errors
/// [`VolumeError::Io`] when the file cannot be read; otherwise as [`parse_vdb`].
pub fn read_vdb(path: &Path, grid_name: Option<&str>) -> Result<DensityGrid, VolumeError> {
    let bytes = std::fs::read(path).map_err(|source| VolumeError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_vdb(&bytes, grid_name, path)
}

/// Reads one scalar grid of the `.vdb` file held in `bytes` as a dense density grid (see
/// [`read_vdb`]); `path_for_errors` names the file in errors.
///
/// # Errors
/// [`VolumeError::Format`] for a malformed or unsupported file, a missing, ambiguous or
/// non-scalar grid, an empty grid, or an active box too large to densify (each with the
/// problem and, where it lies in the file, the byte offset); [`VolumeError::Content`] for a
/// negative or non-finite active value.
pub fn parse_vdb(
    bytes: &[u8],
    grid_name: Option<&str>,
    path_for_errors: &Path,
) -> Result<DensityGrid, VolumeError> {
    let format = |e: ParseError| format_error(path_for_errors, None, e);
    let file = scan(bytes).map_err(format)?;
    let index = select_grid(&file, grid_name).map_err(|message| VolumeError::Format {
        path: path_for_errors.to_path_buf(),
        message,
    })?;
    read_density(bytes, &file, index, path_for_errors)
}

/// Lists the grids of the `.vdb` file at `path`: names, types, classes, active boxes and
/// voxel sizes.
///
/// # Errors
/// [`VolumeError::Io`] when the file cannot be read; otherwise as [`parse_grid_list`].
pub fn list_grids(path: &Path) -> Result<Vec<VdbGridInfo>, VolumeError> {
    let bytes = std::fs::read(path).map_err(|source| VolumeError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_grid_list(&bytes, path)
}

/// Lists the grids of the `.vdb` file held in `bytes` (see [`list_grids`]); `path_for_errors`
/// names the file in errors.
///
/// The active voxels and box of a tree of a supported value type are found by walking its
/// topology (the leaf buffers are not read); for other types they come from the file's
/// `file_voxel_count` and `file_bbox_*` metadata where OpenVDB wrote it.
///
/// # Errors
/// [`VolumeError::Format`] for a malformed or unsupported file, naming the problem and the byte
/// offset.
pub fn parse_grid_list(
    bytes: &[u8],
    path_for_errors: &Path,
) -> Result<Vec<VdbGridInfo>, VolumeError> {
    let file = scan(bytes).map_err(|e| format_error(path_for_errors, None, e))?;
    let mut infos: Vec<VdbGridInfo> = Vec::with_capacity(file.grids.len());
    for entry in &file.grids {
        let name = entry.desc.display_name();
        let info = grid_info(bytes, entry, &infos)
            .map_err(|e| format_error(path_for_errors, Some(&name), e))?;
        infos.push(info);
    }
    Ok(infos)
}

/// One grid's place in the file.
struct GridEntry {
    desc: Descriptor,
    /// The grid's data: `[start, end)`.
    start: usize,
    end: usize,
    /// Where the leaf buffers start, where the file says so.
    block: Option<usize>,
}

struct VdbFile {
    grids: Vec<GridEntry>,
}

/// A grid's compression flags, metadata and transform, which precede its tree.
struct GridHeader {
    compression: u32,
    meta: GridMetadata,
    transform: IndexToWorld,
}

fn read_grid_header(cur: &mut Cursor<'_>) -> ParseResult<GridHeader> {
    let flags_at = cur.pos();
    let compression = cur.u32("the grid's compression flags")?;
    let known = header::COMPRESS_ZIP | header::COMPRESS_ACTIVE_MASK | header::COMPRESS_BLOSC;
    if compression & !known != 0 {
        return Err(ParseError::new(
            flags_at,
            format!(
                "unknown compression flags {compression:#x} (known: zip 0x1, active mask 0x2, blosc 0x4)"
            ),
        ));
    }
    let meta = header::read_metadata(cur)?;
    let transform = header::read_transform(cur)?;
    Ok(GridHeader {
        compression,
        meta,
        transform,
    })
}

/// Reads the header and the grid descriptors, finding where each grid's data lies: from the
/// descriptors' offsets, or, in a file without them, by walking each grid.
fn scan(bytes: &[u8]) -> ParseResult<VdbFile> {
    let mut cur = Cursor::new(bytes);
    let file_header = header::read_file_header(&mut cur)?;
    let count_at = cur.pos();
    let count = cur.i32("the grid count")?;
    if count < 0 {
        return Err(ParseError::new(
            count_at,
            format!("negative grid count {count}"),
        ));
    }
    let mut grids = Vec::new();
    for _ in 0..count {
        let desc = header::read_descriptor(&mut cur)?;
        let name = desc.display_name();
        if file_header.has_grid_offsets {
            let here = cur.pos() as i64;
            let len = bytes.len() as i64;
            if desc.end_pos > len && here <= desc.grid_pos && desc.grid_pos <= desc.end_pos {
                return Err(ParseError::new(
                    desc.offset,
                    format!(
                        "grid \"{name}\" ends at byte {} but the file ends at byte {len} \
                         (truncated?)",
                        desc.end_pos
                    ),
                ));
            }
            if !(here <= desc.grid_pos && desc.grid_pos <= desc.end_pos && desc.end_pos <= len) {
                return Err(ParseError::new(
                    desc.offset,
                    format!(
                        "grid \"{name}\": its descriptor places the grid at bytes {}..{}, not \
                         between the descriptor's end ({here}) and the end of the file ({len})",
                        desc.grid_pos, desc.end_pos
                    ),
                ));
            }
            let block = (desc.instance_parent.is_empty()
                && desc.grid_pos <= desc.block_pos
                && desc.block_pos <= desc.end_pos)
                .then_some(desc.block_pos as usize);
            let (start, end) = (desc.grid_pos as usize, desc.end_pos as usize);
            cur.seek(end)?;
            grids.push(GridEntry {
                desc,
                start,
                end,
                block,
            });
        } else {
            let start = cur.pos();
            skip_grid(&mut cur, &desc).map_err(|e| in_grid(&name, e))?;
            grids.push(GridEntry {
                desc,
                start,
                end: cur.pos(),
                block: None,
            });
        }
    }
    Ok(VdbFile { grids })
}

/// Walks a grid of a file without grid offsets to find where it ends.
fn skip_grid(cur: &mut Cursor<'_>, desc: &Descriptor) -> ParseResult<()> {
    let grid_header = read_grid_header(cur)?;
    if !desc.instance_parent.is_empty() {
        return Ok(());
    }
    let (tree_type, kind) = supported_tree(desc, cur.pos())?;
    let half = grid_header.meta.saved_as_half.unwrap_or(desc.half_suffix);
    let mut reader = TreeReader::new(&tree_type, kind, grid_header.compression, half, false);
    reader.read_topology(cur)?;
    reader.read_buffers(cur, false)
}

/// The tree type of `desc` and its value layout, when this reader can walk it.
fn supported_tree(desc: &Descriptor, at: usize) -> ParseResult<(TreeType, ValueKind)> {
    let tree_type = TreeType::parse(&desc.tree_type)
        .ok_or_else(|| ParseError::new(at, format!("unknown tree type \"{}\"", desc.tree_type)))?;
    match (tree_type.unsupported(), tree_type.kind) {
        (None, Some(kind)) => Ok((tree_type, kind)),
        (reason, _) => Err(ParseError::new(
            at,
            format!(
                "tree type {}: {}",
                desc.tree_type,
                reason.unwrap_or_else(|| "unknown value type".to_owned())
            ),
        )),
    }
}

fn value_type_of(desc: &Descriptor) -> String {
    TreeType::parse(&desc.tree_type)
        .map(|t| t.value_name)
        .unwrap_or_else(|| desc.tree_type.clone())
}

fn is_scalar(desc: &Descriptor) -> bool {
    TreeType::parse(&desc.tree_type)
        .is_some_and(|t| t.unsupported().is_none() && t.kind.is_some_and(|k| k.is_scalar_real()))
}

/// Picks the grid to read (see [`read_vdb`]), or says why none fits.
fn select_grid(file: &VdbFile, grid_name: Option<&str>) -> Result<usize, String> {
    let scalar_names: Vec<String> = file
        .grids
        .iter()
        .filter(|g| is_scalar(&g.desc))
        .map(|g| g.desc.display_name())
        .collect();
    let scalar_list = if scalar_names.is_empty() {
        "the file holds no scalar (float, double or half) grid".to_owned()
    } else {
        format!("scalar grids in the file: {}", scalar_names.join(", "))
    };
    let all_grids = || {
        if file.grids.is_empty() {
            "the file holds no grids".to_owned()
        } else {
            let listed: Vec<String> = file
                .grids
                .iter()
                .map(|g| format!("{} ({})", g.desc.display_name(), value_type_of(&g.desc)))
                .collect();
            format!("the file holds {}", listed.join(", "))
        }
    };
    let check_scalar = |index: usize| {
        let desc = &file.grids[index].desc;
        if is_scalar(desc) {
            Ok(index)
        } else {
            Err(format!(
                "grid \"{}\" holds {} values, not scalar densities; {scalar_list}",
                desc.display_name(),
                value_type_of(desc)
            ))
        }
    };
    let find = |name: &str| {
        file.grids
            .iter()
            .position(|g| g.desc.name == name || g.desc.display_name() == name)
    };
    if let Some(name) = grid_name {
        return match find(name) {
            Some(index) => check_scalar(index),
            None => Err(format!("no grid named \"{name}\"; {}", all_grids())),
        };
    }
    if let Some(index) = find("density") {
        return check_scalar(index);
    }
    let scalars: Vec<usize> = (0..file.grids.len())
        .filter(|&i| is_scalar(&file.grids[i].desc))
        .collect();
    match scalars.as_slice() {
        [only] => Ok(*only),
        [] => Err(format!(
            "no grid named \"density\" and no scalar (float, double or half) grid; {}",
            all_grids()
        )),
        _ => Err(format!(
            "no grid named \"density\" and {} scalar grids ({}): name the one to read (the \
             scene's volume.grid)",
            scalars.len(),
            scalar_names.join(", ")
        )),
    }
}

fn in_grid(name: &str, mut error: ParseError) -> ParseError {
    error.message = format!("grid \"{name}\": {}", error.message);
    error
}

fn format_error(path: &Path, grid: Option<&str>, error: ParseError) -> VolumeError {
    let message = match grid {
        Some(name) => format!(
            "grid \"{name}\": {} (at byte {})",
            error.message, error.offset
        ),
        None => format!("{} (at byte {})", error.message, error.offset),
    };
    VolumeError::Format {
        path: path.to_path_buf(),
        message,
    }
}

/// Reads grid `index` (selected, so scalar) and densifies it.
fn read_density(
    bytes: &[u8],
    file: &VdbFile,
    index: usize,
    path: &Path,
) -> Result<DensityGrid, VolumeError> {
    let entry = &file.grids[index];
    let name = entry.desc.display_name();
    let format = |e: ParseError| format_error(path, Some(&name), e);
    let mut cur = Cursor::range(bytes, entry.start, entry.end).map_err(format)?;
    let grid_header = read_grid_header(&mut cur).map_err(format)?;
    let (scale, translation) = grid_header
        .transform
        .linear
        .clone()
        .map_err(|message| format(ParseError::new(grid_header.transform.offset, message)))?;

    // An instance reads its parent's tree (with the parent's compression and half-float flag).
    let (tree_entry, tree_header, mut tree_cur) = if entry.desc.instance_parent.is_empty() {
        (entry, grid_header, cur)
    } else {
        let parent = file
            .grids
            .iter()
            .find(|g| g.desc.unique_name == entry.desc.instance_parent)
            .ok_or_else(|| {
                format(ParseError::new(
                    entry.desc.offset,
                    format!(
                        "the grid is an instance of \"{}\", which the file does not hold",
                        entry.desc.instance_parent_display().unwrap_or_default()
                    ),
                ))
            })?;
        let mut parent_cur = Cursor::range(bytes, parent.start, parent.end).map_err(format)?;
        let parent_header = read_grid_header(&mut parent_cur).map_err(format)?;
        (parent, parent_header, parent_cur)
    };
    let (tree_type, kind) = supported_tree(&tree_entry.desc, tree_cur.pos()).map_err(format)?;
    if !kind.is_scalar_real() {
        return Err(format(ParseError::new(
            tree_entry.desc.offset,
            format!(
                "the tree holds {} values, not scalars",
                tree_type.value_name
            ),
        )));
    }
    let half = tree_header
        .meta
        .saved_as_half
        .unwrap_or(tree_entry.desc.half_suffix);
    let mut reader = TreeReader::new(&tree_type, kind, tree_header.compression, half, true);
    reader.read_topology(&mut tree_cur).map_err(format)?;
    if let Some(block) = tree_entry.block
        && tree_cur.pos() != block
    {
        return Err(format(ParseError::new(
            tree_cur.pos(),
            format!(
                "the tree's topology ends here, but the grid descriptor puts its buffers at byte \
                 {block}"
            ),
        )));
    }
    reader.read_buffers(&mut tree_cur, true).map_err(format)?;
    if tree_cur.pos() != tree_entry.end {
        return Err(format(ParseError::new(
            tree_cur.pos(),
            format!(
                "the tree's buffers end here, but the grid descriptor says the grid ends at \
                 byte {}",
                tree_entry.end
            ),
        )));
    }
    let leaf_log2 = reader.leaf_log2();
    let leaf_mask_bytes = reader.leaf_mask_bytes();
    densify(
        &reader.topology,
        leaf_log2,
        leaf_mask_bytes,
        scale,
        translation,
    )
    .map_err(|e| match e {
        DensifyError::Format(message) => VolumeError::Format {
            path: path.to_path_buf(),
            message: format!(
                "grid \"{name}\": {message} (the tree at bytes {}..{})",
                tree_entry.start, tree_entry.end
            ),
        },
        DensifyError::Content(source) => VolumeError::Content {
            path: path.to_path_buf(),
            source: Box::new(source),
        },
    })
}

enum DensifyError {
    Format(String),
    Content(VolumeError),
}

/// The dense grid over the active box: active tiles and leaf values in place, 0 elsewhere.
fn densify(
    topology: &Topology,
    leaf_log2: u32,
    leaf_mask_bytes: usize,
    scale: DVec3,
    translation: DVec3,
) -> Result<DensityGrid, DensifyError> {
    let Some((lo, hi)) = topology.bbox else {
        return Err(DensifyError::Format(
            "the grid has no active voxels".to_owned(),
        ));
    };
    let extent = [0, 1, 2].map(|a| (hi[a] - lo[a] + 1) as u64);
    let dense = u128::from(extent[0]) * u128::from(extent[1]) * u128::from(extent[2]);
    let describe = || {
        format!(
            "the active box {lo:?}..={hi:?} ({} x {} x {} = {dense} voxels)",
            extent[0], extent[1], extent[2]
        )
    };
    if dense > MAX_VOXELS as u128 || dense > u128::from(MAX_VDB_DENSE_VOXELS) {
        return Err(DensifyError::Format(format!(
            "{} exceeds the limit of {MAX_VDB_DENSE_VOXELS} voxels for a dense grid",
            describe()
        )));
    }
    let allowed =
        FREE_DENSE_VOXELS.max(topology.active_voxels.saturating_mul(MAX_DENSE_PER_ACTIVE));
    if dense > u128::from(allowed) {
        return Err(DensifyError::Format(format!(
            "{} is more than {MAX_DENSE_PER_ACTIVE} times its {} active voxels; refusing to \
             densify so sparse a grid",
            describe(),
            topology.active_voxels
        )));
    }
    let dims = extent.map(|e| e as usize);
    let count = dense as usize;
    let mut data: Vec<f32> = Vec::new();
    data.try_reserve_exact(count)
        .map_err(|_| DensifyError::Format(format!("cannot allocate {}", describe())))?;
    data.resize(count, 0.0);
    let [_, ny, nz] = dims;
    let index = |p: [i64; 3]| {
        ((p[0] - lo[0]) as usize * ny + (p[1] - lo[1]) as usize) * nz + (p[2] - lo[2]) as usize
    };
    for tile in &topology.tiles {
        let span = 1i64 << tile.log2_span;
        let [x0, y0, z0] = tile.origin;
        for x in x0..x0 + span {
            for y in y0..y0 + span {
                let row = index([x, y, z0]);
                data[row..row + span as usize].fill(tile.value);
            }
        }
    }
    let mut values = topology.leaf_values.iter();
    for (origin, mask) in topology
        .leaf_origins
        .iter()
        .zip(topology.leaf_masks.chunks_exact(leaf_mask_bytes))
    {
        for i in set_bits(mask) {
            let p = entry_position(i, leaf_log2);
            let Some(&value) = values.next() else {
                return Err(DensifyError::Format(
                    "fewer leaf values than active leaf voxels".to_owned(),
                ));
            };
            data[index([origin[0] + p[0], origin[1] + p[1], origin[2] + p[2]])] = value;
        }
    }
    let grid = DensityGrid::new(dims, data).map_err(DensifyError::Content)?;
    let corner = DVec3::new(lo[0] as f64, lo[1] as f64, lo[2] as f64) - 0.5;
    grid.with_transform(corner * scale + translation, scale)
        .map_err(DensifyError::Content)
}

/// One grid's listing.
fn grid_info(bytes: &[u8], entry: &GridEntry, earlier: &[VdbGridInfo]) -> ParseResult<VdbGridInfo> {
    let desc = &entry.desc;
    let mut cur = Cursor::range(bytes, entry.start, entry.end)?;
    let grid_header = read_grid_header(&mut cur)?;
    let half = grid_header.meta.saved_as_half.unwrap_or(desc.half_suffix);
    let from_metadata = || {
        let bbox = match (grid_header.meta.bbox_min, grid_header.meta.bbox_max) {
            (Some(min), Some(max)) => Some(VdbIndexBox {
                min,
                max_inclusive: max,
            }),
            _ => None,
        };
        let count = grid_header
            .meta
            .voxel_count
            .and_then(|n| u64::try_from(n).ok());
        (count, bbox)
    };
    let tree_type = TreeType::parse(&desc.tree_type);
    let walkable = tree_type
        .as_ref()
        .filter(|t| t.unsupported().is_none())
        .and_then(|t| t.kind.map(|kind| (t, kind)));
    let (active_voxels, active_bbox) = if let Some(parent) = desc.instance_parent_display() {
        earlier
            .iter()
            .find(|info| info.name == parent)
            .map(|info| (info.active_voxels, info.active_bbox))
            .unwrap_or_else(from_metadata)
    } else if let Some((tree_type, kind)) = walkable {
        let mut reader = TreeReader::new(tree_type, kind, grid_header.compression, half, false);
        reader.read_topology(&mut cur)?;
        let topology = &reader.topology;
        let clamp = |c: i64| c.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32;
        let bbox = topology.bbox.map(|(lo, hi)| VdbIndexBox {
            min: lo.map(clamp),
            max_inclusive: hi.map(clamp),
        });
        (Some(topology.active_voxels), bbox)
    } else {
        from_metadata()
    };
    Ok(VdbGridInfo {
        name: desc.display_name(),
        value_type: value_type_of(desc),
        tree_type: desc.tree_type.clone(),
        class: header::class_name(&grid_header.meta),
        half_float: half,
        compression: header::compression_name(grid_header.compression),
        scalar: is_scalar(desc),
        active_voxels,
        active_bbox,
        voxel_size: grid_header.transform.voxel_size,
        map_type: grid_header.transform.map_type.clone(),
        instance_of: desc.instance_parent_display(),
    })
}
