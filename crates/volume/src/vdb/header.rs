//! The parts of a `.vdb` file around the trees: the file header, metadata maps, grid
//! descriptors, per-grid compression flags and transforms.

use glam::DVec3;

use super::bytes::{Cursor, ParseError, ParseResult};

/// OpenVDB's magic number, the first 8 bytes of every file (little-endian i64).
const MAGIC: i64 = 0x5644_4220;
/// The oldest file version read: 222 introduced per-grid compression flags and the mask
/// compression of node values.
pub(crate) const MIN_FILE_VERSION: u32 = 222;

pub(crate) const COMPRESS_ZIP: u32 = 0x1;
pub(crate) const COMPRESS_ACTIVE_MASK: u32 = 0x2;
pub(crate) const COMPRESS_BLOSC: u32 = 0x4;

/// The record separator OpenVDB puts between a grid's name and its index when names repeat.
const NAME_SEPARATOR: char = '\u{1e}';
/// The suffix OpenVDB appends to a grid's type name when it stores floats as halves.
const HALF_FLOAT_SUFFIX: &str = "_HalfFloat";

/// The file header.
pub(crate) struct FileHeader {
    pub(crate) has_grid_offsets: bool,
}

/// Reads the header (magic, versions, offsets flag, UUID), skips the file metadata, and leaves
/// the cursor at the grid count.
pub(crate) fn read_file_header(cur: &mut Cursor<'_>) -> ParseResult<FileHeader> {
    let magic = cur
        .i64("the magic number")
        .map_err(|e| ParseError::new(e.offset, "not a VDB file (too short for the header)"))?;
    if magic != MAGIC {
        return Err(ParseError::new(
            0,
            "not a VDB file (the magic number \" BDV\" is missing)",
        ));
    }
    let version_at = cur.pos();
    let version = cur.u32("the file format version")?;
    if version < MIN_FILE_VERSION {
        return Err(ParseError::new(
            version_at,
            format!(
                "VDB file format version {version} is not supported (versions {MIN_FILE_VERSION} \
                 and later are: OpenVDB 3.0, 2014, onwards)"
            ),
        ));
    }
    let _library_major = cur.u32("the library major version")?;
    let _library_minor = cur.u32("the library minor version")?;
    let has_grid_offsets = cur.u8("the grid offsets flag")? != 0;
    // From version 222 on there is no file-wide compression byte here: compression is per grid.
    // The UUID is 36 ASCII characters (version 218 on).
    cur.take(36, "the file UUID")?;
    skip_metadata(cur)?;
    Ok(FileHeader { has_grid_offsets })
}

/// A grid descriptor: names, type and where the grid's data lies.
pub(crate) struct Descriptor {
    /// Where the descriptor starts.
    pub(crate) offset: usize,
    /// The unique name as stored (with a separator and index where names repeat).
    pub(crate) unique_name: String,
    /// The grid's name, without the index.
    pub(crate) name: String,
    /// The tree type without the half-float suffix, e.g. `Tree_float_5_4_3`.
    pub(crate) tree_type: String,
    /// Whether the type name carried the half-float suffix.
    pub(crate) half_suffix: bool,
    /// The unique name of the grid whose tree this one shares, or empty.
    pub(crate) instance_parent: String,
    pub(crate) grid_pos: i64,
    pub(crate) block_pos: i64,
    pub(crate) end_pos: i64,
}

impl Descriptor {
    /// The name as OpenVDB prints it: `name[N]` for a repeated name.
    pub(crate) fn display_name(&self) -> String {
        display(&self.unique_name)
    }

    pub(crate) fn instance_parent_display(&self) -> Option<String> {
        (!self.instance_parent.is_empty()).then(|| display(&self.instance_parent))
    }
}

fn display(unique_name: &str) -> String {
    match unique_name.split_once(NAME_SEPARATOR) {
        Some((name, index)) => format!("{name}[{index}]"),
        None => unique_name.to_owned(),
    }
}

/// Reads a grid descriptor (file version 216 and later: with the instance parent's name).
pub(crate) fn read_descriptor(cur: &mut Cursor<'_>) -> ParseResult<Descriptor> {
    let offset = cur.pos();
    let unique_name = cur.string("a grid name")?;
    let name = unique_name
        .split(NAME_SEPARATOR)
        .next()
        .unwrap_or_default()
        .to_owned();
    let mut tree_type = cur.string("a grid type")?;
    let half_suffix = tree_type.ends_with(HALF_FLOAT_SUFFIX);
    if half_suffix {
        tree_type.truncate(tree_type.len() - HALF_FLOAT_SUFFIX.len());
    }
    let instance_parent = cur.string("an instance parent name")?;
    let grid_pos = cur.i64("the grid position")?;
    let block_pos = cur.i64("the block position")?;
    let end_pos = cur.i64("the grid end position")?;
    Ok(Descriptor {
        offset,
        unique_name,
        name,
        tree_type,
        half_suffix,
        instance_parent,
        grid_pos,
        block_pos,
        end_pos,
    })
}

/// The metadata a reader uses from a grid's metadata map.
#[derive(Default)]
pub(crate) struct GridMetadata {
    pub(crate) class: Option<String>,
    pub(crate) saved_as_half: Option<bool>,
    pub(crate) bbox_min: Option<[i32; 3]>,
    pub(crate) bbox_max: Option<[i32; 3]>,
    pub(crate) voxel_count: Option<i64>,
}

/// Skips a metadata map.
pub(crate) fn skip_metadata(cur: &mut Cursor<'_>) -> ParseResult<()> {
    read_metadata(cur).map(|_| ())
}

/// Reads a metadata map: a u32 count, then per entry a name, a type name, a u32 byte count and
/// the value's bytes. Entries of other types are skipped by their byte count.
pub(crate) fn read_metadata(cur: &mut Cursor<'_>) -> ParseResult<GridMetadata> {
    let count = cur.u32("the metadata count")?;
    let mut meta = GridMetadata::default();
    for _ in 0..count {
        let name = cur.string("a metadata name")?;
        let type_name = cur.string("a metadata type")?;
        let size_at = cur.pos();
        let size = cur.u32("a metadata size")?;
        let value = cur.take_u64(u64::from(size), "a metadata value")?;
        let wrong_size = |expected: usize| {
            ParseError::new(
                size_at,
                format!(
                    "metadata \"{name}\" of type {type_name} has {size} bytes, expected {expected}"
                ),
            )
        };
        let vec3i = |value: &[u8]| -> [i32; 3] {
            let at =
                |i: usize| i32::from_le_bytes([value[i], value[i + 1], value[i + 2], value[i + 3]]);
            [at(0), at(4), at(8)]
        };
        match (name.as_str(), type_name.as_str()) {
            ("class", "string") => meta.class = Some(String::from_utf8_lossy(value).into_owned()),
            ("is_saved_as_half_float", "bool") => {
                let &[byte] = value else {
                    return Err(wrong_size(1));
                };
                meta.saved_as_half = Some(byte != 0);
            }
            ("file_bbox_min" | "file_bbox_max", "vec3i") => {
                if value.len() != 12 {
                    return Err(wrong_size(12));
                }
                if name == "file_bbox_min" {
                    meta.bbox_min = Some(vec3i(value));
                } else {
                    meta.bbox_max = Some(vec3i(value));
                }
            }
            ("file_voxel_count", "int64") => {
                let bytes: [u8; 8] = value.try_into().map_err(|_| wrong_size(8))?;
                meta.voxel_count = Some(i64::from_le_bytes(bytes));
            }
            _ => {}
        }
    }
    Ok(meta)
}

/// The grid class as OpenVDB names it.
pub(crate) fn class_name(meta: &GridMetadata) -> String {
    meta.class.clone().unwrap_or_else(|| "unknown".to_owned())
}

/// The compression flags as OpenVDB names them ("none", "zip + active values", ...).
pub(crate) fn compression_name(flags: u32) -> String {
    let mut parts = Vec::new();
    if flags & COMPRESS_ZIP != 0 {
        parts.push("zip");
    }
    if flags & COMPRESS_BLOSC != 0 {
        parts.push("blosc");
    }
    if flags & COMPRESS_ACTIVE_MASK != 0 {
        parts.push("active values");
    }
    if parts.is_empty() {
        "none".to_owned()
    } else {
        parts.join(" + ")
    }
}

/// A grid's index-to-world map.
pub(crate) struct IndexToWorld {
    /// OpenVDB's map type name.
    pub(crate) map_type: String,
    /// Where the map was read.
    pub(crate) offset: usize,
    /// `world = index * scale + translation`, or why the map is not of that form.
    pub(crate) linear: Result<(DVec3, DVec3), String>,
    /// Voxel edge lengths, where the map is linear (also for rotations).
    pub(crate) voxel_size: Option<DVec3>,
}

/// Reads a transform: the map's type name, then the map.
pub(crate) fn read_transform(cur: &mut Cursor<'_>) -> ParseResult<IndexToWorld> {
    let offset = cur.pos();
    let map_type = cur.string("the transform's map type")?;
    let linear = read_map(cur, &map_type, true)?;
    let voxel_size = match &linear {
        Map::ScaleTranslate { scale, .. } => Some(scale.abs()),
        Map::Affine(rows) => Some(DVec3::new(
            rows[0].length(),
            rows[1].length(),
            rows[2].length(),
        )),
        Map::Frustum => None,
    };
    let linear = match linear {
        Map::ScaleTranslate { scale, translation } => check_scale(scale, translation),
        Map::Affine(rows) => {
            let axis_aligned = rows[0].y == 0.0
                && rows[0].z == 0.0
                && rows[1].x == 0.0
                && rows[1].z == 0.0
                && rows[2].x == 0.0
                && rows[2].y == 0.0;
            if axis_aligned {
                check_scale(DVec3::new(rows[0].x, rows[1].y, rows[2].z), rows[3])
            } else {
                Err(format!(
                    "the {map_type} rotates or shears the index axes; only scale and translation \
                     maps are supported"
                ))
            }
        }
        Map::Frustum => Err(format!(
            "the {map_type} is a frustum (perspective) map; only scale and translation maps are \
             supported"
        )),
    };
    Ok(IndexToWorld {
        map_type,
        offset,
        linear,
        voxel_size,
    })
}

fn check_scale(scale: DVec3, translation: DVec3) -> Result<(DVec3, DVec3), String> {
    if !(scale.is_finite() && translation.is_finite()) {
        return Err(format!(
            "the map's scale {scale} or translation {translation} is not finite"
        ));
    }
    if scale.min_element() <= 0.0 {
        return Err(format!(
            "the map's scale {scale} is not positive on every axis (mirrored or degenerate \
             transforms are not supported)"
        ));
    }
    Ok((scale, translation))
}

enum Map {
    ScaleTranslate {
        scale: DVec3,
        translation: DVec3,
    },
    /// The rows of a 4x4 matrix acting on row vectors: `world = (index, 1) * M`.
    Affine([DVec3; 4]),
    Frustum,
}

fn read_map(cur: &mut Cursor<'_>, map_type: &str, outer: bool) -> ParseResult<Map> {
    let vec3 = |cur: &mut Cursor<'_>| cur.vec3d("a transform vector").map(DVec3::from_array);
    match map_type {
        "UniformScaleMap" | "ScaleMap" => {
            let scale = vec3(cur)?;
            // Then the voxel size, the inverse scale, its square and half of it.
            cur.take(4 * 24, "the scale map")?;
            Ok(Map::ScaleTranslate {
                scale,
                translation: DVec3::ZERO,
            })
        }
        "UniformScaleTranslateMap" | "ScaleTranslateMap" => {
            let translation = vec3(cur)?;
            let scale = vec3(cur)?;
            cur.take(4 * 24, "the scale-translate map")?;
            Ok(Map::ScaleTranslate { scale, translation })
        }
        "TranslationMap" => Ok(Map::ScaleTranslate {
            scale: DVec3::ONE,
            translation: vec3(cur)?,
        }),
        "AffineMap" | "UnitaryMap" => {
            let mut m = [0.0f64; 16];
            for value in &mut m {
                *value = cur.f64("an affine matrix")?;
            }
            let row = |r: usize| DVec3::new(m[4 * r], m[4 * r + 1], m[4 * r + 2]);
            Ok(Map::Affine([row(0), row(1), row(2), row(3)]))
        }
        "NonlinearFrustumMap" if outer => {
            // Bounding box (6 f64), taper, depth, then the map that follows the frustum.
            cur.take(8 * 8, "the frustum map")?;
            let second = cur.string("the frustum's second map type")?;
            read_map(cur, &second, false)?;
            Ok(Map::Frustum)
        }
        other => Err(cur.error(format!(
            "unknown transform map type \"{other}\" (known: UniformScaleMap, ScaleMap, \
             UniformScaleTranslateMap, ScaleTranslateMap, TranslationMap, AffineMap, UnitaryMap, \
             NonlinearFrustumMap)"
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_with_an_index_print_as_openvdb_prints_them() {
        assert_eq!(display("density\u{1e}1"), "density[1]");
        assert_eq!(display("density"), "density");
    }

    #[test]
    fn compression_names_follow_openvdb() {
        assert_eq!(compression_name(0), "none");
        assert_eq!(compression_name(6), "blosc + active values");
        assert_eq!(compression_name(1), "zip");
    }

    #[test]
    fn mirrored_and_non_finite_scales_are_refused() {
        assert!(check_scale(DVec3::new(1.0, -1.0, 1.0), DVec3::ZERO).is_err());
        assert!(check_scale(DVec3::new(1.0, 0.0, 1.0), DVec3::ZERO).is_err());
        assert!(check_scale(DVec3::ONE, DVec3::new(f64::NAN, 0.0, 0.0)).is_err());
        assert!(check_scale(DVec3::splat(0.5), DVec3::ONE).is_ok());
    }
}
