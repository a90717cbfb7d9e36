//! The params file: exact key names, round trips, the optional sun direction, refusals.

use std::path::Path;

use cloudfit_integrator::Params;
use cloudfit_scene::{SceneError, load_params, parse_params, write_params};
use glam::DVec3;
use serde_json::{Value, json};

use crate::common::TempDir;

const EXAMPLE_PARAMS: &str = r#"{"extinction": 0.42, "albedo": 0.61, "ambient": 0.18, "air_extinction": [0.35, 0.62, 1.13]}"#;

fn example_params() -> Params {
    Params {
        extinction: 0.42,
        albedo: 0.61,
        ambient: 0.18,
        air_extinction: [0.35, 0.62, 1.13],
    }
}

fn error_of(text: &str) -> String {
    parse_params(text, Path::new("params.json"))
        .unwrap_err()
        .to_string()
}

#[test]
fn the_example_parses() {
    let (params, sun) = parse_params(EXAMPLE_PARAMS, Path::new("params.json")).unwrap();
    assert_eq!(params, example_params());
    assert_eq!(sun, None);
}

#[test]
fn write_uses_exactly_the_documented_keys_in_order_and_round_trips() {
    let dir = TempDir::new("params");
    let path = dir.join("params.json");
    let params = Params {
        extinction: 0.123_456_789_012_345_67,
        albedo: 1e-300,
        ambient: 0.0,
        air_extinction: [2.0, 0.1, 1.0 / 3.0],
    };
    write_params(&path, &params, None).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let keys: Vec<&str> = text
        .lines()
        .filter_map(|line| line.trim().strip_prefix('"'))
        .filter_map(|rest| rest.split('"').next())
        .collect();
    assert_eq!(keys, ["extinction", "albedo", "ambient", "air_extinction"]);
    assert!(text.ends_with("]\n}\n"), "{text}");
    // Bit-exact round trip (serde_json writes the shortest representation that reads back).
    assert_eq!(load_params(&path).unwrap(), (params, None));
    assert_eq!(dir.file_names(), ["params.json"]);

    let sun = DVec3::new(1.0, 2.0, -2.0);
    write_params(&path, &params, Some(sun)).unwrap();
    let value: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let object = value.as_object().unwrap();
    let mut keys: Vec<&String> = object.keys().collect();
    keys.sort();
    assert_eq!(
        keys,
        [
            "air_extinction",
            "albedo",
            "ambient",
            "extinction",
            "sun_direction"
        ]
    );
    assert_eq!(
        value["sun_direction"],
        json!([1.0 / 3.0, 2.0 / 3.0, -2.0 / 3.0])
    );
    let (read, read_sun) = load_params(&path).unwrap();
    assert_eq!(read, params);
    assert_eq!(read_sun, Some(DVec3::new(1.0 / 3.0, 2.0 / 3.0, -2.0 / 3.0)));
}

#[test]
fn a_sun_direction_is_read_normalised() {
    let text = EXAMPLE_PARAMS.replace('}', r#", "sun_direction": [0, 0, 5]}"#);
    let (_, sun) = parse_params(&text, Path::new("params.json")).unwrap();
    assert_eq!(sun, Some(DVec3::Z));
    let zero = EXAMPLE_PARAMS.replace('}', r#", "sun_direction": [0, 0, 0]}"#);
    assert!(error_of(&zero).starts_with("params.json: \"sun_direction\": "));
}

#[test]
fn missing_unknown_and_wrong_keys_are_named() {
    for key in ["extinction", "albedo", "ambient", "air_extinction"] {
        let mut value: Value = serde_json::from_str(EXAMPLE_PARAMS).unwrap();
        value.as_object_mut().unwrap().remove(key);
        assert_eq!(
            error_of(&value.to_string()),
            format!("params.json: missing key \"{key}\" at the top level")
        );
    }
    let unknown = EXAMPLE_PARAMS.replace("\"ambient\"", "\"ambiance\"");
    assert!(
        error_of(&unknown).starts_with("params.json: unknown key \"ambiance\" at the top level")
    );
    let wrong = EXAMPLE_PARAMS.replace("0.42", "\"0.42\"");
    assert_eq!(
        error_of(&wrong),
        "params.json: \"extinction\": expected a number, found a string"
    );
    let short = EXAMPLE_PARAMS.replace("[0.35, 0.62, 1.13]", "[0.35, 0.62]");
    assert!(error_of(&short).starts_with("params.json: \"air_extinction\": "));
    let negative = EXAMPLE_PARAMS.replace("0.61", "-0.61");
    match parse_params(&negative, Path::new("params.json")) {
        Err(SceneError::InvalidParams { message, .. }) => assert!(message.contains("albedo")),
        other => panic!("{other:?}"),
    }
    assert!(error_of("{").starts_with("params.json: "));
    let twice = EXAMPLE_PARAMS.replace("\"ambient\": 0.18", "\"ambient\": 0.18, \"ambient\": 0.2");
    assert!(
        error_of(&twice).starts_with("params.json: duplicate key \"ambient\" at the top level"),
        "{}",
        error_of(&twice)
    );
    let null = EXAMPLE_PARAMS.replace('}', r#", "sun_direction": null}"#);
    assert_eq!(
        error_of(&null),
        "params.json: \"sun_direction\": expected an array of 3 numbers, found null"
    );
}

#[test]
fn write_refuses_invalid_params_and_leaves_no_file() {
    let dir = TempDir::new("params-bad");
    let path = dir.join("params.json");
    let mut params = example_params();
    params.extinction = f64::NAN;
    assert!(matches!(
        write_params(&path, &params, None),
        Err(SceneError::InvalidParams { .. })
    ));
    assert!(write_params(&path, &example_params(), Some(DVec3::ZERO)).is_err());
    assert!(dir.file_names().is_empty());
    let missing = dir.join("absent.json");
    assert!(
        load_params(&missing)
            .unwrap_err()
            .to_string()
            .contains("absent.json")
    );
}
