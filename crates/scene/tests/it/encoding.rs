//! Text encodings of the JSON files: a UTF-8 byte order mark is skipped, UTF-16 and other
//! non-UTF-8 bytes get a message that names the file and the encoding problem.

use std::path::Path;

use cloudfit_scene::{SceneError, load_params, load_scene, parse_params, parse_scene};

use crate::common::{EXAMPLE_SCENE, TempDir, npy_bytes};

const PARAMS: &str = r#"{"extinction": 0.42, "albedo": 0.61, "ambient": 0.18, "air_extinction": [0.35, 0.62, 1.13]}"#;

/// The UTF-8 encoding of U+FEFF, the byte order mark.
const BOM: &str = "\u{feff}";

#[test]
fn a_byte_order_mark_is_skipped_in_scene_and_params_text() {
    let base = Path::new("/base");
    let plain = parse_scene(EXAMPLE_SCENE, base, Path::new("scene.json")).unwrap();
    let marked = parse_scene(
        &format!("{BOM}{EXAMPLE_SCENE}"),
        base,
        Path::new("scene.json"),
    )
    .unwrap();
    assert_eq!(format!("{marked:?}"), format!("{plain:?}"));

    let plain = parse_params(PARAMS, Path::new("params.json")).unwrap();
    let marked = parse_params(&format!("{BOM}{PARAMS}"), Path::new("params.json")).unwrap();
    assert_eq!(marked, plain);
}

#[test]
fn only_one_leading_byte_order_mark_is_skipped() {
    // Two marks, or one after leading white space, are not a byte order mark but a character
    // JSON does not allow there: a JSON error that names the file.
    for text in [format!("{BOM}{BOM}{PARAMS}"), format!(" {BOM}{PARAMS}")] {
        let error = parse_params(&text, Path::new("params.json")).unwrap_err();
        assert!(matches!(error, SceneError::Json { .. }), "{error:?}");
        assert!(error.to_string().starts_with("params.json: "), "{error}");
    }
}

#[test]
fn scene_and_params_files_with_a_byte_order_mark_load() {
    let dir = TempDir::new("bom-files");
    std::fs::write(dir.join("cloud.npy"), npy_bytes([1, 1, 2], &[0.0, 3.0])).unwrap();
    std::fs::write(dir.join("scene.json"), format!("{BOM}{EXAMPLE_SCENE}")).unwrap();
    let scene = load_scene(&dir.join("scene.json")).unwrap();
    assert_eq!(scene.volume.dims(), [1, 1, 2]);
    assert_eq!(scene.volume.get(0, 0, 1), 3.0);

    std::fs::write(dir.join("params.json"), format!("{BOM}{PARAMS}")).unwrap();
    let (params, sun) = load_params(&dir.join("params.json")).unwrap();
    assert_eq!(
        params,
        parse_params(PARAMS, Path::new("params.json")).unwrap().0
    );
    assert_eq!(sun, None);
}

#[test]
fn a_bom_before_invalid_json_still_reports_the_line_and_column_after_it() {
    let error = parse_params(&format!("{BOM}{{\n  oops\n}}"), Path::new("params.json"))
        .unwrap_err()
        .to_string();
    assert!(error.starts_with("params.json: "), "{error}");
    assert!(error.contains("line 2 column 3"), "{error}");
}

#[test]
fn utf16_and_latin1_files_are_named_with_the_encoding_problem() {
    let dir = TempDir::new("encodings");
    // UTF-16 little-endian with its byte order mark, as Windows Notepad's "Unicode" writes it.
    let utf16: Vec<u8> = [0xFF, 0xFE]
        .into_iter()
        .chain(PARAMS.encode_utf16().flat_map(u16::to_le_bytes))
        .collect();
    let path = dir.join("utf16.json");
    std::fs::write(&path, &utf16).unwrap();
    let error = load_params(&path).unwrap_err().to_string();
    assert_eq!(
        error,
        format!(
            "{}: the file is UTF-16 text (it starts with a UTF-16 byte order mark); save it as \
             UTF-8",
            path.display()
        )
    );
    // Big-endian UTF-16 too, for a scene file.
    let mut utf16_be = vec![0xFE, 0xFF];
    utf16_be.extend(EXAMPLE_SCENE.encode_utf16().flat_map(u16::to_be_bytes));
    let path = dir.join("scene16.json");
    std::fs::write(&path, &utf16_be).unwrap();
    let error = load_scene(&path).unwrap_err().to_string();
    assert!(
        error.contains("scene16.json: the file is UTF-16 text"),
        "{error}"
    );

    // Latin-1: "é" is the single byte 0xE9, at byte 15 here.
    let path = dir.join("latin1.json");
    std::fs::write(&path, b"{\"volume\": \"caf\xe9\"}").unwrap();
    let error = load_scene(&path).unwrap_err().to_string();
    assert_eq!(
        error,
        format!(
            "{}: the file is not UTF-8 text: byte 0xE9 at byte 15 does not start a valid UTF-8 \
             character; save it as UTF-8",
            path.display()
        )
    );
}
