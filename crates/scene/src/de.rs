//! Reading cloudfit's JSON files with serde: the text, the value types the file structs are made
//! of, and errors that name the file, the key path and the problem.
//!
//! The file structs (in `scene` and `params`) derive `Deserialize` with `deny_unknown_fields`,
//! so serde refuses an unknown key and a key given twice. [`from_json`] runs them under
//! `serde_path_to_error` and turns serde's error into a [`SceneError`] naming the value's path
//! (`camera.fov_y_deg`, `volume.voxel_size[1]`). The value types here say in their
//! `expecting` what a value must be, so a wrong type reads "expected a number, found a string".
//! Ranges are checked after parsing, by the modules that own the files.

use std::fmt;
use std::marker::PhantomData;
use std::path::Path;

use glam::DVec3;
use serde::de::{
    self, DeserializeOwned, Deserializer, IgnoredAny, MapAccess, SeqAccess, Visitor,
    value::MapAccessDeserializer,
};
use serde::{Deserialize, de::Error as _};
use serde_path_to_error::Segment;

use crate::SceneError;

/// Largest JSON file read (scene and params files are a few hundred bytes).
pub(crate) const MAX_JSON_BYTES: u64 = 16 << 20;

/// The UTF-8 byte order mark that some Windows editors write at the start of a text file.
const UTF8_BOM: char = '\u{feff}';

/// Parses JSON text into the file struct `T` (an object at the top level); errors name `path`.
///
/// One UTF-8 byte order mark at the start is skipped (JSON forbids it, RFC 8259 section 8.1, but
/// lets a parser ignore it, and editors write it unseen); line and column numbers count from
/// after it.
pub(crate) fn from_json<T: DeserializeOwned>(text: &str, path: &Path) -> Result<T, SceneError> {
    let text = text.strip_prefix(UTF8_BOM).unwrap_or(text);
    let mut deserializer = serde_json::Deserializer::from_str(text);
    let Object(value) = serde_path_to_error::deserialize(&mut deserializer)
        .map_err(|error| scene_error(error, path))?;
    // Anything but white space after the top-level object is an error too.
    deserializer.end().map_err(|error| SceneError::Json {
        path: path.to_path_buf(),
        error,
    })?;
    Ok(value)
}

/// Reads a JSON file of at most [`MAX_JSON_BYTES`] into a string.
///
/// # Errors
/// [`SceneError::Io`] when the file cannot be read; [`SceneError::InvalidValue`] naming the file
/// when it is over the size limit, UTF-16 text, or not UTF-8 (with the byte offset of the first
/// bad byte).
pub(crate) fn read_text(path: &Path) -> Result<String, SceneError> {
    use std::io::Read;
    let file = std::fs::File::open(path).map_err(|error| SceneError::io(path, error))?;
    let mut bytes = Vec::new();
    // Read one byte past the limit to tell a file at the limit from a longer one.
    file.take(MAX_JSON_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|error| SceneError::io(path, error))?;
    let whole_file = |message: String| SceneError::InvalidValue {
        path: path.to_path_buf(),
        field: String::new(),
        message,
    };
    if bytes.len() as u64 > MAX_JSON_BYTES {
        return Err(whole_file(format!(
            "the file is larger than {} MiB; this is not a cloudfit JSON file",
            MAX_JSON_BYTES >> 20
        )));
    }
    if bytes.starts_with(&[0xFF, 0xFE]) || bytes.starts_with(&[0xFE, 0xFF]) {
        return Err(whole_file(
            "the file is UTF-16 text (it starts with a UTF-16 byte order mark); save it as UTF-8"
                .to_string(),
        ));
    }
    String::from_utf8(bytes).map_err(|error| {
        let at = error.utf8_error().valid_up_to();
        let byte = error.as_bytes()[at];
        whole_file(format!(
            "the file is not UTF-8 text: byte 0x{byte:02X} at byte {at} does not start a valid \
             UTF-8 character; save it as UTF-8"
        ))
    })
}

/// Turns serde's error into one naming the file, the key path and the problem.
///
/// Syntax errors keep serde_json's message with its line and column. A data error is read from
/// the message serde writes for it (`unknown field`, `missing field`, `duplicate field`,
/// `invalid type`: the wording of `serde::de::Error`'s provided methods, which the unit tests
/// below pin); any other data error is a value's own message.
fn scene_error(error: serde_path_to_error::Error<serde_json::Error>, file: &Path) -> SceneError {
    let segments: Vec<Segment> = error.path().iter().cloned().collect();
    let inner = error.into_inner();
    if !inner.is_data() {
        return SceneError::Json {
            path: file.to_path_buf(),
            error: inner,
        };
    }
    let full = inner.to_string();
    let position = format!(" at line {} column {}", inner.line(), inner.column());
    let message = full.strip_suffix(&position).unwrap_or(&full);
    let path = file.to_path_buf();
    let place = dotted(&segments);
    if let Some((key, expected)) = unknown_field(message) {
        // The path ends at the unknown key itself; the place is the object holding it.
        let holder = match segments.split_last() {
            Some((Segment::Map { key: last }, parent)) if *last == key => dotted(parent),
            _ => place,
        };
        return SceneError::UnknownKey {
            path,
            key,
            place: holder,
            expected,
        };
    }
    if let Some(key) = backticked(message, "missing field `") {
        return SceneError::MissingKey { path, key, place };
    }
    if let Some(key) = backticked(message, "duplicate field `") {
        return SceneError::DuplicateKey {
            path,
            key,
            place,
            line: inner.line(),
            column: inner.column(),
        };
    }
    let field = if place.is_empty() {
        "(top level)".to_string()
    } else {
        place
    };
    SceneError::InvalidValue {
        path,
        field,
        message: invalid_type(message).unwrap_or_else(|| message.to_string()),
    }
}

/// A value's path as the errors write it: keys joined by dots, indices in brackets.
fn dotted(segments: &[Segment]) -> String {
    let mut out = String::new();
    for segment in segments {
        match segment {
            Segment::Seq { index } => out.push_str(&format!("[{index}]")),
            Segment::Map { key } | Segment::Enum { variant: key } => {
                if !out.is_empty() {
                    out.push('.');
                }
                out.push_str(key);
            }
            _ => out.push_str(if out.is_empty() { "?" } else { ".?" }),
        }
    }
    out
}

/// The name in `` prefix`name` `` (the whole rest of the message).
fn backticked(message: &str, prefix: &str) -> Option<String> {
    Some(message.strip_prefix(prefix)?.strip_suffix('`')?.to_string())
}

/// The key and the allowed keys of serde's ``unknown field `k`, expected one of `a`, `b` ``
/// (or ``expected `a` ``, ``expected `a` or `b` ``, ``there are no fields``).
fn unknown_field(message: &str) -> Option<(String, Vec<String>)> {
    let rest = message.strip_prefix("unknown field `")?;
    // The key may hold anything, the allowed names (Rust identifiers) no backtick: split at the
    // last separator.
    let (key, allowed) = match rest.rfind("`, expected ") {
        Some(at) => (&rest[..at], &rest[at + "`, expected ".len()..]),
        None => (rest.strip_suffix("`, there are no fields")?, ""),
    };
    let expected = allowed
        .split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect();
    Some((key.to_string(), expected))
}

/// serde's `invalid type: <what>, expected <what>` as `expected <what>, found <kind>`, in JSON's
/// words (an array, an object) rather than serde's (a sequence, a map).
fn invalid_type(message: &str) -> Option<String> {
    let rest = message.strip_prefix("invalid type: ")?;
    // The found value may be a string holding anything, the expectation is ours: split at the
    // last separator.
    let at = rest.rfind(", expected ")?;
    let (found, expected) = (&rest[..at], &rest[at + ", expected ".len()..]);
    let kind = match found.split(' ').next().unwrap_or_default() {
        "null" => "null",
        "boolean" => "a boolean",
        "integer" | "floating" => "a number",
        "string" => "a string",
        "sequence" => "an array",
        "map" => "an object",
        _ => found,
    };
    Some(format!("expected {expected}, found {kind}"))
}

/// For optional fields: `null` is a value of the wrong type, not a stand-in for a missing key
/// (use with `#[serde(default, deserialize_with = "present")]`).
pub(crate) fn present<'de, D, T>(deserializer: D) -> Result<Option<T>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    T::deserialize(deserializer).map(Some)
}

/// A JSON object read into the derived struct `T`.
///
/// Derived structs also accept an array of their fields in order; a cloudfit file never means
/// that, so an object is asked for and anything else is "expected an object".
pub(crate) struct Object<T>(pub(crate) T);

impl<'de, T: Deserialize<'de>> Deserialize<'de> for Object<T> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct ObjectVisitor<T>(PhantomData<T>);
        impl<'de, T: Deserialize<'de>> Visitor<'de> for ObjectVisitor<T> {
            type Value = T;
            fn expecting(&self, formatter: &mut fmt::Formatter) -> fmt::Result {
                formatter.write_str("an object")
            }
            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<T, A::Error> {
                T::deserialize(MapAccessDeserializer::new(map))
            }
        }
        deserializer
            .deserialize_map(ObjectVisitor(PhantomData))
            .map(Object)
    }
}

/// A finite JSON number, integer or not.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Number(pub(crate) f64);

impl<'de> Deserialize<'de> for Number {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer
            .deserialize_f64(NumberVisitor("a number"))
            .map(Number)
    }
}

/// Accepts any JSON number; the text says what the value is in a wrong-type error.
struct NumberVisitor(&'static str);

impl Visitor<'_> for NumberVisitor {
    type Value = f64;
    fn expecting(&self, formatter: &mut fmt::Formatter) -> fmt::Result {
        formatter.write_str(self.0)
    }
    fn visit_f64<E: de::Error>(self, value: f64) -> Result<f64, E> {
        // serde_json refuses numbers beyond f64's range; this keeps other sources honest.
        if value.is_finite() {
            Ok(value)
        } else {
            Err(E::custom(format!("{value} is not finite")))
        }
    }
    fn visit_i64<E: de::Error>(self, value: i64) -> Result<f64, E> {
        Ok(value as f64)
    }
    fn visit_u64<E: de::Error>(self, value: u64) -> Result<f64, E> {
        Ok(value as f64)
    }
}

/// A JSON number meant to be whole (a pixel count): `640` or `640.0`; whether it is whole and in
/// range is checked after parsing.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Count(pub(crate) f64);

impl<'de> Deserialize<'de> for Count {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer
            .deserialize_f64(NumberVisitor("a whole number"))
            .map(Count)
    }
}

/// An array of exactly three finite numbers: a point, a direction or a linear RGB colour.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Triple(pub(crate) [f64; 3]);

impl<'de> Deserialize<'de> for Triple {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct TripleVisitor;
        impl<'de> Visitor<'de> for TripleVisitor {
            type Value = [f64; 3];
            fn expecting(&self, formatter: &mut fmt::Formatter) -> fmt::Result {
                formatter.write_str("an array of 3 numbers")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<[f64; 3], A::Error> {
                triple_from_seq(seq)
            }
        }
        deserializer.deserialize_seq(TripleVisitor).map(Triple)
    }
}

/// Reads three numbers from an array, counting the values of an array of another length.
fn triple_from_seq<'de, A: SeqAccess<'de>>(mut seq: A) -> Result<[f64; 3], A::Error> {
    let mut values = [0.0; 3];
    let mut count = 0;
    while count < 3 {
        let Some(Number(value)) = seq.next_element()? else {
            break;
        };
        values[count] = value;
        count += 1;
    }
    while seq.next_element::<IgnoredAny>()?.is_some() {
        count += 1;
    }
    if count != 3 {
        return Err(A::Error::custom(format!(
            "expected an array of 3 numbers, found {count} values"
        )));
    }
    Ok(values)
}

/// A voxel size as written: one number for all three axes, or one per axis.
#[derive(Clone, Copy, Debug)]
pub(crate) enum VoxelSize {
    /// `h`: the same edge on every axis.
    Uniform(f64),
    /// `[hx, hy, hz]`.
    PerAxis([f64; 3]),
}

impl<'de> Deserialize<'de> for VoxelSize {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct VoxelSizeVisitor;
        impl<'de> Visitor<'de> for VoxelSizeVisitor {
            type Value = VoxelSize;
            fn expecting(&self, formatter: &mut fmt::Formatter) -> fmt::Result {
                formatter.write_str("a number or an array of 3 numbers")
            }
            fn visit_f64<E: de::Error>(self, value: f64) -> Result<VoxelSize, E> {
                NumberVisitor("").visit_f64(value).map(VoxelSize::Uniform)
            }
            fn visit_i64<E: de::Error>(self, value: i64) -> Result<VoxelSize, E> {
                Ok(VoxelSize::Uniform(value as f64))
            }
            fn visit_u64<E: de::Error>(self, value: u64) -> Result<VoxelSize, E> {
                Ok(VoxelSize::Uniform(value as f64))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<VoxelSize, A::Error> {
                triple_from_seq(seq).map(VoxelSize::PerAxis)
            }
        }
        deserializer.deserialize_any(VoxelSizeVisitor)
    }
}

/// Range checks after parsing, with errors that name the file and the value's path.
pub(crate) struct Check<'a> {
    /// The file, named in errors.
    pub(crate) file: &'a Path,
}

impl Check<'_> {
    /// A [`SceneError::InvalidValue`] for `field`.
    pub(crate) fn invalid(&self, field: &str, message: impl Into<String>) -> SceneError {
        SceneError::InvalidValue {
            path: self.file.to_path_buf(),
            field: field.to_string(),
            message: message.into(),
        }
    }

    /// A [`SceneError::MissingKey`] for `key` in the object `place`.
    pub(crate) fn missing(&self, key: &str, place: &str) -> SceneError {
        SceneError::MissingKey {
            path: self.file.to_path_buf(),
            key: key.to_string(),
            place: place.to_string(),
        }
    }

    /// `number`, which must be `>= 0`.
    pub(crate) fn non_negative(&self, field: &str, number: f64) -> Result<f64, SceneError> {
        if number < 0.0 {
            return Err(self.invalid(field, format!("{number} must be >= 0")));
        }
        Ok(number)
    }

    /// `number`, which must be `> 0`.
    pub(crate) fn positive(&self, field: &str, number: f64) -> Result<f64, SceneError> {
        if number <= 0.0 {
            return Err(self.invalid(field, format!("{number} must be > 0")));
        }
        Ok(number)
    }

    /// `text`, which must not be empty.
    pub(crate) fn non_empty(&self, field: &str, text: String) -> Result<String, SceneError> {
        if text.is_empty() {
            return Err(self.invalid(field, "the string is empty"));
        }
        Ok(text)
    }

    /// A linear RGB colour: every channel `>= 0`.
    pub(crate) fn rgb(&self, field: &str, Triple(rgb): Triple) -> Result<[f64; 3], SceneError> {
        if let Some(channel) = rgb.iter().position(|&c| c < 0.0) {
            return Err(self.invalid(
                &format!("{field}[{channel}]"),
                format!("{} must be >= 0 (a linear RGB radiance)", rgb[channel]),
            ));
        }
        Ok(rgb)
    }

    /// A direction: not zero, returned normalised.
    pub(crate) fn direction(
        &self,
        field: &str,
        Triple(vector): Triple,
    ) -> Result<DVec3, SceneError> {
        let vector = DVec3::from_array(vector);
        let length = vector.length();
        if !(length.is_finite() && length > 0.0) {
            return Err(self.invalid(
                field,
                format!("{vector} has no usable length; a direction must be non-zero"),
            ));
        }
        // A vector already of unit length (up to rounding) is kept as it is, so that normalising
        // is idempotent and a written direction reads back bit for bit.
        if (length - 1.0).abs() <= 4.0 * f64::EPSILON {
            return Ok(vector);
        }
        Ok(vector / length)
    }
}

#[cfg(test)]
mod tests {
    //! serde's wording of the errors that [`scene_error`] reads: a serde release that changed it
    //! would fail here rather than give a worse message.

    use super::*;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)] // Only parsed, to provoke serde's errors.
    struct Two {
        alpha: Number,
        #[serde(default, deserialize_with = "present")]
        beta: Option<Triple>,
    }

    fn message(text: &str) -> String {
        from_json::<Two>(text, Path::new("f.json"))
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn serde_messages_are_read_into_keys_and_paths() {
        assert_eq!(
            message(r#"{"alpha": 1, "gamma": 2}"#),
            "f.json: unknown key \"gamma\" at the top level (expected one of: alpha, beta)"
        );
        assert_eq!(
            message(r#"{"beta": [1, 2, 3]}"#),
            "f.json: missing key \"alpha\" at the top level"
        );
        assert_eq!(
            message("{\"alpha\": 1,\n \"alpha\": 2}"),
            "f.json: duplicate key \"alpha\" at the top level (line 2, column 8)"
        );
        assert_eq!(
            message(r#"{"alpha": "a, expected x"}"#),
            "f.json: \"alpha\": expected a number, found a string"
        );
        assert_eq!(
            message(r#"{"alpha": 1, "beta": null}"#),
            "f.json: \"beta\": expected an array of 3 numbers, found null"
        );
        assert_eq!(
            message(r#"{"alpha": 1, "beta": [1, {}, 3]}"#),
            "f.json: \"beta[1]\": expected a number, found an object"
        );
        assert_eq!(
            message("[]"),
            "f.json: \"(top level)\": expected an object, found an array"
        );
    }

    #[test]
    fn unknown_field_lists_of_every_length_are_read() {
        let read = |m: &str| unknown_field(m).unwrap();
        assert_eq!(
            read("unknown field `a`b`, expected `x`"),
            ("a`b".into(), vec!["x".into()])
        );
        assert_eq!(
            read("unknown field `k`, expected `x` or `y`"),
            ("k".into(), vec!["x".into(), "y".into()])
        );
        assert_eq!(
            read("unknown field `k`, there are no fields"),
            ("k".into(), vec![])
        );
    }
}
