//! A grid's sparse tree as it is stored: the tree type, the topology (root, internal nodes with
//! their tile values, leaf masks) and the leaf buffers, with OpenVDB's value compression.
//!
//! Node layout: a node of log2 dimension `l` has `2^(3l)` entries, entry `i` at local position
//! `(i >> 2l, (i >> l) & (2^l - 1), i & (2^l - 1))` (x slowest), in units of its children's
//! span. Masks are `2^(3l)` bits, little-endian 64-bit words, bit `i` for entry `i`.

use super::blosc;
use super::bytes::{Cursor, ParseError, ParseResult};
use super::codec;
use super::header::{COMPRESS_ACTIVE_MASK, COMPRESS_BLOSC, COMPRESS_ZIP};
use crate::MAX_VOXELS;

/// The largest node log2 dimension read (OpenVDB's standard tree uses 5, 4, 3).
const MAX_NODE_LOG2: u32 = 6;
/// The largest sum of node log2 dimensions (the root's children span `2^sum` voxels).
const MAX_TOTAL_LOG2: u32 = 20;

/// The scalar type of a value's components.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Component {
    F16,
    F32,
    F64,
    I32,
    I64,
}

impl Component {
    fn size(self) -> usize {
        match self {
            Component::F16 => 2,
            Component::F32 | Component::I32 => 4,
            Component::F64 | Component::I64 => 8,
        }
    }
}

/// A value type whose nodes use OpenVDB's standard layout: one to four components.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct ValueKind {
    pub(crate) component: Component,
    pub(crate) components: usize,
}

impl ValueKind {
    fn from_name(name: &str) -> Option<Self> {
        let scalar = |component| {
            Some(ValueKind {
                component,
                components: 1,
            })
        };
        match name {
            "half" => scalar(Component::F16),
            "float" => scalar(Component::F32),
            "double" => scalar(Component::F64),
            "int32" => scalar(Component::I32),
            "int64" => scalar(Component::I64),
            _ => {
                let rest = name.strip_prefix("vec")?;
                let mut chars = rest.chars();
                let components = chars.next()?.to_digit(10)? as usize;
                let component = match chars.as_str() {
                    "s" => Component::F32,
                    "d" => Component::F64,
                    "i" => Component::I32,
                    _ => return None,
                };
                (2..=4).contains(&components).then_some(ValueKind {
                    component,
                    components,
                })
            }
        }
    }

    /// Bytes of one value in memory (and in root tiles, backgrounds and inactive values).
    pub(crate) fn full_size(self) -> usize {
        self.component.size() * self.components
    }

    /// Whether the value is a single floating-point number: a density.
    pub(crate) fn is_scalar_real(self) -> bool {
        self.components == 1
            && matches!(
                self.component,
                Component::F16 | Component::F32 | Component::F64
            )
    }

    /// Whether values are stored as halves in node buffers when the grid saves floats as
    /// halves (OpenVDB's `RealToHalf`: float and double components, not integers or halves).
    fn converts_to_half(self) -> bool {
        matches!(self.component, Component::F32 | Component::F64)
    }
}

/// A parsed tree type name such as `Tree_float_5_4_3`.
#[derive(Clone, Debug)]
pub(crate) struct TreeType {
    /// The value type's name (`float`, `vec3s`, `bool`, ...).
    pub(crate) value_name: String,
    /// The value layout, where this reader knows it.
    pub(crate) kind: Option<ValueKind>,
    /// Node log2 dimensions from the root's children down to the leaves.
    pub(crate) log2_dims: Vec<u32>,
}

impl TreeType {
    /// Parses `Tree_<value>_<log2 dims...>`; `None` for other names.
    pub(crate) fn parse(name: &str) -> Option<Self> {
        let rest = name.strip_prefix("Tree_")?;
        let mut parts: Vec<&str> = rest.split('_').collect();
        let mut log2_dims = Vec::new();
        while let Some(last) = parts.last() {
            match last.parse::<u32>() {
                Ok(dim) if parts.len() > 1 => {
                    log2_dims.push(dim);
                    parts.pop();
                }
                _ => break,
            }
        }
        log2_dims.reverse();
        let value_name = parts.join("_");
        if log2_dims.is_empty() || log2_dims.len() > 4 || value_name.is_empty() {
            return None;
        }
        Some(TreeType {
            kind: ValueKind::from_name(&value_name),
            value_name,
            log2_dims,
        })
    }

    /// Why this reader cannot walk the tree, or `None` when it can.
    pub(crate) fn unsupported(&self) -> Option<String> {
        if self.kind.is_none() {
            return Some(format!(
                "values of type {} are not supported (supported: float, double, half, int32, \
                 int64 and their vectors)",
                self.value_name
            ));
        }
        let total: u32 = self.log2_dims.iter().sum();
        if self.log2_dims.iter().any(|&d| d == 0 || d > MAX_NODE_LOG2) || total > MAX_TOTAL_LOG2 {
            return Some(format!(
                "node dimensions {:?} are not supported (each 1 to {MAX_NODE_LOG2}, summing to \
                 at most {MAX_TOTAL_LOG2})",
                self.log2_dims
            ));
        }
        None
    }
}

/// An active tile: a cube of `2^log2_span` voxels a side, all of one value.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Tile {
    pub(crate) origin: [i64; 3],
    pub(crate) log2_span: u32,
    pub(crate) value: f32,
}

/// What a tree walk found.
#[derive(Default)]
pub(crate) struct Topology {
    /// Leaf origins, in storage order (the order of the leaf buffers).
    pub(crate) leaf_origins: Vec<[i64; 3]>,
    /// The leaves' value masks, `leaf_mask_bytes` each, in the same order.
    pub(crate) leaf_masks: Vec<u8>,
    /// Active tiles (only when collected).
    pub(crate) tiles: Vec<Tile>,
    /// Active voxels, counting each voxel of an active tile (saturating).
    pub(crate) active_voxels: u64,
    /// The inclusive index box of active voxels and tiles.
    pub(crate) bbox: Option<([i64; 3], [i64; 3])>,
    /// The active leaf values in storage order (only when read).
    pub(crate) leaf_values: Vec<f32>,
}

impl Topology {
    fn extend_bbox(&mut self, min: [i64; 3], max: [i64; 3]) {
        self.bbox = Some(match self.bbox {
            None => (min, max),
            Some((lo, hi)) => (
                [0, 1, 2].map(|a| lo[a].min(min[a])),
                [0, 1, 2].map(|a| hi[a].max(max[a])),
            ),
        });
    }
}

/// The indices of the set bits of a node mask, ascending.
pub(crate) fn set_bits(mask: &[u8]) -> impl Iterator<Item = usize> + '_ {
    mask.iter()
        .enumerate()
        .filter(|&(_, &byte)| byte != 0)
        .flat_map(|(at, &byte)| {
            (0..8)
                .filter(move |bit| byte >> bit & 1 != 0)
                .map(move |bit| at * 8 + bit)
        })
}

fn count_bits(mask: &[u8]) -> usize {
    mask.iter().map(|b| b.count_ones() as usize).sum()
}

fn bit(mask: &[u8], i: usize) -> bool {
    mask[i / 8] >> (i % 8) & 1 != 0
}

/// The local position of entry `i` of a node of log2 dimension `log2`.
pub(crate) fn entry_position(i: usize, log2: u32) -> [i64; 3] {
    let side = (1usize << log2) - 1;
    [i >> (2 * log2), (i >> log2) & side, i & side].map(|c| c as i64)
}

/// How a node's values are laid out in the decoded buffer.
#[derive(Clone, Copy)]
struct Stored {
    /// All entries are stored (else only the active ones, in mask order).
    all: bool,
    /// Bytes per stored value.
    size: usize,
    /// Values are stored as halves.
    halves: bool,
}

/// Reads node value buffers (OpenVDB's `readCompressedValues`) into a reused buffer.
struct ValueReader {
    kind: ValueKind,
    compression: u32,
    half: bool,
    decoded: Vec<u8>,
}

impl ValueReader {
    /// Reads the values of a node of `n` entries with active mask `value_mask`: the metadata
    /// byte saying which inactive values were saved, those values and the selection mask
    /// (skipped: inactive values do not reach a density grid), then the values themselves.
    fn read(&mut self, cur: &mut Cursor<'_>, n: usize, value_mask: &[u8]) -> ParseResult<Stored> {
        let at = cur.pos();
        let metadata = cur.u8("a node's compression metadata")?;
        let full = self.kind.full_size();
        match metadata {
            // NO_MASK_OR_INACTIVE_VALS, NO_MASK_AND_MINUS_BG, NO_MASK_AND_ALL_VALS: nothing.
            0 | 1 | 6 => {}
            // NO_MASK_AND_ONE_INACTIVE_VAL: one value.
            2 => {
                cur.take(full, "an inactive value")?;
            }
            // MASK_AND_NO_INACTIVE_VALS: a selection mask between -background and +background.
            3 => {
                cur.take(n / 8, "a selection mask")?;
            }
            // MASK_AND_ONE_INACTIVE_VAL: one value and the mask.
            4 => {
                cur.take(full, "an inactive value")?;
                cur.take(n / 8, "a selection mask")?;
            }
            // MASK_AND_TWO_INACTIVE_VALS: two values and the mask.
            5 => {
                cur.take(2 * full, "two inactive values")?;
                cur.take(n / 8, "a selection mask")?;
            }
            other => {
                return Err(ParseError::new(
                    at,
                    format!("unknown node compression metadata {other} (expected 0 to 6)"),
                ));
            }
        }
        let count = if self.compression & COMPRESS_ACTIVE_MASK != 0 && metadata != 6 {
            count_bits(value_mask)
        } else {
            n
        };
        let halves = self.half && self.kind.converts_to_half();
        let size = if halves {
            2 * self.kind.components
        } else {
            full
        };
        self.decoded.clear();
        // OpenVDB writes nothing at all for an empty half-float buffer.
        if !(halves && count == 0) {
            read_chunk(cur, self.compression, count * size, &mut self.decoded)?;
        }
        Ok(Stored {
            all: count == n,
            size,
            halves,
        })
    }

    /// The first component of stored value `index`, as f32.
    fn value(&self, stored: Stored, index: usize, at: usize) -> ParseResult<f32> {
        let bytes = self
            .decoded
            .get(index * stored.size..(index + 1) * stored.size)
            .ok_or_else(|| ParseError::new(at, "node value index outside its buffer"))?;
        Ok(if stored.halves {
            half::f16::from_le_bytes([bytes[0], bytes[1]]).to_f32()
        } else {
            decode_full(self.kind, bytes)
        })
    }
}

/// The first component of a full-size value.
fn decode_full(kind: ValueKind, bytes: &[u8]) -> f32 {
    let b = |n: usize| &bytes[..n];
    match kind.component {
        Component::F16 => half::f16::from_le_bytes([bytes[0], bytes[1]]).to_f32(),
        Component::F32 => f32::from_le_bytes(b(4).try_into().unwrap_or([0; 4])),
        Component::F64 => f64::from_le_bytes(b(8).try_into().unwrap_or([0; 8])) as f32,
        Component::I32 => i32::from_le_bytes(b(4).try_into().unwrap_or([0; 4])) as f32,
        Component::I64 => i64::from_le_bytes(b(8).try_into().unwrap_or([0; 8])) as f32,
    }
}

/// Reads one data chunk of `nbytes` decoded bytes (OpenVDB's `readData`), appending them to
/// `out`. Blosc and zip chunks start with an i64 size, negative for bytes stored uncompressed.
fn read_chunk(
    cur: &mut Cursor<'_>,
    compression: u32,
    nbytes: usize,
    out: &mut Vec<u8>,
) -> ParseResult<()> {
    let codec_name = if compression & COMPRESS_BLOSC != 0 {
        "Blosc"
    } else if compression & COMPRESS_ZIP != 0 {
        "zip"
    } else {
        out.extend_from_slice(cur.take(nbytes, "uncompressed node values")?);
        return Ok(());
    };
    let at = cur.pos();
    let size = cur.i64("a compressed chunk's size")?;
    if size <= 0 {
        if size.unsigned_abs() != nbytes as u64 {
            return Err(ParseError::new(
                at,
                format!(
                    "stored {codec_name} chunk of {} bytes where {nbytes} were expected",
                    size.unsigned_abs()
                ),
            ));
        }
        out.extend_from_slice(cur.take(nbytes, "stored node values")?);
        return Ok(());
    }
    let data_at = cur.pos();
    let data = cur.take_u64(size as u64, "a compressed chunk")?;
    let relocate = |mut error: ParseError| {
        error.offset += data_at;
        error
    };
    if compression & COMPRESS_BLOSC != 0 {
        blosc::decompress(data, nbytes, out).map_err(relocate)
    } else {
        let start = out.len();
        out.resize(start + nbytes, 0);
        codec::zlib_into(data, &mut out[start..]).map_err(|message| {
            out.truncate(start);
            ParseError::new(data_at, message)
        })
    }
}

/// Walks one grid's tree.
pub(crate) struct TreeReader<'t> {
    log2_dims: &'t [u32],
    /// `totals[d]`: the log2 span of a node at depth `d` (0: the root's children).
    totals: Vec<u32>,
    values: ValueReader,
    collect_tiles: bool,
    pub(crate) topology: Topology,
}

impl<'t> TreeReader<'t> {
    /// A reader for a tree of `tree_type` (which must be supported) whose buffers use the
    /// `compression` flags and, if `half`, half floats. With `collect_tiles`, active tiles are
    /// kept for densifying, and more than [`MAX_VOXELS`] active voxels is an error.
    pub(crate) fn new(
        tree_type: &'t TreeType,
        kind: ValueKind,
        compression: u32,
        half: bool,
        collect_tiles: bool,
    ) -> Self {
        let dims = &tree_type.log2_dims;
        let totals = (0..dims.len()).map(|d| dims[d..].iter().sum()).collect();
        Self {
            log2_dims: dims,
            totals,
            values: ValueReader {
                kind,
                compression,
                half,
                decoded: Vec::new(),
            },
            collect_tiles,
            topology: Topology::default(),
        }
    }

    /// Bytes of one leaf's value mask.
    pub(crate) fn leaf_mask_bytes(&self) -> usize {
        (1usize << (3 * self.log2_dims[self.log2_dims.len() - 1])) / 8
    }

    /// The log2 dimension of a leaf.
    pub(crate) fn leaf_log2(&self) -> u32 {
        self.log2_dims[self.log2_dims.len() - 1]
    }

    /// Reads the topology: the buffer count, the root (background, tiles, children) and every
    /// node below it, recording leaves and active tiles.
    pub(crate) fn read_topology(&mut self, cur: &mut Cursor<'_>) -> ParseResult<()> {
        cur.i32("the tree's buffer count")?;
        let full = self.values.kind.full_size();
        cur.take(full, "the background value")?;
        let tile_count = cur.u32("the root's tile count")?;
        let child_count = cur.u32("the root's child count")?;
        let span = self.totals[0];
        for _ in 0..tile_count {
            let at = cur.pos();
            let origin = self.root_key(cur, span, "a root tile")?;
            let value = decode_full(self.values.kind, cur.take(full, "a root tile value")?);
            if cur.u8("a root tile's active flag")? != 0 {
                self.add_tile(origin, span, value, at)?;
            }
        }
        for _ in 0..child_count {
            let origin = self.root_key(cur, span, "a root child")?;
            self.read_node(cur, 0, origin)?;
        }
        Ok(())
    }

    /// A root table key: a coordinate that must be a multiple of the root children's span.
    fn root_key(&self, cur: &mut Cursor<'_>, span: u32, what: &str) -> ParseResult<[i64; 3]> {
        let at = cur.pos();
        let origin = cur.coord(what)?.map(i64::from);
        if origin.iter().any(|&c| c & ((1i64 << span) - 1) != 0) {
            return Err(ParseError::new(
                at,
                format!(
                    "{what} at {origin:?} is not aligned to the root's {}-voxel children",
                    1u64 << span
                ),
            ));
        }
        Ok(origin)
    }

    fn read_node(
        &mut self,
        cur: &mut Cursor<'_>,
        depth: usize,
        origin: [i64; 3],
    ) -> ParseResult<()> {
        let log2 = self.log2_dims[depth];
        let n = 1usize << (3 * log2);
        if depth + 1 == self.log2_dims.len() {
            let mask = cur.take(n / 8, "a leaf's value mask")?;
            self.add_leaf(origin, log2, mask);
            return Ok(());
        }
        let child_mask = cur.take(n / 8, "an internal node's child mask")?;
        let value_mask = cur.take(n / 8, "an internal node's value mask")?;
        let at = cur.pos();
        let stored = self.values.read(cur, n, value_mask)?;
        let child_log2 = self.totals[depth + 1];
        let child_origin = |i: usize| {
            let p = entry_position(i, log2);
            [0, 1, 2].map(|a| origin[a] + (p[a] << child_log2))
        };
        // Active entries that are not children are tiles; with mask compression the stored
        // values are the active entries' (children's entries included), in mask order.
        for (rank, i) in set_bits(value_mask).enumerate() {
            if bit(child_mask, i) {
                continue;
            }
            let value = self
                .values
                .value(stored, if stored.all { i } else { rank }, at)?;
            self.add_tile(child_origin(i), child_log2, value, at)?;
        }
        for i in set_bits(child_mask) {
            self.read_node(cur, depth + 1, child_origin(i))?;
        }
        Ok(())
    }

    fn add_tile(
        &mut self,
        origin: [i64; 3],
        log2_span: u32,
        value: f32,
        at: usize,
    ) -> ParseResult<()> {
        let topology = &mut self.topology;
        topology.active_voxels = topology
            .active_voxels
            .saturating_add(1u64 << (3 * log2_span));
        let last = (1i64 << log2_span) - 1;
        topology.extend_bbox(origin, origin.map(|c| c + last));
        if self.collect_tiles {
            if topology.active_voxels > MAX_VOXELS as u64 {
                return Err(ParseError::new(
                    at,
                    format!(
                        "active tiles cover more than {MAX_VOXELS} voxels (a tile {} voxels wide \
                         at {origin:?}), too many for a dense grid",
                        1u64 << log2_span
                    ),
                ));
            }
            topology.tiles.push(Tile {
                origin,
                log2_span,
                value,
            });
        }
        Ok(())
    }

    fn add_leaf(&mut self, origin: [i64; 3], log2: u32, mask: &[u8]) {
        let topology = &mut self.topology;
        topology.leaf_origins.push(origin);
        topology.leaf_masks.extend_from_slice(mask);
        let count = count_bits(mask);
        if count == 0 {
            return;
        }
        topology.active_voxels = topology.active_voxels.saturating_add(count as u64);
        let mut lo = [i64::MAX; 3];
        let mut hi = [i64::MIN; 3];
        for i in set_bits(mask) {
            let p = entry_position(i, log2);
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        topology.extend_bbox(
            [0, 1, 2].map(|a| origin[a] + lo[a]),
            [0, 1, 2].map(|a| origin[a] + hi[a]),
        );
    }

    /// Reads the leaf buffers (each: the value mask again, then the values), keeping the
    /// active values when `keep_values`. The masks from the topology decide which values are
    /// active, as OpenVDB does when it reads a file.
    pub(crate) fn read_buffers(
        &mut self,
        cur: &mut Cursor<'_>,
        keep_values: bool,
    ) -> ParseResult<()> {
        let mask_bytes = self.leaf_mask_bytes();
        let n = mask_bytes * 8;
        let masks = std::mem::take(&mut self.topology.leaf_masks);
        let result = (|| {
            for mask in masks.chunks_exact(mask_bytes) {
                cur.take(mask_bytes, "a leaf buffer's value mask")?;
                let at = cur.pos();
                let stored = self.values.read(cur, n, mask)?;
                if keep_values {
                    for (rank, i) in set_bits(mask).enumerate() {
                        let value =
                            self.values
                                .value(stored, if stored.all { i } else { rank }, at)?;
                        self.topology.leaf_values.push(value);
                    }
                }
            }
            Ok(())
        })();
        self.topology.leaf_masks = masks;
        result
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tree_type_names() {
        let t = TreeType::parse("Tree_float_5_4_3").unwrap();
        assert_eq!(t.value_name, "float");
        assert_eq!(t.log2_dims, [5, 4, 3]);
        assert!(t.kind.unwrap().is_scalar_real());
        assert!(t.unsupported().is_none());
        let v = TreeType::parse("Tree_vec3s_5_4_3").unwrap();
        assert_eq!(v.kind.unwrap().full_size(), 12);
        assert!(!v.kind.unwrap().is_scalar_real());
        let b = TreeType::parse("Tree_bool_5_4_3").unwrap();
        assert!(b.kind.is_none() && b.unsupported().is_some());
        assert!(
            TreeType::parse("Tree_float_9_4_3")
                .unwrap()
                .unsupported()
                .is_some()
        );
        assert!(TreeType::parse("Tree_float").is_none());
        assert!(TreeType::parse("Grid_float_5_4_3").is_none());
        assert!(TreeType::parse("Tree_5_4_3").unwrap().kind.is_none());
    }

    #[test]
    fn entry_positions_put_x_slowest() {
        assert_eq!(entry_position(0, 3), [0, 0, 0]);
        assert_eq!(entry_position(1, 3), [0, 0, 1]);
        assert_eq!(entry_position(8, 3), [0, 1, 0]);
        assert_eq!(entry_position(64, 3), [1, 0, 0]);
        assert_eq!(entry_position(511, 3), [7, 7, 7]);
    }

    #[test]
    fn set_bits_are_ascending() {
        let bits: Vec<usize> = set_bits(&[0b1000_0001, 0, 0b10]).collect();
        assert_eq!(bits, [0, 7, 17]);
    }
}
