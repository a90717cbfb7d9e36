//! The field of view from EXIF: closed forms for both ways, both byte orders, rotation, and
//! nothing (never a panic) from files without or with damaged EXIF.

use cloudfit_model::{FovSource, exif_fov_y_deg};

/// An EXIF value: SHORT, LONG or RATIONAL.
#[derive(Clone, Copy)]
enum Value {
    Short(u16),
    Long(u32),
    Rational(u32, u32),
}

/// A JPEG's first bytes: SOI, a JFIF APP0, an APP1 `Exif` block with IFD0 (orientation, the
/// EXIF IFD pointer) and the EXIF IFD holding `tags`, then a start of scan.
fn jpeg(little: bool, orientation: Option<u16>, tags: &[(u16, Value)]) -> Vec<u8> {
    let u16b = |v: u16| {
        if little {
            v.to_le_bytes()
        } else {
            v.to_be_bytes()
        }
    };
    let u32b = |v: u32| {
        if little {
            v.to_le_bytes()
        } else {
            v.to_be_bytes()
        }
    };
    let mut tiff: Vec<u8> = if little {
        vec![b'I', b'I', 42, 0]
    } else {
        vec![b'M', b'M', 0, 42]
    };
    tiff.extend(u32b(8));
    let ifd0_entries = 1 + usize::from(orientation.is_some());
    let exif_at = 8 + 2 + 12 * ifd0_entries + 4;
    tiff.extend(u16b(ifd0_entries as u16));
    if let Some(o) = orientation {
        tiff.extend(u16b(0x0112));
        tiff.extend(u16b(3));
        tiff.extend(u32b(1));
        tiff.extend(u16b(o));
        tiff.extend([0, 0]);
    }
    tiff.extend(u16b(0x8769));
    tiff.extend(u16b(4));
    tiff.extend(u32b(1));
    tiff.extend(u32b(exif_at as u32));
    tiff.extend(u32b(0));
    let data_at = exif_at + 2 + 12 * tags.len() + 4;
    let mut data = Vec::new();
    tiff.extend(u16b(tags.len() as u16));
    for &(tag, value) in tags {
        tiff.extend(u16b(tag));
        match value {
            Value::Short(v) => {
                tiff.extend(u16b(3));
                tiff.extend(u32b(1));
                tiff.extend(u16b(v));
                tiff.extend([0, 0]);
            }
            Value::Long(v) => {
                tiff.extend(u16b(4));
                tiff.extend(u32b(1));
                tiff.extend(u32b(v));
            }
            Value::Rational(n, d) => {
                tiff.extend(u16b(5));
                tiff.extend(u32b(1));
                tiff.extend(u32b((data_at + data.len()) as u32));
                data.extend(u32b(n));
                data.extend(u32b(d));
            }
        }
    }
    tiff.extend(u32b(0));
    tiff.extend(data);
    let mut file = vec![0xFF, 0xD8, 0xFF, 0xE0, 0, 16];
    file.extend(b"JFIF\0\x01\x01\0\0\x01\0\x01\0\0");
    let mut payload = b"Exif\0\0".to_vec();
    payload.extend(tiff);
    file.extend([0xFF, 0xE1]);
    file.extend(((payload.len() + 2) as u16).to_be_bytes());
    file.extend(payload);
    file.extend([0xFF, 0xDA, 0, 2, 0xFF, 0xD9]);
    file
}

fn degrees(half_tan: f64) -> f64 {
    2.0 * half_tan.atan().to_degrees()
}

#[test]
fn the_35mm_equivalent_gives_the_diagonal_field_of_view_in_either_byte_order() {
    let diagonal = 36f64.hypot(24.0);
    for little in [true, false] {
        let file = jpeg(little, None, &[(0xA405, Value::Short(50))]);
        let (fov, source) = exif_fov_y_deg(&file, 600, 400).unwrap();
        let expected = degrees(diagonal / 100.0 * 400.0 / 600f64.hypot(400.0));
        assert!((fov - expected).abs() < 1e-9, "{fov} against {expected}");
        assert_eq!(source, FovSource::Exif35mm(50.0));
    }
    // A 3:2 photo at 36 mm equivalent sees the full frame's 24 mm height.
    let file = jpeg(true, Some(1), &[(0xA405, Value::Short(36))]);
    let (fov, _) = exif_fov_y_deg(&file, 1500, 1000).unwrap();
    assert!((fov - degrees(12.0 / 36.0)).abs() < 1e-9);
}

#[test]
fn the_focal_plane_resolution_gives_the_sensor_width_and_rotation_swaps_the_axes() {
    // 12 mm on a 17.3 mm wide sensor of 4000 pixels (4000 / 17.3 pixels per mm), the photo
    // resized to 800 x 600.
    let tags = [
        (0x920A, Value::Rational(12, 1)),
        (0xA20E, Value::Rational(4000 * 1000, 17300)),
        (0xA210, Value::Short(4)),
        (0xA002, Value::Long(4000)),
    ];
    let half_x = 17.3 / 24.0;
    let (fov, source) = exif_fov_y_deg(&jpeg(false, None, &tags), 800, 600).unwrap();
    assert!((fov - degrees(half_x * 0.75)).abs() < 1e-9, "{fov}");
    assert_eq!(source, FovSource::ExifFocalPlane(12.0));
    // Turned by 90 degrees (orientation 6): the stored width is the upright photo's height.
    let (fov, _) = exif_fov_y_deg(&jpeg(true, Some(6), &tags), 600, 800).unwrap();
    assert!((fov - degrees(half_x)).abs() < 1e-9, "{fov}");
    // The 35 mm equivalent wins over the focal plane.
    let mut both = tags.to_vec();
    both.push((0xA405, Value::Short(24)));
    let (_, source) = exif_fov_y_deg(&jpeg(true, None, &both), 800, 600).unwrap();
    assert_eq!(source, FovSource::Exif35mm(24.0));
}

#[test]
fn files_without_usable_exif_give_none_and_never_panic() {
    assert_eq!(exif_fov_y_deg(b"\x89PNG\r\n\x1a\n", 10, 10), None);
    assert_eq!(
        exif_fov_y_deg(&[0xFF, 0xD8, 0xFF, 0xDA, 0, 2], 10, 10),
        None
    );
    // A focal length alone says nothing about the sensor.
    let alone = jpeg(true, None, &[(0x920A, Value::Rational(35, 1))]);
    assert_eq!(exif_fov_y_deg(&alone, 10, 10), None);
    // Every truncation and every single damaged byte of a good file.
    let good = jpeg(true, Some(1), &[(0xA405, Value::Short(28))]);
    for end in 0..good.len() {
        let _ = exif_fov_y_deg(&good[..end], 640, 480);
    }
    for at in 0..good.len() {
        for byte in [0x00, 0xFF, 0x7F] {
            let mut bad = good.clone();
            bad[at] = byte;
            if let Some((fov, _)) = exif_fov_y_deg(&bad, 640, 480) {
                assert!(fov > 0.0 && fov < 180.0, "{fov}");
            }
        }
    }
    assert_eq!(exif_fov_y_deg(&good, 0, 480), None);
}
