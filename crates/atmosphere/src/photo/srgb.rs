//! The standard sRGB transfer curve, decoding only (8-bit codes to linear values).

/// Linear value of every 8-bit sRGB code: `c / 12.92` up to the curve's knee at code 10 (0.04045),
/// else `((c + 0.055) / 1.055)^2.4`, with `c = code / 255`.
pub(crate) fn decode_table() -> [f32; 256] {
    let mut table = [0.0_f32; 256];
    for (code, linear) in table.iter_mut().enumerate() {
        let encoded = code as f64 / 255.0;
        let value = if encoded <= 0.04045 {
            encoded / 12.92
        } else {
            ((encoded + 0.055) / 1.055).powf(2.4)
        };
        *linear = value as f32;
    }
    table
}

/// Decodes a buffer of 8-bit sRGB codes to linear RGB.
pub(crate) fn decode(codes: &[[u8; 3]]) -> Vec<[f32; 3]> {
    let table = decode_table();
    codes
        .iter()
        .map(|code| code.map(|c| table[usize::from(c)]))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decode_matches_known_values() {
        let table = decode_table();
        assert_eq!(table[0], 0.0);
        assert!((table[255] - 1.0).abs() < 1e-7);
        // Code 10 lies on the linear segment: 10 / 255 / 12.92.
        assert!((table[10] - (10.0 / 255.0 / 12.92) as f32).abs() < 1e-9);
        // Mid grey, code 188, is close to linear 0.5 (0.5 encodes to 187.5).
        assert!((table[188] - 0.5).abs() < 3e-3);
        assert!(table.windows(2).all(|pair| pair[0] < pair[1]));
    }
}
