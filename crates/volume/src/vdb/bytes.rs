//! A bounds-checked little-endian cursor over a byte slice, and the parse error it raises.

/// What went wrong and where: the byte offset from the start of the file.
#[derive(Debug)]
pub(crate) struct ParseError {
    pub(crate) offset: usize,
    pub(crate) message: String,
}

impl ParseError {
    pub(crate) fn new(offset: usize, message: impl Into<String>) -> Self {
        Self {
            offset,
            message: message.into(),
        }
    }
}

pub(crate) type ParseResult<T> = Result<T, ParseError>;

/// A read position inside `data[..end]`; every read checks the bytes it needs are there, so no
/// read can run past `end` or trust a length the data cannot hold.
#[derive(Clone)]
pub(crate) struct Cursor<'a> {
    data: &'a [u8],
    pos: usize,
    end: usize,
}

impl<'a> Cursor<'a> {
    /// A cursor over the whole of `data`, at its start.
    pub(crate) fn new(data: &'a [u8]) -> Self {
        Self {
            data,
            pos: 0,
            end: data.len(),
        }
    }

    /// A cursor over `data[start..end]` (offsets stay relative to the start of `data`).
    pub(crate) fn range(data: &'a [u8], start: usize, end: usize) -> ParseResult<Self> {
        if start > end || end > data.len() {
            return Err(ParseError::new(
                start.min(data.len()),
                format!(
                    "byte range {start}..{end} lies outside the {}-byte file",
                    data.len()
                ),
            ));
        }
        Ok(Self {
            data,
            pos: start,
            end,
        })
    }

    pub(crate) fn pos(&self) -> usize {
        self.pos
    }

    /// Moves to `pos`, which must lie inside the cursor's range.
    pub(crate) fn seek(&mut self, pos: usize) -> ParseResult<()> {
        if pos > self.end {
            return Err(self.error(format!(
                "position {pos} lies past the end of the data at {}",
                self.end
            )));
        }
        self.pos = pos;
        Ok(())
    }

    pub(crate) fn remaining(&self) -> usize {
        self.end - self.pos
    }

    /// An error at the current position.
    pub(crate) fn error(&self, message: impl Into<String>) -> ParseError {
        ParseError::new(self.pos, message)
    }

    /// The next `n` bytes.
    pub(crate) fn take(&mut self, n: usize, what: &str) -> ParseResult<&'a [u8]> {
        if n > self.remaining() {
            return Err(self.error(format!(
                "{what} needs {n} bytes but only {} remain",
                self.remaining()
            )));
        }
        let bytes = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(bytes)
    }

    /// `n` bytes, as a count that may come from an untrusted 64-bit field.
    pub(crate) fn take_u64(&mut self, n: u64, what: &str) -> ParseResult<&'a [u8]> {
        match usize::try_from(n) {
            Ok(n) => self.take(n, what),
            Err(_) => Err(self.error(format!("{what} claims {n} bytes"))),
        }
    }

    fn array<const N: usize>(&mut self, what: &str) -> ParseResult<[u8; N]> {
        let bytes = self.take(N, what)?;
        let mut out = [0u8; N];
        out.copy_from_slice(bytes);
        Ok(out)
    }

    pub(crate) fn u8(&mut self, what: &str) -> ParseResult<u8> {
        Ok(self.array::<1>(what)?[0])
    }

    pub(crate) fn u32(&mut self, what: &str) -> ParseResult<u32> {
        self.array(what).map(u32::from_le_bytes)
    }

    pub(crate) fn i32(&mut self, what: &str) -> ParseResult<i32> {
        self.array(what).map(i32::from_le_bytes)
    }

    pub(crate) fn i64(&mut self, what: &str) -> ParseResult<i64> {
        self.array(what).map(i64::from_le_bytes)
    }

    pub(crate) fn f64(&mut self, what: &str) -> ParseResult<f64> {
        self.array(what).map(f64::from_le_bytes)
    }

    /// Three little-endian f64 values.
    pub(crate) fn vec3d(&mut self, what: &str) -> ParseResult<[f64; 3]> {
        Ok([self.f64(what)?, self.f64(what)?, self.f64(what)?])
    }

    /// Three little-endian i32 values.
    pub(crate) fn coord(&mut self, what: &str) -> ParseResult<[i32; 3]> {
        Ok([self.i32(what)?, self.i32(what)?, self.i32(what)?])
    }

    /// OpenVDB's string: a u32 byte count, then the bytes (UTF-8 is not required; invalid
    /// sequences are replaced).
    pub(crate) fn string(&mut self, what: &str) -> ParseResult<String> {
        let start = self.pos;
        let len = self.u32(what)?;
        let bytes = self.take_u64(u64::from(len), what).map_err(|mut e| {
            e.offset = start;
            e
        })?;
        Ok(String::from_utf8_lossy(bytes).into_owned())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_little_endian_and_refuses_to_run_past_the_end() {
        let data = [1u8, 0, 0, 0, 0xff, 0xff, 0xff, 0xff, 7];
        let mut cursor = Cursor::new(&data);
        assert_eq!(cursor.u32("a").unwrap(), 1);
        assert_eq!(cursor.i32("b").unwrap(), -1);
        let error = cursor.u32("c").unwrap_err();
        assert_eq!(error.offset, 8);
        assert!(error.message.contains("c needs 4 bytes but only 1 remain"));
        assert_eq!(cursor.u8("d").unwrap(), 7);
    }

    #[test]
    fn a_string_longer_than_the_data_is_an_error_at_its_length_field() {
        let data = [0xff, 0xff, 0xff, 0x7f, b'a'];
        let error = Cursor::new(&data).string("name").unwrap_err();
        assert_eq!(error.offset, 0);
        assert!(error.message.contains("name"));
    }

    #[test]
    fn a_range_outside_the_data_is_refused() {
        let data = [0u8; 4];
        assert!(Cursor::range(&data, 2, 5).is_err());
        assert!(Cursor::range(&data, 3, 2).is_err());
        let mut inner = Cursor::range(&data, 1, 3).unwrap();
        assert_eq!(inner.pos(), 1);
        assert!(inner.take(3, "x").is_err());
        assert_eq!(inner.take(2, "x").unwrap().len(), 2);
    }
}
