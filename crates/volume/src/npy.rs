//! NumPy `.npy` volumes: a 3D array of shape `(nx, ny, nz)` in C order, indexed `[x][y][z]`.
//!
//! The format (NumPy's `numpy.lib.format`): the magic `\x93NUMPY`, a major and a minor version
//! byte, the header length (little-endian `u16` in version 1, `u32` in versions 2 and 3), then the
//! header, a Python dict literal with exactly the keys `'descr'`, `'fortran_order'` and
//! `'shape'`, padded with spaces and ended by a newline, then the raw values.
//!
//! Readable element types: `f4`, `f8`, `u1` and `u2`, little-endian (`<`), big-endian (`>`) or
//! native (`=`); a one-byte type may also say `|` (no byte order). Integer values are taken as
//! they are (a `u1` value of 255 is density 255; the scene's `density_scale` rescales). The file
//! holds no placement, so a grid read from it sits at the origin with voxel size 1.
//!
//! ```
//! use cloudfit_volume::{DensityGrid, npy};
//!
//! let grid = DensityGrid::from_fn([2, 3, 4], |i, j, k| (i + j + k) as f32)?;
//! let path = std::env::temp_dir().join(format!("npy-doc-{}.npy", std::process::id()));
//! npy::write_npy(&path, &grid)?;
//! assert_eq!(npy::read_npy(&path)?, grid);
//! # std::fs::remove_file(&path)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::io::Write;
use std::path::Path;

use crate::io::{read_file, write_atomically};
use crate::{DensityGrid, VolumeError, checked_voxel_count};

/// The six bytes every `.npy` file starts with.
const MAGIC: &[u8; 6] = b"\x93NUMPY";

/// NumPy pads the header so that the data starts at a multiple of this (64 since NumPy 1.14; the
/// format asks for at least 16, which 64 satisfies).
const HEADER_ALIGNMENT: usize = 64;

/// Reads a `.npy` file holding a 3D array of shape `(nx, ny, nz)` (see the module docs).
///
/// # Errors
/// [`VolumeError::Io`] when the file cannot be read; [`VolumeError::Format`] when it is not a
/// readable `.npy` volume (bad magic or version, malformed header, unsupported element type,
/// Fortran order, not 3D, truncated or over-long data), with the byte offset for header errors;
/// [`VolumeError::Content`] wrapping the grid's error for impossible dimensions or a negative,
/// NaN or infinite value.
pub fn read_npy(path: &Path) -> Result<DensityGrid, VolumeError> {
    parse_npy(&read_file(path)?, path)
}

/// Parses the bytes of a `.npy` file; `path` only names the file in errors.
///
/// The value count is checked against the bytes present before anything is allocated for it, so
/// a hostile header cannot make this allocate more than the input's size.
///
/// # Errors
/// As [`read_npy`], but never [`VolumeError::Io`].
pub fn parse_npy(bytes: &[u8], path: &Path) -> Result<DensityGrid, VolumeError> {
    let format_error = |message: String| VolumeError::Format {
        path: path.to_path_buf(),
        message,
    };
    if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
        return Err(format_error(
            "not a NumPy .npy file: it does not start with the magic \\x93NUMPY at byte 0".into(),
        ));
    }
    let (major, minor) = match bytes.get(6..8) {
        Some(&[major, minor]) => (major, minor),
        _ => {
            return Err(format_error(
                "file ends inside the version bytes at byte 6".into(),
            ));
        }
    };
    // Version 1 stores the header length in two bytes, versions 2 and 3 in four.
    let length_bytes = match major {
        1 => 2,
        2 | 3 => 4,
        _ => {
            return Err(format_error(format!(
                "unsupported .npy format version {major}.{minor} at byte 6 (readable: 1.x, 2.x, 3.x)"
            )));
        }
    };
    let header_start = 8 + length_bytes;
    let Some(length_field) = bytes.get(8..header_start) else {
        return Err(format_error(format!(
            "file ends inside the header length at byte 8 ({} bytes in all)",
            bytes.len()
        )));
    };
    let header_len = length_field
        .iter()
        .rev()
        .fold(0usize, |acc, &b| (acc << 8) | usize::from(b));
    let header_end = header_start
        .checked_add(header_len)
        .filter(|&end| end <= bytes.len())
        .ok_or_else(|| {
            format_error(format!(
                "header length {header_len} (at byte 8) runs past the end of the file: only {} \
                 bytes follow byte {header_start}",
                bytes.len() - header_start.min(bytes.len())
            ))
        })?;
    let header =
        Header::parse(&bytes[header_start..header_end], header_start).map_err(format_error)?;

    let dtype = header.dtype;
    if header.fortran_order {
        return Err(format_error(
            "fortran_order is True (column-major data); save the array in C order, e.g. \
             numpy.save(path, numpy.ascontiguousarray(volume))"
                .into(),
        ));
    }
    let dims: [usize; 3] = match header.shape.as_slice() {
        &[nx, ny, nz] => [nx, ny, nz].map(|n| usize::try_from(n).unwrap_or(usize::MAX)),
        shape => {
            return Err(format_error(format!(
                "shape {} has {} dimensions; a volume needs 3, (nx, ny, nz)",
                shape_text(shape),
                shape.len()
            )));
        }
    };
    let count = checked_voxel_count(dims).map_err(|error| content_error(path, error))?;

    // Check the data's size against the file before allocating anything for it.
    let data = &bytes[header_end..];
    let expected = count
        .checked_mul(dtype.size())
        .ok_or_else(|| format_error(format!("shape {} is too large", shape_text(&header.shape))))?;
    if data.len() != expected {
        let problem = if data.len() < expected {
            "the data is truncated"
        } else {
            "the file has bytes after the data"
        };
        return Err(format_error(format!(
            "{problem}: shape {} of '{}' needs {expected} bytes after the header (from byte \
             {header_end}), the file has {}",
            shape_text(&header.shape),
            dtype.descr(),
            data.len()
        )));
    }

    let values = dtype.decode(data);
    DensityGrid::new(dims, values).map_err(|error| content_error(path, error))
}

/// Writes `grid` as a version 1.0 `.npy` file of little-endian `f4` values with shape `(nx, ny,
/// nz)` in C order, replacing `path` atomically (a temporary file beside it is renamed over it).
/// The grid's origin and voxel size are not stored: the format has no place for them.
///
/// # Errors
/// [`VolumeError::Io`] naming the file when it cannot be written.
pub fn write_npy(path: &Path, grid: &DensityGrid) -> Result<(), VolumeError> {
    let header = header_bytes(grid.dims());
    write_atomically(path, |writer| {
        writer.write_all(&header)?;
        for value in grid.data() {
            writer.write_all(&value.to_le_bytes())?;
        }
        Ok(())
    })
}

/// Magic, version 1.0, header length and the header dict, padded with spaces and a final newline
/// so that the data starts at a multiple of [`HEADER_ALIGNMENT`].
fn header_bytes(dims: [usize; 3]) -> Vec<u8> {
    let [nx, ny, nz] = dims;
    let dict = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({nx}, {ny}, {nz}), }}");
    // 10 bytes of preamble, the dict, the padding, and the newline.
    let unpadded = 10 + dict.len() + 1;
    let padding = unpadded.next_multiple_of(HEADER_ALIGNMENT) - unpadded;
    let header_len = dict.len() + padding + 1;
    let mut bytes = Vec::with_capacity(10 + header_len);
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&[1, 0]);
    // Three dimensions of at most 20 digits each keep the header far below u16::MAX.
    let header_len = u16::try_from(header_len).unwrap_or(u16::MAX);
    bytes.extend_from_slice(&header_len.to_le_bytes());
    bytes.extend_from_slice(dict.as_bytes());
    bytes.resize(bytes.len() + padding, b' ');
    bytes.push(b'\n');
    bytes
}

fn content_error(path: &Path, error: VolumeError) -> VolumeError {
    VolumeError::Content {
        path: path.to_path_buf(),
        source: Box::new(error),
    }
}

/// A shape as Python prints a tuple: `(280, 100, 186)`, `(5,)`, `()`.
fn shape_text(shape: &[u64]) -> String {
    match shape {
        [single] => format!("({single},)"),
        _ => {
            let items: Vec<String> = shape.iter().map(u64::to_string).collect();
            format!("({})", items.join(", "))
        }
    }
}

/// Byte order of a multi-byte element type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ByteOrder {
    Little,
    Big,
}

/// The element types this reader understands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Dtype {
    F4(ByteOrder),
    F8(ByteOrder),
    U1,
    U2(ByteOrder),
}

impl Dtype {
    /// Parses a NumPy type string such as `<f4`.
    fn parse(descr: &str) -> Result<Self, String> {
        let unsupported = || {
            format!(
                "unsupported element type '{descr}' (readable: f4, f8, u1, u2 with byte order '<', \
                 '>' or '=')"
            )
        };
        let mut chars = descr.chars();
        let order = chars.next().ok_or_else(unsupported)?;
        let kind = chars.as_str();
        let native = if cfg!(target_endian = "big") {
            ByteOrder::Big
        } else {
            ByteOrder::Little
        };
        let order = match order {
            '<' => Some(ByteOrder::Little),
            '>' => Some(ByteOrder::Big),
            '=' => Some(native),
            // '|' means "byte order does not apply", which is only true of one-byte types.
            '|' => None,
            _ => return Err(unsupported()),
        };
        match (kind, order) {
            ("u1", _) => Ok(Self::U1),
            ("f4", Some(order)) => Ok(Self::F4(order)),
            ("f8", Some(order)) => Ok(Self::F8(order)),
            ("u2", Some(order)) => Ok(Self::U2(order)),
            ("f4" | "f8" | "u2", None) => Err(format!(
                "element type '{descr}' gives no byte order for a multi-byte type (expected '<', \
                 '>' or '=')"
            )),
            _ => Err(unsupported()),
        }
    }

    /// Bytes per element.
    fn size(self) -> usize {
        match self {
            Self::F4(_) => 4,
            Self::F8(_) => 8,
            Self::U1 => 1,
            Self::U2(_) => 2,
        }
    }

    /// The type string, little-endian types written with `<`.
    fn descr(self) -> String {
        let order = |order: ByteOrder| if order == ByteOrder::Little { '<' } else { '>' };
        match self {
            Self::F4(o) => format!("{}f4", order(o)),
            Self::F8(o) => format!("{}f8", order(o)),
            Self::U1 => "|u1".into(),
            Self::U2(o) => format!("{}u2", order(o)),
        }
    }

    /// Decodes `data`, whose length is a multiple of [`Dtype::size`], into `f32` values (`f8`
    /// values beyond the `f32` range become infinite, which the grid then refuses).
    fn decode(self, data: &[u8]) -> Vec<f32> {
        fn convert<const N: usize>(data: &[u8], f: impl Fn([u8; N]) -> f32) -> Vec<f32> {
            data.chunks_exact(N)
                .map(|chunk| {
                    let mut raw = [0u8; N];
                    raw.copy_from_slice(chunk);
                    f(raw)
                })
                .collect()
        }
        let little = |order: ByteOrder| order == ByteOrder::Little;
        match self {
            Self::F4(o) if little(o) => convert(data, f32::from_le_bytes),
            Self::F4(_) => convert(data, f32::from_be_bytes),
            Self::F8(o) if little(o) => convert(data, |b| f64::from_le_bytes(b) as f32),
            Self::F8(_) => convert(data, |b| f64::from_be_bytes(b) as f32),
            Self::U1 => data.iter().map(|&b| f32::from(b)).collect(),
            Self::U2(o) if little(o) => convert(data, |b| f32::from(u16::from_le_bytes(b))),
            Self::U2(_) => convert(data, |b| f32::from(u16::from_be_bytes(b))),
        }
    }
}

/// The parsed header dict.
#[derive(Debug)]
struct Header {
    dtype: Dtype,
    fortran_order: bool,
    shape: Vec<u64>,
}

/// The keys of the header dict.
#[derive(Clone, Copy, Debug)]
enum Key {
    Descr,
    FortranOrder,
    Shape,
}

/// A value in the header dict.
#[derive(Debug)]
enum Value {
    Str(String),
    Bool(bool),
    Tuple(Vec<u64>),
}

impl Value {
    fn kind(&self) -> &'static str {
        match self {
            Self::Str(_) => "a string",
            Self::Bool(_) => "a boolean",
            Self::Tuple(_) => "a tuple",
        }
    }
}

impl Header {
    /// Parses the header dict; `base` is the file offset of its first byte, so that errors give
    /// file offsets.
    fn parse(text: &[u8], base: usize) -> Result<Self, String> {
        let mut parser = DictParser { text, pos: 0, base };
        let mut descr = None;
        let mut fortran_order = None;
        let mut shape = None;
        parser.expect(b'{')?;
        loop {
            if parser.peek() == Some(b'}') {
                parser.pos += 1;
                break;
            }
            let key_offset = parser.token_offset();
            let key = parser.string()?;
            let slot = match key.as_str() {
                "descr" => Key::Descr,
                "fortran_order" => Key::FortranOrder,
                "shape" => Key::Shape,
                _ => {
                    return Err(format!(
                        "unexpected header key '{key}' at byte {key_offset} (a .npy header has \
                         exactly 'descr', 'fortran_order' and 'shape')"
                    ));
                }
            };
            parser.expect(b':')?;
            let value_offset = parser.token_offset();
            let value = parser.value()?;
            let wrong_type = |expected: &str| {
                format!(
                    "header key '{key}' at byte {value_offset} should be {expected}, found {}",
                    value.kind()
                )
            };
            let slot_filled = match slot {
                Key::Descr => match &value {
                    Value::Str(s) => descr
                        .replace(
                            Dtype::parse(s).map_err(|e| format!("{e} at byte {value_offset}"))?,
                        )
                        .is_some(),
                    _ => return Err(wrong_type("a string")),
                },
                Key::FortranOrder => match value {
                    Value::Bool(b) => fortran_order.replace(b).is_some(),
                    _ => return Err(wrong_type("True or False")),
                },
                Key::Shape => match value {
                    Value::Tuple(t) => shape.replace(t).is_some(),
                    _ => return Err(wrong_type("a tuple of integers")),
                },
            };
            if slot_filled {
                return Err(format!("header key '{key}' repeated at byte {key_offset}"));
            }
            // Items are separated by commas; a trailing comma before '}' is allowed.
            match parser.peek() {
                Some(b',') => parser.pos += 1,
                Some(b'}') => {}
                _ => return Err(parser.unexpected("',' or '}'")),
            }
        }
        parser.skip_whitespace();
        if parser.pos != text.len() {
            return Err(format!(
                "unexpected byte 0x{:02x} after the header dict at byte {}",
                text[parser.pos],
                parser.offset()
            ));
        }
        let end = base + text.len();
        let missing = |key: &str| format!("header (ending at byte {end}) has no '{key}' key");
        Ok(Self {
            dtype: descr.ok_or_else(|| missing("descr"))?,
            fortran_order: fortran_order.ok_or_else(|| missing("fortran_order"))?,
            shape: shape.ok_or_else(|| missing("shape"))?,
        })
    }
}

/// A recursive-descent parser for the small subset of Python literals a `.npy` header uses.
struct DictParser<'a> {
    text: &'a [u8],
    pos: usize,
    base: usize,
}

impl DictParser<'_> {
    /// File offset of the current position.
    fn offset(&self) -> usize {
        self.base + self.pos
    }

    /// File offset of the next non-blank byte.
    fn token_offset(&mut self) -> usize {
        self.skip_whitespace();
        self.offset()
    }

    fn skip_whitespace(&mut self) {
        while let Some(b' ' | b'\t' | b'\n' | b'\r') = self.text.get(self.pos) {
            self.pos += 1;
        }
    }

    /// The next non-blank byte, without consuming it.
    fn peek(&mut self) -> Option<u8> {
        self.skip_whitespace();
        self.text.get(self.pos).copied()
    }

    fn unexpected(&self, expected: &str) -> String {
        match self.text.get(self.pos) {
            Some(&byte) if byte.is_ascii_graphic() => format!(
                "malformed header: expected {expected} at byte {}, found '{}'",
                self.offset(),
                char::from(byte)
            ),
            Some(&byte) => format!(
                "malformed header: expected {expected} at byte {}, found byte 0x{byte:02x}",
                self.offset()
            ),
            None => format!(
                "malformed header: expected {expected} at byte {}, found the end of the header",
                self.offset()
            ),
        }
    }

    fn expect(&mut self, byte: u8) -> Result<(), String> {
        if self.peek() == Some(byte) {
            self.pos += 1;
            Ok(())
        } else {
            Err(self.unexpected(&format!("'{}'", char::from(byte))))
        }
    }

    /// A quoted string, `'...'` or `"..."`; a backslash takes the next byte literally.
    fn string(&mut self) -> Result<String, String> {
        let quote = match self.peek() {
            Some(quote @ (b'\'' | b'"')) => quote,
            _ => return Err(self.unexpected("a quoted string")),
        };
        let start_offset = self.offset();
        self.pos += 1;
        let mut content = Vec::new();
        loop {
            match self.text.get(self.pos) {
                None => {
                    return Err(format!(
                        "malformed header: the string opened at byte {start_offset} is not closed"
                    ));
                }
                Some(&b) if b == quote => {
                    self.pos += 1;
                    return Ok(String::from_utf8_lossy(&content).into_owned());
                }
                Some(b'\\') => {
                    if let Some(&next) = self.text.get(self.pos + 1) {
                        content.push(next);
                    }
                    self.pos += 2;
                }
                Some(&b) => {
                    content.push(b);
                    self.pos += 1;
                }
            }
        }
    }

    /// A string, `True`, `False`, or a tuple (or list) of non-negative integers.
    fn value(&mut self) -> Result<Value, String> {
        match self.peek() {
            Some(b'\'' | b'"') => self.string().map(Value::Str),
            Some(open @ (b'(' | b'[')) => {
                self.pos += 1;
                let close = if open == b'(' { b')' } else { b']' };
                let mut items = Vec::new();
                loop {
                    if self.peek() == Some(close) {
                        self.pos += 1;
                        return Ok(Value::Tuple(items));
                    }
                    items.push(self.integer()?);
                    match self.peek() {
                        Some(b',') => self.pos += 1,
                        Some(b) if b == close => {}
                        _ => {
                            return Err(self.unexpected(&format!("',' or '{}'", char::from(close))));
                        }
                    }
                }
            }
            _ => {
                for (word, value) in [("True", true), ("False", false)] {
                    if self.text[self.pos..].starts_with(word.as_bytes()) {
                        self.pos += word.len();
                        return Ok(Value::Bool(value));
                    }
                }
                Err(self.unexpected("a string, True, False or a tuple"))
            }
        }
    }

    /// A non-negative decimal integer (Python 2's `L` suffix allowed).
    fn integer(&mut self) -> Result<u64, String> {
        let offset = self.token_offset();
        if self.peek() == Some(b'-') {
            return Err(format!(
                "negative dimension in the shape at byte {offset}; dimensions must be positive"
            ));
        }
        let start = self.pos;
        let mut value = 0u64;
        while let Some(&digit @ b'0'..=b'9') = self.text.get(self.pos) {
            value = value
                .checked_mul(10)
                .and_then(|v| v.checked_add(u64::from(digit - b'0')))
                .ok_or_else(|| format!("dimension too large in the shape at byte {offset}"))?;
            self.pos += 1;
        }
        if self.pos == start {
            return Err(self.unexpected("an integer"));
        }
        if let Some(b'L' | b'l') = self.text.get(self.pos) {
            self.pos += 1;
        }
        Ok(value)
    }
}
