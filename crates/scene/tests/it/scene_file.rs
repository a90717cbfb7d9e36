//! The scene file: the example scene, required and unknown keys, types and ranges, the sky and
//! sun forms, the volume overrides, the render size and the writer.

use std::path::{Path, PathBuf};

use cloudfit_atmosphere::Sky;
use cloudfit_scene::{
    SceneError, SceneFile, SkySpec, load_scene, parse_scene, sun_direction_from_angles, write_scene,
};
use cloudfit_volume::DensityGrid;
use glam::DVec3;
use serde_json::{Value, json};

use crate::common::{EXAMPLE_SCENE, TempDir, npy_bytes, reader_not_ready};

fn parse(text: &str) -> Result<SceneFile, SceneError> {
    parse_scene(text, Path::new("/base"), Path::new("scene.json"))
}

/// The example scene with one edit applied to its JSON tree.
fn edited(edit: impl FnOnce(&mut Value)) -> String {
    let mut value: Value = serde_json::from_str(EXAMPLE_SCENE).unwrap();
    edit(&mut value);
    value.to_string()
}

fn object_at<'a>(value: &'a mut Value, place: &str) -> &'a mut serde_json::Map<String, Value> {
    let mut current = value;
    for part in place.split('.').filter(|p| !p.is_empty()) {
        current = current.get_mut(part).unwrap();
    }
    current.as_object_mut().unwrap()
}

fn error_of(text: &str) -> String {
    match parse(text) {
        Ok(scene) => panic!("expected an error, parsed {scene:?}"),
        Err(error) => error.to_string(),
    }
}

fn assert_close(a: DVec3, b: DVec3) {
    assert!((a - b).length() < 1e-12, "{a} != {b}");
}

#[test]
fn the_example_scene_parses_to_its_values() {
    let scene = parse(EXAMPLE_SCENE).unwrap();
    assert_eq!(scene.path, Path::new("scene.json"));
    assert_eq!(scene.volume.path, Path::new("cloud.npy"));
    assert_eq!(scene.volume_path(), Path::new("/base/cloud.npy"));
    assert_eq!(scene.volume.grid, None);
    assert_eq!(scene.volume.voxel_size, Some(DVec3::ONE));
    assert_eq!(scene.volume.origin, Some(DVec3::ZERO));
    assert_eq!(scene.volume.density_scale, 1.0);
    assert_eq!(scene.camera.position, DVec3::new(140.0, 50.0, -320.0));
    assert_eq!(scene.camera.look_at, DVec3::new(140.0, 50.0, 93.0));
    assert_eq!(scene.camera.up, DVec3::Y);
    assert_eq!(scene.camera.fov_y_deg, 40.0);
    assert_eq!(
        (scene.camera.width, scene.camera.height),
        (Some(640), Some(480))
    );
    assert_close(scene.camera.forward(), DVec3::Z);
    let expected = DVec3::new(0.4, 0.8, -0.45).normalize();
    assert_close(scene.sun.direction.unwrap(), expected);
    assert_eq!(scene.sun.color, [1.0, 0.97, 0.92]);
    assert_eq!(scene.sky, SkySpec::Constant([0.30, 0.50, 0.85]));
    assert_eq!(scene.sky.to_sky(), Some(Sky::Constant([0.30, 0.50, 0.85])));
    assert_eq!(scene.atmosphere_distance, 1.0);
}

#[test]
fn the_example_scene_loads_its_npy_volume_relative_to_the_scene_folder() {
    let dir = TempDir::new("example-scene");
    let sub = dir.join("job");
    std::fs::create_dir(&sub).unwrap();
    let dims = [2, 3, 4];
    let values: Vec<f32> = (0..24)
        .map(|n| {
            let (i, j, k) = (n / 12, (n / 4) % 3, n % 4);
            (100 * i + 10 * j + k) as f32
        })
        .collect();
    std::fs::write(sub.join("cloud.npy"), npy_bytes(dims, &values)).unwrap();
    let edited_scene = edited(|v| {
        let volume = object_at(v, "volume");
        volume.insert("origin".into(), json!([1, 2, 3]));
        volume.insert("voxel_size".into(), json!([0.5, 1, 2]));
        volume.insert("density_scale".into(), json!(2.0));
    });
    std::fs::write(sub.join("scene.json"), &edited_scene).unwrap();
    let scene = match load_scene(&sub.join("scene.json")) {
        Ok(scene) => scene,
        Err(error) if reader_not_ready(&error) => return,
        Err(error) => panic!("{error}"),
    };
    assert_eq!(scene.volume_path, sub.join("cloud.npy"));
    assert_eq!(scene.volume.dims(), dims);
    assert_eq!(scene.volume.get(1, 2, 3), 246.0);
    assert_eq!(scene.volume.get(0, 1, 0), 20.0);
    assert_eq!(scene.volume.origin(), DVec3::new(1.0, 2.0, 3.0));
    assert_eq!(scene.volume.voxel_size(), DVec3::new(0.5, 1.0, 2.0));
    assert_eq!(scene.path, sub.join("scene.json"));
}

#[test]
fn a_missing_volume_file_names_the_scene_and_the_volume() {
    let dir = TempDir::new("missing-volume");
    let scene_path = dir.join("scene.json");
    std::fs::write(&scene_path, EXAMPLE_SCENE).unwrap();
    let error = load_scene(&scene_path).unwrap_err();
    assert!(matches!(error, SceneError::Volume { .. }), "{error:?}");
    let text = error.to_string();
    assert!(text.contains(&scene_path.display().to_string()), "{text}");
    // The volume reader's error names the volume file already: it appears once.
    let volume = dir.join("cloud.npy").display().to_string();
    assert_eq!(text.matches(&volume).count(), 1, "{text}");
    assert!(
        text.starts_with(&format!("{}: volume {volume}: ", scene_path.display())),
        "{text}"
    );
}

#[test]
fn an_unreadable_scene_file_is_named() {
    let dir = TempDir::new("no-scene");
    let path = dir.join("absent.json");
    let error = load_scene(&path).unwrap_err();
    assert!(matches!(error, SceneError::Io { .. }));
    assert!(error.to_string().contains("absent.json"));
}

#[test]
fn every_required_key_missing_in_turn_is_named() {
    let cases = [
        ("", "volume"),
        ("", "camera"),
        ("", "sun"),
        ("", "sky"),
        ("volume", "path"),
        ("camera", "position"),
        ("camera", "look_at"),
        ("camera", "fov_y_deg"),
        ("sun", "color"),
    ];
    for (place, key) in cases {
        let text = edited(|v| {
            object_at(v, place).remove(key).unwrap();
        });
        match parse(&text) {
            Err(SceneError::MissingKey {
                path,
                key: missing,
                place: found_place,
            }) => {
                assert_eq!(path, Path::new("scene.json"));
                assert_eq!((found_place.as_str(), missing.as_str()), (place, key));
            }
            other => panic!("removing {place}.{key}: {other:?}"),
        }
        let message = error_of(&text);
        assert!(message.starts_with("scene.json: missing key"), "{message}");
        assert!(message.contains(&format!("\"{key}\"")), "{message}");
    }
    let text = edited(|v| {
        object_at(v, "sky").remove("color");
        object_at(v, "").insert("sky".into(), json!({"gradient": {"zenith": [1, 1, 1]}}));
    });
    assert_eq!(
        error_of(&text),
        "scene.json: missing key \"horizon\" in \"sky.gradient\""
    );
}

#[test]
fn optional_keys_take_their_defaults() {
    let text = edited(|v| {
        for key in ["voxel_size", "origin", "density_scale"] {
            object_at(v, "volume").remove(key);
        }
        for key in ["up", "width", "height"] {
            object_at(v, "camera").remove(key);
        }
        object_at(v, "sun").remove("direction");
        object_at(v, "").remove("atmosphere");
    });
    let scene = parse(&text).unwrap();
    assert_eq!(scene.volume.voxel_size, None);
    assert_eq!(scene.volume.origin, None);
    assert_eq!(scene.volume.density_scale, 1.0);
    assert_eq!(scene.camera.up, DVec3::Y);
    assert_eq!((scene.camera.width, scene.camera.height), (None, None));
    assert_eq!(scene.sun.direction, None);
    assert_eq!(scene.atmosphere_distance, 1.0);
    let empty_atmosphere = edited(|v| {
        object_at(v, "").insert("atmosphere".into(), json!({}));
    });
    assert_eq!(parse(&empty_atmosphere).unwrap().atmosphere_distance, 1.0);
    let grid = edited(|v| {
        object_at(v, "volume").insert("grid".into(), json!("density"));
    });
    assert_eq!(
        parse(&grid).unwrap().volume.grid.as_deref(),
        Some("density")
    );
}

#[test]
fn unknown_keys_are_named_with_their_place_in_every_object() {
    for place in ["", "volume", "camera", "sun", "sky", "atmosphere"] {
        let text = edited(|v| {
            object_at(v, place).insert("bogus".into(), json!(1));
        });
        let message = error_of(&text);
        let where_ = if place.is_empty() {
            "at the top level".to_string()
        } else {
            format!("in \"{place}\"")
        };
        assert!(
            message.starts_with(&format!("scene.json: unknown key \"bogus\" {where_}")),
            "{message}"
        );
    }
    let gradient = edited(|v| {
        object_at(v, "").insert(
            "sky".into(),
            json!({"gradient": {"zenith": [1, 1, 1], "horizon": [0, 0, 0], "nadir": [0, 0, 0]}}),
        );
    });
    assert!(
        error_of(&gradient).starts_with("scene.json: unknown key \"nadir\" in \"sky.gradient\"")
    );
    // The brief's own example: a misspelt key, with the keys that would have been accepted.
    let fov = EXAMPLE_SCENE.replace("fov_y_deg", "fov");
    assert_eq!(
        error_of(&fov),
        "scene.json: unknown key \"fov\" in \"camera\" (expected one of: position, look_at, up, \
         fov_y_deg, width, height)"
    );
}

#[test]
fn a_key_given_twice_is_refused() {
    let text = EXAMPLE_SCENE.replace(
        "\"fov_y_deg\": 40,",
        "\"fov_y_deg\": 40, \"fov_y_deg\": 50,",
    );
    let message = error_of(&text);
    assert!(
        message.starts_with("scene.json: duplicate key \"fov_y_deg\""),
        "{message}"
    );
    assert!(message.contains("line 4"), "{message}");
}

#[test]
fn a_key_given_twice_is_refused_in_every_object() {
    let sky = "\"sky\":    {\"color\": [0.30, 0.50, 0.85]}";
    assert!(EXAMPLE_SCENE.contains(sky));
    let gradient = EXAMPLE_SCENE.replace(
        sky,
        r#""sky": {"gradient": {"zenith": [1, 1, 1], "horizon": [0, 0, 0], "zenith": [1, 1, 1]}}"#,
    );
    let message = error_of(&gradient);
    assert!(
        message.starts_with("scene.json: duplicate key \"zenith\" in \"sky.gradient\" (line 6"),
        "{message}"
    );
    let top = EXAMPLE_SCENE.replace(sky, &format!("{sky}, {sky}"));
    let message = error_of(&top);
    assert!(
        message.starts_with("scene.json: duplicate key \"sky\" at the top level"),
        "{message}"
    );
}

#[test]
fn null_is_a_value_of_the_wrong_type_not_a_missing_key() {
    for (place, key, field) in [
        ("camera", "up", "camera.up"),
        ("camera", "width", "camera.width"),
        ("volume", "grid", "volume.grid"),
        ("volume", "voxel_size", "volume.voxel_size"),
        ("sun", "direction", "sun.direction"),
        ("", "atmosphere", "atmosphere"),
        ("atmosphere", "distance", "atmosphere.distance"),
    ] {
        let text = edited(|v| {
            object_at(v, place).insert(key.into(), Value::Null);
        });
        let message = error_of(&text);
        assert!(
            message.starts_with(&format!("scene.json: \"{field}\": expected "))
                && message.ends_with(", found null"),
            "{message}"
        );
    }
}

#[test]
fn invalid_json_names_the_file_and_line() {
    let message = error_of("{\n  \"volume\": {\"path\": \"a.npy\"},\n  oops\n}");
    assert!(message.starts_with("scene.json: "), "{message}");
    assert!(message.contains("line 3"), "{message}");
    // JSON has no NaN or infinity; a number out of f64's range is refused by the parser.
    let nan = EXAMPLE_SCENE.replace("\"fov_y_deg\": 40", "\"fov_y_deg\": NaN");
    assert!(matches!(parse(&nan), Err(SceneError::Json { .. })));
    let huge = EXAMPLE_SCENE.replace("\"fov_y_deg\": 40", "\"fov_y_deg\": 1e400");
    assert!(matches!(parse(&huge), Err(SceneError::Json { .. })));
    assert!(error_of("[1, 2]").contains("expected an object, found an array"));
    assert!(error_of("").starts_with("scene.json: "));
}

/// Sets `place.key` to `value` and checks that the error names the file and `field`.
fn check_invalid(place: &str, key: &str, value: Value, field: &str, words: &str) {
    let text = edited(|v| {
        object_at(v, place).insert(key.into(), value.clone());
    });
    match parse(&text) {
        Err(SceneError::InvalidValue {
            path,
            field: found,
            message,
        }) => {
            assert_eq!(path, Path::new("scene.json"));
            assert_eq!(found, field, "{place}.{key} = {value}: {message}");
            assert!(
                message.contains(words),
                "{place}.{key} = {value}: {message}"
            );
        }
        other => panic!("{place}.{key} = {value}: {other:?}"),
    }
    let message = error_of(&text);
    assert!(
        message.starts_with(&format!("scene.json: \"{field}\": ")),
        "{message}"
    );
}

#[test]
fn wrong_types_and_ranges_name_the_field() {
    check_invalid(
        "camera",
        "fov_y_deg",
        json!("40"),
        "camera.fov_y_deg",
        "expected a number, found a string",
    );
    check_invalid(
        "camera",
        "fov_y_deg",
        json!(0),
        "camera.fov_y_deg",
        "(0, 180)",
    );
    check_invalid(
        "camera",
        "fov_y_deg",
        json!(-5),
        "camera.fov_y_deg",
        "(0, 180)",
    );
    check_invalid(
        "camera",
        "fov_y_deg",
        json!(180),
        "camera.fov_y_deg",
        "(0, 180)",
    );
    check_invalid(
        "camera",
        "fov_y_deg",
        json!(190.5),
        "camera.fov_y_deg",
        "(0, 180)",
    );
    check_invalid(
        "camera",
        "position",
        json!([1, 2]),
        "camera.position",
        "found 2 values",
    );
    check_invalid(
        "camera",
        "position",
        json!([1, "a", 3]),
        "camera.position[1]",
        "found a string",
    );
    check_invalid(
        "camera",
        "position",
        json!(null),
        "camera.position",
        "found null",
    );
    check_invalid(
        "camera",
        "look_at",
        json!({"x": 1}),
        "camera.look_at",
        "found an object",
    );
    check_invalid("camera", "width", json!(-3), "camera.width", ">= 1");
    check_invalid("camera", "width", json!(0), "camera.width", ">= 1");
    check_invalid(
        "camera",
        "width",
        json!(640.5),
        "camera.width",
        "not a whole number",
    );
    check_invalid(
        "camera",
        "height",
        json!("480"),
        "camera.height",
        "found a string",
    );
    check_invalid(
        "camera",
        "height",
        json!(true),
        "camera.height",
        "found a boolean",
    );
    check_invalid("camera", "width", json!(300000), "camera", "megapixels");
    check_invalid("camera", "up", json!([0, 0, 0]), "camera.up", "non-zero");
    check_invalid("camera", "up", json!([0, 0, -3]), "camera.up", "parallel");
    check_invalid(
        "camera",
        "look_at",
        json!([140, 50, -320]),
        "camera.look_at",
        "equals camera.position",
    );
    check_invalid("volume", "path", json!(5), "volume.path", "found a number");
    check_invalid("volume", "path", json!(""), "volume.path", "empty");
    check_invalid(
        "volume",
        "grid",
        json!(["a"]),
        "volume.grid",
        "found an array",
    );
    check_invalid(
        "volume",
        "voxel_size",
        json!(-1),
        "volume.voxel_size",
        "> 0",
    );
    check_invalid("volume", "voxel_size", json!(0), "volume.voxel_size", "> 0");
    check_invalid(
        "volume",
        "voxel_size",
        json!([1, 0, 1]),
        "volume.voxel_size[1]",
        "> 0",
    );
    check_invalid(
        "volume",
        "voxel_size",
        json!("1"),
        "volume.voxel_size",
        "a number or an array of 3 numbers",
    );
    check_invalid(
        "volume",
        "origin",
        json!(0),
        "volume.origin",
        "an array of 3 numbers",
    );
    check_invalid(
        "volume",
        "density_scale",
        json!(-2),
        "volume.density_scale",
        ">= 0",
    );
    check_invalid(
        "volume",
        "density_scale",
        json!(1e300),
        "volume.density_scale",
        "overflows f32",
    );
    check_invalid("sun", "color", json!([1, -1, 1]), "sun.color[1]", ">= 0");
    check_invalid(
        "sun",
        "direction",
        json!([0, 0, 0]),
        "sun.direction",
        "non-zero",
    );
    check_invalid(
        "sun",
        "direction",
        json!([1e308, 1e308, 0]),
        "sun.direction",
        "no usable length",
    );
    check_invalid("sky", "color", json!("blue"), "sky.color", "found a string");
    check_invalid(
        "atmosphere",
        "distance",
        json!(-1),
        "atmosphere.distance",
        ">= 0",
    );
    check_invalid(
        "atmosphere",
        "distance",
        json!([1]),
        "atmosphere.distance",
        "found an array",
    );
    check_invalid("", "sky", json!("cloudy"), "sky", "\"photo\"");
    check_invalid("", "sky", json!(3), "sky", "\"photo\"");
    check_invalid("", "camera", json!([1]), "camera", "expected an object");
    // A whole-number float is a fine size.
    let float_width = edited(|v| {
        object_at(v, "camera").insert("width".into(), json!(640.0));
    });
    assert_eq!(parse(&float_width).unwrap().camera.width, Some(640));
}

#[test]
fn sky_takes_each_of_its_three_forms() {
    let with_sky = |sky: Value| {
        edited(|v| {
            object_at(v, "").insert("sky".into(), sky);
        })
    };
    let gradient = parse(&with_sky(
        json!({"gradient": {"zenith": [0.2, 0.4, 0.9], "horizon": [0.8, 0.9, 1]}}),
    ))
    .unwrap()
    .sky;
    assert_eq!(
        gradient,
        SkySpec::Gradient {
            zenith: [0.2, 0.4, 0.9],
            horizon: [0.8, 0.9, 1.0]
        }
    );
    assert_eq!(
        gradient.to_sky(),
        Some(Sky::Gradient {
            zenith: [0.2, 0.4, 0.9],
            horizon: [0.8, 0.9, 1.0]
        })
    );
    let photo = parse(&with_sky(json!("photo"))).unwrap().sky;
    assert_eq!(photo, SkySpec::Photo);
    assert_eq!(photo.to_sky(), None);
    assert!(
        error_of(&with_sky(
            json!({"color": [1, 1, 1], "gradient": {"zenith": [1, 1, 1], "horizon": [1, 1, 1]}})
        ))
        .contains("not both")
    );
    assert!(error_of(&with_sky(json!({}))).contains("empty"));
    assert!(
        error_of(&with_sky(
            json!({"gradient": {"zenith": [1, 1], "horizon": [1, 1, 1]}})
        ))
        .contains("\"sky.gradient.zenith\"")
    );
}

#[test]
fn sun_angles_follow_the_documented_convention() {
    assert_close(sun_direction_from_angles(0.0, 0.0), DVec3::Z);
    assert_close(sun_direction_from_angles(90.0, 0.0), DVec3::X);
    assert_close(sun_direction_from_angles(180.0, 0.0), -DVec3::Z);
    assert_close(sun_direction_from_angles(123.0, 90.0), DVec3::Y);
    let with_sun = |sun: Value| {
        edited(|v| {
            object_at(v, "").insert("sun".into(), sun);
        })
    };
    let (az, el) = (30.0f64, 40.0f64);
    let from_angles = parse(&with_sun(
        json!({"azimuth_deg": az, "elevation_deg": el, "color": [1, 1, 1]}),
    ))
    .unwrap()
    .sun
    .direction
    .unwrap();
    let (az, el) = (az.to_radians(), el.to_radians());
    let vector = [el.cos() * az.sin(), el.sin(), el.cos() * az.cos()];
    let from_vector = parse(&with_sun(json!({"direction": [vector[0] * 3.0, vector[1] * 3.0, vector[2] * 3.0], "color": [1, 1, 1]})))
        .unwrap()
        .sun
        .direction
        .unwrap();
    assert_close(from_angles, from_vector);
    assert!((from_angles.length() - 1.0).abs() < 1e-15);
    assert!(error_of(&with_sun(json!({"direction": [0, 1, 0], "azimuth_deg": 3, "elevation_deg": 4, "color": [1, 1, 1]})))
        .contains("not both"));
    assert_eq!(
        error_of(&with_sun(json!({"azimuth_deg": 3, "color": [1, 1, 1]}))),
        "scene.json: missing key \"elevation_deg\" in \"sun\""
    );
    assert_eq!(
        error_of(&with_sun(json!({"elevation_deg": 3, "color": [1, 1, 1]}))),
        "scene.json: missing key \"azimuth_deg\" in \"sun\""
    );
    assert!(
        error_of(&with_sun(
            json!({"azimuth_deg": 3, "elevation_deg": 91, "color": [1, 1, 1]})
        ))
        .contains("\"sun.elevation_deg\": 91 must lie in [-90, 90]")
    );
    let estimated = parse(&with_sun(json!({"color": [1, 1, 1]}))).unwrap();
    assert_eq!(estimated.sun.direction, None);
}

/// A grid as a file with its own transform (origin 5, 6, 7; voxel 0.5) would give it.
fn file_grid() -> DensityGrid {
    DensityGrid::from_fn([2, 2, 2], |i, j, k| (i + 2 * j + 4 * k) as f32)
        .unwrap()
        .with_transform(DVec3::new(5.0, 6.0, 7.0), DVec3::splat(0.5))
        .unwrap()
}

fn volume_scene(volume: Value) -> SceneFile {
    parse(&edited(|v| {
        object_at(v, "").insert("volume".into(), volume);
    }))
    .unwrap()
}

#[test]
fn without_overrides_the_file_transform_stays() {
    let scene = volume_scene(json!({"path": "c.vdb"}))
        .with_volume(file_grid())
        .unwrap();
    assert_eq!(scene.volume.origin(), DVec3::new(5.0, 6.0, 7.0));
    assert_eq!(scene.volume.voxel_size(), DVec3::splat(0.5));
    assert_eq!(scene.volume.data(), file_grid().data());
    assert_eq!(scene.volume_path, Path::new("/base/c.vdb"));
}

#[test]
fn voxel_size_as_number_or_array_replaces_the_files() {
    let uniform = volume_scene(json!({"path": "c.vdb", "voxel_size": 2}));
    assert_eq!(uniform.volume.voxel_size, Some(DVec3::splat(2.0)));
    let grid = uniform.place_volume(file_grid()).unwrap();
    assert_eq!(grid.voxel_size(), DVec3::splat(2.0));
    assert_eq!(grid.origin(), DVec3::new(5.0, 6.0, 7.0));
    let per_axis = volume_scene(json!({"path": "c.vdb", "voxel_size": [1, 2.5, 3]}));
    let grid = per_axis.place_volume(file_grid()).unwrap();
    assert_eq!(grid.voxel_size(), DVec3::new(1.0, 2.5, 3.0));
    // The box the grid covers follows: origin + h * dims.
    assert_eq!(grid.world_bounds().max, DVec3::new(7.0, 11.0, 13.0));
}

#[test]
fn origin_replaces_the_files_and_keeps_its_voxel_size() {
    let scene = volume_scene(json!({"path": "c.vdb", "origin": [-1, 0, 2.5]}));
    let grid = scene.place_volume(file_grid()).unwrap();
    assert_eq!(grid.origin(), DVec3::new(-1.0, 0.0, 2.5));
    assert_eq!(grid.voxel_size(), DVec3::splat(0.5));
    assert_eq!(grid.voxel_centre(0, 0, 0), DVec3::new(-0.75, 0.25, 2.75));
}

#[test]
fn density_scale_multiplies_every_density() {
    let scene = volume_scene(json!({"path": "c.vdb", "density_scale": 2.5}));
    let grid = scene.place_volume(file_grid()).unwrap();
    let expected: Vec<f32> = file_grid().data().iter().map(|v| v * 2.5).collect();
    assert_eq!(grid.data(), expected.as_slice());
    // A scale that pushes a density past f32's range is named with the scene and the volume.
    let scene = volume_scene(json!({"path": "c.vdb", "density_scale": 1e38}));
    let error = scene.place_volume(file_grid()).unwrap_err();
    assert!(matches!(error, SceneError::Volume { .. }), "{error:?}");
    assert!(
        error
            .to_string()
            .starts_with("scene.json: volume /base/c.vdb: "),
        "{error}"
    );
}

#[test]
fn resolve_size_takes_the_photos_size_and_refuses_other_aspects() {
    let scene = parse(EXAMPLE_SCENE).unwrap();
    let camera = &scene.camera;
    assert_eq!(camera.resolve_size(None).unwrap(), (640, 480));
    assert_eq!(camera.resolve_size(Some((640, 480))).unwrap(), (640, 480));
    // Same aspect, another size: the photo wins.
    assert_eq!(camera.resolve_size(Some((320, 240))).unwrap(), (320, 240));
    assert_eq!(
        camera.resolve_size(Some((4000, 3000))).unwrap(),
        (4000, 3000)
    );
    // Within 1e-3 relative: still the same aspect.
    assert_eq!(camera.resolve_size(Some((1281, 960))).unwrap(), (1281, 960));
    let message = camera
        .resolve_size(Some((400, 400)))
        .unwrap_err()
        .to_string();
    assert!(
        message.contains("640x480") && message.contains("400x400"),
        "{message}"
    );
    let message = scene
        .resolve_size(Some((400, 400)))
        .unwrap_err()
        .to_string();
    assert!(message.starts_with("scene.json: "), "{message}");

    let mut sizeless = scene.clone();
    sizeless.camera.width = None;
    sizeless.camera.height = None;
    assert_eq!(sizeless.resolve_size(Some((300, 100))).unwrap(), (300, 100));
    let message = sizeless.resolve_size(None).unwrap_err().to_string();
    assert!(
        message.starts_with("scene.json: camera.width and camera.height missing"),
        "{message}"
    );
    sizeless.camera.width = Some(300);
    let message = sizeless.camera.resolve_size(None).unwrap_err().to_string();
    assert!(message.starts_with("camera.height missing"), "{message}");
    // Only one side given: nothing to compare, the photo decides.
    assert_eq!(sizeless.resolve_size(Some((640, 480))).unwrap(), (640, 480));
}

#[test]
fn write_scene_round_trips_and_uses_the_documented_key_names() {
    let dir = TempDir::new("write-scene");
    let path = dir.join("scene.json");
    let scene = parse_scene(EXAMPLE_SCENE, dir.path(), &path).unwrap();
    write_scene(&path, &scene).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let again = parse_scene(&text, dir.path(), &path).unwrap();
    assert_eq!(again, scene);
    assert_eq!(dir.file_names(), ["scene.json"]);
    let value: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(value["volume"]["path"], json!("cloud.npy"));
    assert_eq!(value["volume"]["voxel_size"], json!(1.0));
    assert_eq!(value["volume"]["density_scale"], json!(1.0));
    assert_eq!(value["camera"]["fov_y_deg"], json!(40.0));
    assert_eq!(value["camera"]["width"], json!(640));
    assert_eq!(value["sky"], json!({"color": [0.30, 0.50, 0.85]}));
    assert_eq!(value["atmosphere"], json!({"distance": 1.0}));

    // The other forms: per-axis voxel size, gradient and photo skies, no sun direction, no size.
    let mut other = scene.clone();
    other.volume.voxel_size = Some(DVec3::new(1.0, 2.0, 3.0));
    other.volume.origin = None;
    other.volume.grid = Some("density".into());
    other.sun.direction = None;
    other.camera.width = None;
    other.camera.height = None;
    for sky in [
        SkySpec::Photo,
        SkySpec::Gradient {
            zenith: [0.1, 0.2, 0.3],
            horizon: [0.4, 0.5, 0.6],
        },
    ] {
        other.sky = sky;
        write_scene(&path, &other).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(parse_scene(&text, dir.path(), &path).unwrap(), other);
        let value: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(value["volume"]["voxel_size"], json!([1.0, 2.0, 3.0]));
        assert_eq!(value["volume"]["grid"], json!("density"));
        assert!(value["volume"].get("origin").is_none());
        assert!(value["sun"].get("direction").is_none());
        assert!(value["camera"].get("width").is_none());
    }
    assert_eq!(
        value_of(&path)["sky"],
        json!({"gradient": {"zenith": [0.1, 0.2, 0.3], "horizon": [0.4, 0.5, 0.6]}})
    );
    other.sky = SkySpec::Photo;
    write_scene(&path, &other).unwrap();
    assert_eq!(value_of(&path)["sky"], json!("photo"));
}

fn value_of(path: &PathBuf) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn write_scene_refuses_a_scene_that_would_not_load_and_writes_nothing() {
    let dir = TempDir::new("write-bad-scene");
    let path = dir.join("scene.json");
    let mut scene = parse_scene(EXAMPLE_SCENE, dir.path(), &path).unwrap();
    scene.camera.fov_y_deg = 200.0;
    let error = write_scene(&path, &scene).unwrap_err();
    assert!(
        error.to_string().contains("\"camera.fov_y_deg\""),
        "{error}"
    );
    scene.camera.fov_y_deg = f64::NAN;
    assert!(write_scene(&path, &scene).is_err());
    assert!(dir.file_names().is_empty());
}

#[test]
fn ranges_are_read_checked_and_written_back() {
    let text = edited(|v| {
        v["ranges"] = json!({"extinction": [0.0, 4.0], "air_extinction": [0.1, 1.0]});
    });
    let scene = parse(&text).unwrap();
    assert_eq!(scene.ranges.extinction, Some([0.0, 4.0]));
    assert_eq!(scene.ranges.air_extinction, Some([0.1, 1.0]));
    assert_eq!(scene.ranges.albedo, None);
    let again = parse(&scene.to_json().unwrap()).unwrap();
    assert_eq!(again.ranges, scene.ranges);
    // Left out: the estimate's defaults, and nothing written.
    let plain = parse(EXAMPLE_SCENE).unwrap();
    assert_eq!(plain.ranges, cloudfit_scene::RangesSpec::default());
    assert!(!plain.to_json().unwrap().contains("ranges"));
    for (bad, wording) in [
        (json!({"albedo": [0.5, 0.2]}), "ranges.albedo"),
        (json!({"ambient": [-0.1, 0.2]}), "ranges.ambient"),
        (json!({"extinction": [0.1]}), "ranges.extinction"),
        (json!({"haze": [0.0, 1.0]}), "haze"),
    ] {
        let text = edited(|v| v["ranges"] = bad.clone());
        let message = parse(&text).unwrap_err().to_string();
        assert!(message.contains(wording), "{message}");
        assert!(message.contains("scene.json"), "{message}");
    }
}
