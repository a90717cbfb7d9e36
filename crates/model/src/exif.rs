//! The camera's field of view from a JPEG's EXIF data.
//!
//! Two ways, in this order of preference:
//! 1. `FocalLengthIn35mmFilm` (tag 0xA405): the lens's focal length on a 36 x 24 mm frame. The
//!    equivalence is by the diagonal (43.27 mm), so the photo's diagonal sees
//!    `2 atan(43.27 / (2 f35))`, and its vertical field of view follows from its aspect ratio
//!    whatever its orientation or crop of the sensor's aspect.
//! 2. `FocalLength` (0x920A) with `FocalPlaneXResolution` (0xA20E), its unit (0xA210) and
//!    `PixelXDimension` (0xA002): the sensor's width in pixels over the focal length in pixels
//!    gives the horizontal field of view of the stored (not yet rotated) image.
//!
//! Anything else (no EXIF, a PNG, a damaged block) gives `None`: the caller's default applies.

/// The diagonal of a 36 x 24 mm frame, in millimetres.
const FULL_FRAME_DIAGONAL_MM: f64 = 43.266_615_305_567_87;

/// Where a field of view came from.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FovSource {
    /// Given by the caller (`--fov-deg`).
    Given,
    /// The EXIF 35 mm equivalent focal length, in millimetres.
    Exif35mm(f64),
    /// The EXIF focal length (millimetres) and focal-plane resolution.
    ExifFocalPlane(f64),
    /// No EXIF focal length: the default.
    Default,
}

/// The vertical field of view, in degrees, of a `width x height` (upright) photo whose JPEG file
/// holds `bytes`, from its EXIF focal length; `None` when the file says nothing usable.
pub fn exif_fov_y_deg(bytes: &[u8], width: usize, height: usize) -> Option<(f64, FovSource)> {
    if width == 0 || height == 0 {
        return None;
    }
    let tiff = exif_block(bytes)?;
    let tags = ExifTags::read(tiff)?;
    let (w, h) = (width as f64, height as f64);
    if let Some(f35) = tags.focal_35mm.filter(|&f| f > 0.0) {
        let half_diagonal_tan = FULL_FRAME_DIAGONAL_MM / (2.0 * f35);
        let half_tan = half_diagonal_tan * h / w.hypot(h);
        return Some((2.0 * half_tan.atan().to_degrees(), FovSource::Exif35mm(f35)));
    }
    let focal = tags.focal_mm.filter(|&f| f > 0.0 && f.is_finite())?;
    let resolution = tags
        .plane_x_resolution
        .filter(|&r| r > 0.0 && r.is_finite())?;
    let mm_per_unit = match tags.plane_unit.unwrap_or(2) {
        2 => 25.4,
        3 => 10.0,
        4 => 1.0,
        _ => return None,
    };
    let stored_width = tags.pixel_x.filter(|&p| p > 0)? as f64;
    let focal_px = focal * resolution / mm_per_unit;
    // The stored image's horizontal axis is the upright photo's vertical one when the
    // orientation turns it by 90 degrees (EXIF orientations 5 to 8).
    let turned = matches!(tags.orientation, Some(5..=8));
    let half_tan_stored_x = stored_width / (2.0 * focal_px);
    let half_tan_y = if turned {
        half_tan_stored_x
    } else {
        half_tan_stored_x * h / w
    };
    Some((
        2.0 * half_tan_y.atan().to_degrees(),
        FovSource::ExifFocalPlane(focal),
    ))
}

/// The TIFF block of the first APP1 `Exif` segment of a JPEG file.
fn exif_block(bytes: &[u8]) -> Option<&[u8]> {
    if bytes.get(..2)? != [0xFF, 0xD8] {
        return None;
    }
    let mut at = 2;
    loop {
        while *bytes.get(at)? != 0xFF {
            at += 1;
        }
        while *bytes.get(at)? == 0xFF {
            at += 1;
        }
        let marker = *bytes.get(at)?;
        at += 1;
        // Start of scan or end of image: no EXIF before the image data.
        if marker == 0xDA || marker == 0xD9 {
            return None;
        }
        if (0xD0..=0xD7).contains(&marker) || marker == 0x01 {
            continue;
        }
        let length = usize::from(u16::from_be_bytes([*bytes.get(at)?, *bytes.get(at + 1)?]));
        let segment = bytes.get(at + 2..at + length.max(2))?;
        if marker == 0xE1 && segment.starts_with(b"Exif\0\0") {
            return Some(&segment[6..]);
        }
        at += length.max(2);
    }
}

/// The few EXIF tags the field of view needs.
#[derive(Default)]
struct ExifTags {
    orientation: Option<u16>,
    focal_35mm: Option<f64>,
    focal_mm: Option<f64>,
    plane_x_resolution: Option<f64>,
    plane_unit: Option<u16>,
    pixel_x: Option<u32>,
}

/// A TIFF block and its byte order.
struct Tiff<'a> {
    data: &'a [u8],
    little: bool,
}

impl Tiff<'_> {
    fn u16(&self, at: usize) -> Option<u16> {
        let b: [u8; 2] = self.data.get(at..at + 2)?.try_into().ok()?;
        Some(if self.little {
            u16::from_le_bytes(b)
        } else {
            u16::from_be_bytes(b)
        })
    }

    fn u32(&self, at: usize) -> Option<u32> {
        let b: [u8; 4] = self.data.get(at..at + 4)?.try_into().ok()?;
        Some(if self.little {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        })
    }

    /// The entries of the IFD at `offset`: (tag, type, count, offset of the value field).
    fn entries(&self, offset: usize) -> Option<Vec<(u16, u16, u32, usize)>> {
        let count = usize::from(self.u16(offset)?);
        (0..count)
            .map(|n| {
                let at = offset + 2 + 12 * n;
                Some((self.u16(at)?, self.u16(at + 2)?, self.u32(at + 4)?, at + 8))
            })
            .collect()
    }

    /// A SHORT or LONG value held in the entry's value field.
    fn integer(&self, kind: u16, field: usize) -> Option<u32> {
        match kind {
            3 => self.u16(field).map(u32::from),
            4 => self.u32(field),
            _ => None,
        }
    }

    /// A RATIONAL value, stored at the offset the value field holds.
    fn rational(&self, kind: u16, field: usize) -> Option<f64> {
        if kind != 5 {
            return None;
        }
        let at = self.u32(field)? as usize;
        let (numerator, denominator) = (self.u32(at)?, self.u32(at + 4)?);
        (denominator != 0).then(|| f64::from(numerator) / f64::from(denominator))
    }
}

impl ExifTags {
    fn read(data: &[u8]) -> Option<Self> {
        let little = match data.get(..4)? {
            [b'I', b'I', 42, 0] => true,
            [b'M', b'M', 0, 42] => false,
            _ => return None,
        };
        let tiff = Tiff { data, little };
        let mut tags = ExifTags::default();
        let ifd0 = tiff.u32(4)? as usize;
        let mut exif_ifd = None;
        for (tag, kind, _, field) in tiff.entries(ifd0)? {
            match tag {
                0x0112 => tags.orientation = tiff.integer(kind, field).map(|v| v as u16),
                0x8769 => exif_ifd = tiff.integer(kind, field),
                _ => {}
            }
        }
        for (tag, kind, _, field) in tiff.entries(exif_ifd? as usize)? {
            match tag {
                0xA405 => tags.focal_35mm = tiff.integer(kind, field).map(f64::from),
                0x920A => tags.focal_mm = tiff.rational(kind, field),
                0xA20E => tags.plane_x_resolution = tiff.rational(kind, field),
                0xA210 => tags.plane_unit = tiff.integer(kind, field).map(|v| v as u16),
                0xA002 => tags.pixel_x = tiff.integer(kind, field),
                _ => {}
            }
        }
        Some(tags)
    }
}
