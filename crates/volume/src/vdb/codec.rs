//! The byte codecs behind OpenVDB's compression: zlib (OpenVDB's "zip" and Blosc's zlib), LZ4
//! blocks and BloscLZ, each decoding into an output of exactly known size.
//!
//! Each decoder writes only into the slice it is given, so a stream cannot make it allocate, and
//! each consumes input on every step, so no stream can make it loop forever.

use flate2::{Decompress, FlushDecompress, Status};

/// Inflates the zlib stream `input` into `out`, which it must fill exactly.
pub(crate) fn zlib_into(input: &[u8], out: &mut [u8]) -> Result<(), String> {
    let mut inflater = Decompress::new(true);
    match inflater.decompress(input, out, FlushDecompress::Finish) {
        Ok(Status::StreamEnd) if inflater.total_out() == out.len() as u64 => Ok(()),
        Ok(Status::StreamEnd) => Err(format!(
            "zlib stream inflates to {} bytes, expected {}",
            inflater.total_out(),
            out.len()
        )),
        Ok(_) => Err(format!(
            "zlib stream is truncated or inflates to more than the expected {} bytes",
            out.len()
        )),
        Err(error) => Err(format!("corrupt zlib stream: {error}")),
    }
}

/// Decodes the raw LZ4 block `input` into `out`, which it must fill exactly.
pub(crate) fn lz4_into(input: &[u8], out: &mut [u8]) -> Result<(), String> {
    match lz4_flex::block::decompress_into(input, out) {
        Ok(n) if n == out.len() => Ok(()),
        Ok(n) => Err(format!(
            "LZ4 block decodes to {n} bytes, expected {}",
            out.len()
        )),
        Err(error) => Err(format!("corrupt LZ4 block: {error}")),
    }
}

/// The longest near match distance of BloscLZ; far matches add it to a 16-bit distance.
const BLOSCLZ_MAX_DISTANCE: usize = 8191;

/// Decodes the BloscLZ stream `input` (c-blosc 1.x, a FastLZ level-1 variant) into `out`,
/// which it must fill exactly.
///
/// The stream is a sequence of instructions; the first is always a literal run. A control byte
/// below 32 starts a literal run of `ctrl + 1` bytes. Otherwise its top three bits give a match
/// length (7 means more length bytes follow, each added, until one is not 255), its low five
/// bits the high byte of the distance; the next byte is the low byte, and the distance
/// 31 * 256 + 255 means a 16-bit far distance follows (biased by 8191). A match copies
/// `length + 2` bytes starting `distance + 1` bytes back, byte by byte so that it may overlap
/// its own output (a run).
pub(crate) fn blosclz_into(input: &[u8], out: &mut [u8]) -> Result<(), String> {
    let mut ip = 0usize;
    let mut op = 0usize;
    let next = |ip: &mut usize, what: &str| -> Result<usize, String> {
        let byte = input
            .get(*ip)
            .copied()
            .ok_or_else(|| format!("BloscLZ stream ends inside a {what}"))?;
        *ip += 1;
        Ok(usize::from(byte))
    };
    let mut ctrl = next(&mut ip, "control byte")? & 31;
    loop {
        if ctrl >= 32 {
            // A match.
            let mut len = (ctrl >> 5) - 1;
            let high = (ctrl & 31) << 8;
            if len == 6 {
                loop {
                    let code = next(&mut ip, "match length")?;
                    len += code;
                    if code != 255 {
                        break;
                    }
                }
            }
            let low = next(&mut ip, "match distance")?;
            let mut distance = high + low;
            if low == 255 && high == 31 << 8 {
                let far = (next(&mut ip, "far distance")? << 8) + next(&mut ip, "far distance")?;
                distance = far + BLOSCLZ_MAX_DISTANCE;
            }
            let len = len + 3;
            if distance + 1 > op {
                return Err(format!(
                    "BloscLZ match reaches {} bytes back from output byte {op}",
                    distance + 1
                ));
            }
            if len > out.len() - op {
                return Err(format!(
                    "BloscLZ match of {len} bytes overruns the {}-byte output",
                    out.len()
                ));
            }
            let from = op - distance - 1;
            for t in 0..len {
                out[op + t] = out[from + t];
            }
            op += len;
        } else {
            // A literal run.
            let len = ctrl + 1;
            if len > input.len() - ip || len > out.len() - op {
                return Err(format!(
                    "BloscLZ literal run of {len} bytes overruns the input or the {}-byte output",
                    out.len()
                ));
            }
            out[op..op + len].copy_from_slice(&input[ip..ip + len]);
            ip += len;
            op += len;
        }
        if ip >= input.len() {
            break;
        }
        ctrl = usize::from(input[ip]);
        ip += 1;
    }
    if op != out.len() {
        return Err(format!(
            "BloscLZ stream decodes to {op} bytes, expected {}",
            out.len()
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blosclz_literals_matches_and_runs() {
        // Literal "ab", then a match of 3 + 2 = 5 bytes two back ("ababa"), then a run of the
        // last byte (distance 0): 3 bytes.
        let input = [1, b'a', b'b', 3 << 5, 1, 1 << 5, 0];
        let mut out = [0u8; 10];
        blosclz_into(&input, &mut out).unwrap();
        assert_eq!(&out, b"abababaaaa");
    }

    #[test]
    fn blosclz_far_matches_reach_past_8191_bytes() {
        // 257 literal runs of 32 bytes, then a far match (distance field 31 * 256 + 255, far
        // distance 0 + 8191): 3 bytes copied from 8192 bytes back.
        let mut input = Vec::new();
        let mut expected = Vec::new();
        for run in 0..257u32 {
            input.push(31);
            for b in 0..32u32 {
                let byte = (run * 7 + b * 13) as u8;
                input.push(byte);
                expected.push(byte);
            }
        }
        input.extend_from_slice(&[(1 << 5) | 31, 255, 0, 0]);
        let from = expected.len() - 8192;
        let copied = expected[from..from + 3].to_vec();
        expected.extend_from_slice(&copied);
        let mut out = vec![0u8; expected.len()];
        blosclz_into(&input, &mut out).unwrap();
        assert_eq!(out, expected);
    }

    #[test]
    fn blosclz_refuses_matches_before_the_start_and_overruns() {
        let mut out = [0u8; 8];
        assert!(blosclz_into(&[0, b'a', 1 << 5, 5], &mut out).is_err());
        let mut short = [0u8; 2];
        assert!(blosclz_into(&[2, b'a', b'b', b'c'], &mut short).is_err());
        assert!(blosclz_into(&[], &mut short).is_err());
        assert!(blosclz_into(&[7, b'a'], &mut short).is_err());
    }

    #[test]
    fn zlib_must_fill_the_output_exactly() {
        use std::io::Write;
        let mut encoder =
            flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
        encoder.write_all(&[7u8; 1000]).unwrap();
        let stream = encoder.finish().unwrap();
        let mut exact = vec![0u8; 1000];
        zlib_into(&stream, &mut exact).unwrap();
        assert!(exact.iter().all(|&b| b == 7));
        assert!(zlib_into(&stream, &mut [0u8; 999]).is_err());
        assert!(zlib_into(&stream, &mut [0u8; 1001]).is_err());
        assert!(zlib_into(&stream[..stream.len() / 2], &mut exact).is_err());
        assert!(zlib_into(b"not zlib", &mut exact).is_err());
    }
}
