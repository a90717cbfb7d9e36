//! A strict JSON tree and the typed readers that turn it into values with file-naming errors.
//!
//! serde's derive would give errors without the place of an unknown key and accepts a key twice
//! (the last wins); these readers name the dotted path of every value and refuse duplicates.

use std::fmt;
use std::path::{Path, PathBuf};

use glam::DVec3;
use serde::de::{self, Deserialize, Deserializer, MapAccess, SeqAccess, Visitor};

use crate::SceneError;

/// Largest JSON file read (scene and params files are a few hundred bytes).
pub(crate) const MAX_JSON_BYTES: u64 = 16 << 20;

/// A parsed JSON value that keeps object keys in file order and has refused duplicate keys.
#[derive(Debug)]
pub(crate) enum Json {
    Null,
    Bool,
    Number(f64),
    /// An integer as written, kept exactly for integer fields.
    Integer(i128),
    String(String),
    Array(Vec<Json>),
    Object(Vec<(String, Json)>),
}

impl Json {
    pub(crate) fn kind(&self) -> &'static str {
        match self {
            Json::Null => "null",
            Json::Bool => "a boolean",
            Json::Number(_) | Json::Integer(_) => "a number",
            Json::String(_) => "a string",
            Json::Array(_) => "an array",
            Json::Object(_) => "an object",
        }
    }

    fn as_f64(&self) -> Option<f64> {
        match *self {
            Json::Number(value) => Some(value),
            Json::Integer(value) => Some(value as f64),
            _ => None,
        }
    }
}

impl<'de> Deserialize<'de> for Json {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_any(JsonVisitor)
    }
}

struct JsonVisitor;

impl<'de> Visitor<'de> for JsonVisitor {
    type Value = Json;

    fn expecting(&self, formatter: &mut fmt::Formatter) -> fmt::Result {
        formatter.write_str("a JSON value")
    }

    fn visit_unit<E: de::Error>(self) -> Result<Json, E> {
        Ok(Json::Null)
    }

    fn visit_none<E: de::Error>(self) -> Result<Json, E> {
        Ok(Json::Null)
    }

    fn visit_bool<E: de::Error>(self, _value: bool) -> Result<Json, E> {
        Ok(Json::Bool)
    }

    fn visit_i64<E: de::Error>(self, value: i64) -> Result<Json, E> {
        Ok(Json::Integer(i128::from(value)))
    }

    fn visit_u64<E: de::Error>(self, value: u64) -> Result<Json, E> {
        Ok(Json::Integer(i128::from(value)))
    }

    fn visit_f64<E: de::Error>(self, value: f64) -> Result<Json, E> {
        Ok(Json::Number(value))
    }

    fn visit_str<E: de::Error>(self, value: &str) -> Result<Json, E> {
        Ok(Json::String(value.to_string()))
    }

    fn visit_string<E: de::Error>(self, value: String) -> Result<Json, E> {
        Ok(Json::String(value))
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Json, A::Error> {
        let mut items = Vec::new();
        while let Some(item) = seq.next_element()? {
            items.push(item);
        }
        Ok(Json::Array(items))
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Json, A::Error> {
        let mut entries: Vec<(String, Json)> = Vec::new();
        while let Some(key) = map.next_key::<String>()? {
            // Objects here hold a handful of keys: a linear scan is the cheapest check.
            if entries.iter().any(|(seen, _)| *seen == key) {
                return Err(de::Error::custom(format!("duplicate key \"{key}\"")));
            }
            let value = map.next_value()?;
            entries.push((key, value));
        }
        Ok(Json::Object(entries))
    }
}

/// The UTF-8 byte order mark that some Windows editors write at the start of a text file.
const UTF8_BOM: char = '\u{feff}';

/// Parses JSON text strictly (see the module docs); errors name `path` and the line and column.
///
/// One UTF-8 byte order mark at the start is skipped (JSON forbids it, RFC 8259 section 8.1, but
/// lets a parser ignore it, and editors write it unseen); line and column numbers count from
/// after it.
pub(crate) fn parse(text: &str, path: &Path) -> Result<Json, SceneError> {
    let text = text.strip_prefix(UTF8_BOM).unwrap_or(text);
    serde_json::from_str(text).map_err(|error| SceneError::Json {
        path: path.to_path_buf(),
        error,
    })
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

/// The file a value came from, for errors.
pub(crate) struct Source<'a> {
    pub(crate) path: &'a Path,
}

impl Source<'_> {
    pub(crate) fn invalid(&self, field: &str, message: impl Into<String>) -> SceneError {
        SceneError::InvalidValue {
            path: self.path.to_path_buf(),
            field: field.to_string(),
            message: message.into(),
        }
    }

    fn wrong_type(&self, field: &str, expected: &str, found: &Json) -> SceneError {
        self.invalid(
            field,
            format!("expected {expected}, found {}", found.kind()),
        )
    }

    /// The entries of `value`, an object whose keys must all be in `allowed`.
    pub(crate) fn object<'j>(
        &self,
        value: &'j Json,
        place: &str,
        allowed: &[&'static str],
    ) -> Result<Object<'j>, SceneError> {
        let Json::Object(entries) = value else {
            let field = if place.is_empty() {
                "(top level)"
            } else {
                place
            };
            return Err(self.wrong_type(field, "an object", value));
        };
        if let Some((key, _)) = entries
            .iter()
            .find(|(key, _)| !allowed.contains(&key.as_str()))
        {
            return Err(SceneError::UnknownKey {
                path: self.path.to_path_buf(),
                key: key.clone(),
                place: place.to_string(),
                expected: allowed.to_vec(),
            });
        }
        Ok(Object {
            path: self.path.to_path_buf(),
            place: place.to_string(),
            entries,
        })
    }

    /// A finite number.
    pub(crate) fn number(&self, field: &str, value: &Json) -> Result<f64, SceneError> {
        let number = value
            .as_f64()
            .ok_or_else(|| self.wrong_type(field, "a number", value))?;
        if !number.is_finite() {
            return Err(self.invalid(field, format!("{number} is not finite")));
        }
        Ok(number)
    }

    /// A finite number `>= 0`.
    pub(crate) fn non_negative(&self, field: &str, value: &Json) -> Result<f64, SceneError> {
        let number = self.number(field, value)?;
        if number < 0.0 {
            return Err(self.invalid(field, format!("{number} must be >= 0")));
        }
        Ok(number)
    }

    /// A finite number `> 0`.
    pub(crate) fn positive(&self, field: &str, value: &Json) -> Result<f64, SceneError> {
        let number = self.number(field, value)?;
        if number <= 0.0 {
            return Err(self.invalid(field, format!("{number} must be > 0")));
        }
        Ok(number)
    }

    /// A whole number `>= 1` (`640` or `640.0`).
    pub(crate) fn positive_integer(&self, field: &str, value: &Json) -> Result<usize, SceneError> {
        let integer = match *value {
            Json::Integer(integer) => integer,
            Json::Number(number) if number.is_finite() && number.fract() == 0.0 => {
                // Saturate: a value this large fails the range check below either way.
                number.clamp(-1e30, 1e30) as i128
            }
            Json::Number(number) => {
                return Err(self.invalid(field, format!("{number} is not a whole number")));
            }
            _ => return Err(self.wrong_type(field, "a whole number", value)),
        };
        if integer < 1 {
            return Err(self.invalid(field, format!("{integer} must be >= 1")));
        }
        usize::try_from(integer).map_err(|_| self.invalid(field, format!("{integer} is too large")))
    }

    /// A non-empty string.
    pub(crate) fn string<'j>(&self, field: &str, value: &'j Json) -> Result<&'j str, SceneError> {
        match value {
            Json::String(text) if !text.is_empty() => Ok(text),
            Json::String(_) => Err(self.invalid(field, "the string is empty")),
            _ => Err(self.wrong_type(field, "a string", value)),
        }
    }

    /// An array of exactly three finite numbers.
    pub(crate) fn triple(&self, field: &str, value: &Json) -> Result<[f64; 3], SceneError> {
        let expected = "an array of 3 numbers";
        let Json::Array(items) = value else {
            return Err(self.wrong_type(field, expected, value));
        };
        if items.len() != 3 {
            return Err(self.invalid(
                field,
                format!("expected {expected}, found {} values", items.len()),
            ));
        }
        let mut out = [0.0; 3];
        for (axis, item) in items.iter().enumerate() {
            out[axis] = self.number(&format!("{field}[{axis}]"), item)?;
        }
        Ok(out)
    }

    /// A point or vector: three finite numbers.
    pub(crate) fn vec3(&self, field: &str, value: &Json) -> Result<DVec3, SceneError> {
        self.triple(field, value).map(DVec3::from_array)
    }

    /// A direction: three finite numbers, not all zero, returned normalised.
    pub(crate) fn direction(&self, field: &str, value: &Json) -> Result<DVec3, SceneError> {
        let vector = self.vec3(field, value)?;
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

    /// A linear RGB colour: three finite numbers `>= 0`.
    pub(crate) fn rgb(&self, field: &str, value: &Json) -> Result<[f64; 3], SceneError> {
        let rgb = self.triple(field, value)?;
        if let Some(channel) = rgb.iter().position(|&c| c < 0.0) {
            return Err(self.invalid(
                &format!("{field}[{channel}]"),
                format!("{} must be >= 0 (a linear RGB radiance)", rgb[channel]),
            ));
        }
        Ok(rgb)
    }
}

/// The entries of one JSON object whose keys were checked.
pub(crate) struct Object<'j> {
    path: PathBuf,
    place: String,
    entries: &'j [(String, Json)],
}

impl<'j> Object<'j> {
    /// The value of `key`, if present.
    pub(crate) fn get(&self, key: &str) -> Option<&'j Json> {
        self.entries.iter().find(|(k, _)| k == key).map(|(_, v)| v)
    }

    /// The value of `key`, which must be present.
    pub(crate) fn required(&self, key: &str) -> Result<&'j Json, SceneError> {
        self.get(key).ok_or_else(|| SceneError::MissingKey {
            path: self.path.clone(),
            key: key.to_string(),
            place: self.place.clone(),
        })
    }

    /// The dotted path of `key` in this object.
    pub(crate) fn field(&self, key: &str) -> String {
        if self.place.is_empty() {
            key.to_string()
        } else {
            format!("{}.{key}", self.place)
        }
    }
}
