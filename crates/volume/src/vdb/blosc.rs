//! A decoder of Blosc1 frames (c-blosc 1.x, frame format versions 1 and 2), as OpenVDB writes
//! them for its Blosc compression.
//!
//! A frame is a 16-byte header (format version, codec version, flags, type size, then u32
//! uncompressed size, block size and frame size), then either the raw bytes (the `memcpyed`
//! flag) or one u32 start offset per block followed by the blocks. A block is split into
//! `typesize` streams when the shuffle left its bytes grouped (unless the `dont_split` flag says
//! otherwise); each stream is an i32 size and the codec's bytes, stored raw when the size equals
//! the stream's uncompressed size. After decoding, a block is un-shuffled (byte or bit
//! shuffle). Codecs: BloscLZ, LZ4 (and LZ4HC) and zlib; Snappy and Zstd are reported as
//! unsupported.

use super::bytes::{ParseError, ParseResult};
use super::codec;

const HEADER_BYTES: usize = 16;
const FLAG_SHUFFLE: u8 = 0x1;
const FLAG_MEMCPYED: u8 = 0x2;
const FLAG_BITSHUFFLE: u8 = 0x4;
const FLAG_DONT_SPLIT: u8 = 0x10;
/// A block is split into streams only for type sizes up to this.
const MAX_SPLITS: usize = 16;
/// A block is split into streams only when it holds at least this many elements.
const MIN_SPLIT_ELEMENTS: usize = 128;

/// Decodes the frame `frame`, which must hold exactly `expected` bytes, appending them to
/// `out`. Error offsets are relative to the start of the frame.
pub(crate) fn decompress(frame: &[u8], expected: usize, out: &mut Vec<u8>) -> ParseResult<()> {
    if frame.len() < HEADER_BYTES {
        return Err(ParseError::new(
            0,
            format!(
                "Blosc frame of {} bytes is shorter than its 16-byte header",
                frame.len()
            ),
        ));
    }
    let version = frame[0];
    if !(1..=2).contains(&version) {
        return Err(ParseError::new(
            0,
            format!(
                "Blosc frame format version {version} is not supported (only Blosc1's 1 and 2)"
            ),
        ));
    }
    let flags = frame[2];
    let typesize = usize::from(frame[3]);
    let word = |at: usize| {
        u32::from_le_bytes([frame[at], frame[at + 1], frame[at + 2], frame[at + 3]]) as usize
    };
    let nbytes = word(4);
    let blocksize = word(8);
    let cbytes = word(12);
    if nbytes != expected {
        return Err(ParseError::new(
            4,
            format!("Blosc frame holds {nbytes} bytes where {expected} were expected"),
        ));
    }
    if cbytes < HEADER_BYTES || cbytes > frame.len() {
        return Err(ParseError::new(
            12,
            format!(
                "Blosc frame claims {cbytes} bytes but {} are stored",
                frame.len()
            ),
        ));
    }
    let frame = &frame[..cbytes];
    if flags & FLAG_MEMCPYED != 0 {
        let raw = frame
            .get(HEADER_BYTES..HEADER_BYTES + nbytes)
            .ok_or_else(|| {
                ParseError::new(
                    HEADER_BYTES,
                    format!("uncompressed Blosc frame is too short for its {nbytes} bytes"),
                )
            })?;
        out.extend_from_slice(raw);
        return Ok(());
    }
    if nbytes == 0 {
        return Ok(());
    }
    if typesize == 0 {
        return Err(ParseError::new(3, "Blosc frame has type size 0"));
    }
    if blocksize == 0 {
        return Err(ParseError::new(8, "Blosc frame has block size 0"));
    }
    let nblocks = nbytes.div_ceil(blocksize);
    let starts_end = nblocks
        .checked_mul(4)
        .and_then(|n| n.checked_add(HEADER_BYTES))
        .filter(|&end| end <= cbytes)
        .ok_or_else(|| {
            ParseError::new(
                HEADER_BYTES,
                format!("the offsets of the Blosc frame's {nblocks} blocks do not fit in it"),
            )
        })?;
    let leftover = nbytes % blocksize;
    let byte_shuffle = flags & FLAG_SHUFFLE != 0 && typesize > 1;
    let bit_shuffle = !byte_shuffle && flags & FLAG_BITSHUFFLE != 0;

    let first = out.len();
    out.resize(first + nbytes, 0);
    let dest = &mut out[first..];
    let mut shuffled = if byte_shuffle || bit_shuffle {
        vec![0u8; blocksize.min(nbytes)]
    } else {
        Vec::new()
    };
    for block in 0..nblocks {
        let last_partial = block == nblocks - 1 && leftover > 0;
        let bsize = if last_partial { leftover } else { blocksize };
        let start_at = HEADER_BYTES + 4 * block;
        let start = word(start_at);
        if start < starts_end || start >= cbytes {
            return Err(ParseError::new(
                start_at,
                format!("Blosc block {block} starts at {start}, outside the frame's data"),
            ));
        }
        let target = &mut dest[block * blocksize..block * blocksize + bsize];
        let split = split_count(flags, typesize, bsize, last_partial);
        if byte_shuffle || bit_shuffle {
            let staging = &mut shuffled[..bsize];
            decode_block(frame, start, split, flags, staging)?;
            if byte_shuffle {
                unshuffle(typesize, staging, target);
            } else {
                bit_unshuffle(typesize, staging, target);
            }
        } else {
            decode_block(frame, start, split, flags, target)?;
        }
    }
    Ok(())
}

/// How many streams a block of `bsize` bytes was split into (c-blosc's rule, which reads the
/// `dont_split` flag and stays compatible with frames from before it).
fn split_count(flags: u8, typesize: usize, bsize: usize, last_partial: bool) -> usize {
    if flags & FLAG_DONT_SPLIT == 0
        && typesize <= MAX_SPLITS
        && bsize / typesize >= MIN_SPLIT_ELEMENTS
        && !last_partial
    {
        typesize
    } else {
        1
    }
}

/// Decodes the block whose streams start at `frame[start..]` into `out`.
fn decode_block(
    frame: &[u8],
    mut start: usize,
    split: usize,
    flags: u8,
    out: &mut [u8],
) -> ParseResult<()> {
    if !out.len().is_multiple_of(split) {
        return Err(ParseError::new(
            start,
            format!(
                "Blosc block of {} bytes does not split into {split} streams",
                out.len()
            ),
        ));
    }
    let stream_len = out.len() / split;
    for stream in out.chunks_exact_mut(stream_len) {
        let size_bytes = frame.get(start..start + 4).ok_or_else(|| {
            ParseError::new(start, "Blosc stream size lies past the end of the frame")
        })?;
        let size = i32::from_le_bytes([size_bytes[0], size_bytes[1], size_bytes[2], size_bytes[3]]);
        let input = usize::try_from(size)
            .ok()
            .and_then(|size| frame.get(start + 4..start + 4 + size))
            .ok_or_else(|| {
                ParseError::new(
                    start,
                    format!("Blosc stream of {size} bytes does not fit in the frame"),
                )
            })?;
        if input.len() == stream_len {
            stream.copy_from_slice(input);
        } else {
            let result = match flags >> 5 {
                0 => codec::blosclz_into(input, stream),
                1 => codec::lz4_into(input, stream),
                3 => codec::zlib_into(input, stream),
                2 => Err(
                    "Blosc codec Snappy is not supported (supported: BloscLZ, LZ4, zlib)".into(),
                ),
                4 => {
                    Err("Blosc codec Zstd is not supported (supported: BloscLZ, LZ4, zlib)".into())
                }
                other => Err(format!("unknown Blosc codec {other}")),
            };
            result.map_err(|message| ParseError::new(start + 4, message))?;
        }
        start += 4 + input.len();
    }
    Ok(())
}

/// Undoes Blosc's byte shuffle: byte `j` of element `i` was stored at `j * n + i` (`n` whole
/// elements); trailing bytes that make no whole element are stored as they are.
fn unshuffle(typesize: usize, shuffled: &[u8], out: &mut [u8]) {
    let n = shuffled.len() / typesize;
    for (j, plane) in shuffled[..n * typesize].chunks_exact(n.max(1)).enumerate() {
        for (i, &byte) in plane.iter().enumerate() {
            out[i * typesize + j] = byte;
        }
    }
    out[n * typesize..].copy_from_slice(&shuffled[n * typesize..]);
}

/// Undoes Blosc's bit shuffle (the `bitshuffle` library's bit transpose): for each byte `j` of
/// an element and bit `b` of that byte, a row of `n / 8` bytes holds that bit of all `n`
/// elements, element `i` at bit `i % 8` of byte `i / 8`. Blocks whose element count is not a
/// multiple of 8 are stored as they are; trailing bytes that make no whole element too.
fn bit_unshuffle(typesize: usize, shuffled: &[u8], out: &mut [u8]) {
    let n = shuffled.len() / typesize;
    if !n.is_multiple_of(8) {
        out.copy_from_slice(shuffled);
        return;
    }
    let whole = n * typesize;
    out[..whole].fill(0);
    let row_len = n / 8;
    for j in 0..typesize {
        for bit in 0..8 {
            let row = &shuffled[(j * 8 + bit) * row_len..(j * 8 + bit + 1) * row_len];
            for (m, &byte) in row.iter().enumerate() {
                if byte == 0 {
                    continue;
                }
                for k in 0..8 {
                    if byte >> k & 1 != 0 {
                        out[(8 * m + k) * typesize + j] |= 1 << bit;
                    }
                }
            }
        }
    }
    out[whole..].copy_from_slice(&shuffled[whole..]);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bytes the test frames encode (`bloscPattern` in scripts/make-vdb-testdata.cpp).
    fn pattern(n: usize) -> Vec<u8> {
        let mut bytes = Vec::with_capacity(n + 4);
        for i in 0..n.div_ceil(4) {
            let value = if (i / 64) % 3 == 0 {
                0.0f32
            } else {
                ((i * 37) % 23) as f32 * 0.5
            };
            bytes.extend_from_slice(&value.to_le_bytes());
        }
        bytes.truncate(n);
        bytes
    }

    fn frame(name: &str) -> Vec<u8> {
        let path = format!(
            "{}/../../testdata/vdb/blosc/{name}.blosc",
            env!("CARGO_MANIFEST_DIR")
        );
        std::fs::read(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
    }

    #[track_caller]
    fn check(name: &str, nbytes: usize) {
        let frame = frame(name);
        let mut out = vec![9u8; 3];
        decompress(&frame, nbytes, &mut out).unwrap_or_else(|e| panic!("{name}: {e:?}"));
        assert_eq!(&out[..3], &[9, 9, 9], "{name}: existing bytes kept");
        assert!(
            out[3..] == pattern(nbytes)[..],
            "{name}: decoded bytes differ"
        );
    }

    #[test]
    fn decodes_frames_written_by_c_blosc() {
        check("blosclz_shuffle_ts4", 4096);
        check("blosclz_noshuffle_leftover", 4002);
        check("blosclz_shuffle_ts8_leftover", 5000);
        check("blosclz_bitshuffle_ts4", 4096);
        check("blosclz_bitshuffle_ts8_odd", 4000);
        check("lz4_shuffle_ts4", 2048);
        check("lz4_shuffle_ts4_half", 1026);
        check("lz4hc_shuffle_ts2", 3000);
        check("lz4_bitshuffle_ts4_blocks", 8192);
        check("zlib_shuffle_ts4", 4096);
        check("memcpy_clevel0", 2048);
        check("memcpy_small", 100);
        check("empty", 0);
    }

    #[test]
    fn zstd_is_reported_as_unsupported() {
        let error = decompress(&frame("zstd_shuffle_ts4"), 4096, &mut Vec::new()).unwrap_err();
        assert!(
            error.message.contains("Zstd is not supported"),
            "{}",
            error.message
        );
    }

    #[test]
    fn a_size_other_than_the_expected_one_is_refused() {
        let error = decompress(&frame("lz4_shuffle_ts4"), 2044, &mut Vec::new()).unwrap_err();
        assert_eq!(error.offset, 4);
        assert!(error.message.contains("2048"));
    }

    #[test]
    fn damaged_frames_are_errors_not_panics() {
        for name in [
            "blosclz_shuffle_ts8_leftover",
            "lz4_bitshuffle_ts4_blocks",
            "zlib_shuffle_ts4",
        ] {
            let good = frame(name);
            let nbytes = u32::from_le_bytes([good[4], good[5], good[6], good[7]]) as usize;
            for cut in 0..good.len() {
                let mut out = Vec::new();
                let _ = decompress(&good[..cut], nbytes, &mut out);
                assert!(out.len() <= nbytes);
            }
            for byte in 0..good.len() {
                for bit in 0..8 {
                    let mut bad = good.clone();
                    bad[byte] ^= 1 << bit;
                    let mut out = Vec::new();
                    let _ = decompress(&bad, nbytes, &mut out);
                    assert!(out.len() <= nbytes);
                }
            }
        }
    }

    #[test]
    fn unshuffles_invert_their_shuffles() {
        // Byte shuffle of three 4-byte elements plus two trailing bytes.
        let plain: Vec<u8> = (0u8..14).collect();
        let mut shuffled = vec![0u8; 14];
        for i in 0..3 {
            for j in 0..4 {
                shuffled[j * 3 + i] = plain[i * 4 + j];
            }
        }
        shuffled[12..].copy_from_slice(&plain[12..]);
        let mut out = vec![0u8; 14];
        unshuffle(4, &shuffled, &mut out);
        assert_eq!(out, plain);

        // Bit shuffle of eight 2-byte elements: element i's bit b of byte j sits at bit i of
        // row j * 8 + b.
        let plain: Vec<u8> = (0..16u8).map(|v| v.wrapping_mul(37) ^ 0x5a).collect();
        let mut shuffled = vec![0u8; 16];
        for i in 0..8 {
            for j in 0..2 {
                for b in 0..8 {
                    if plain[i * 2 + j] >> b & 1 != 0 {
                        shuffled[j * 8 + b] |= 1 << i;
                    }
                }
            }
        }
        let mut out = vec![0u8; 16];
        bit_unshuffle(2, &shuffled, &mut out);
        assert_eq!(out, plain);
    }
}
