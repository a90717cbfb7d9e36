//! Property tests: the parsers never panic, and what the writers write reads back unchanged.

use std::path::{Path, PathBuf};

use cloudfit_integrator::Params;
use cloudfit_scene::{
    CameraSpec, SceneFile, SkySpec, SunSpec, VolumeSpec, parse_params, parse_scene,
};
use glam::DVec3;
use proptest::prelude::*;

use crate::common::EXAMPLE_SCENE;

fn finite() -> impl Strategy<Value = f64> {
    prop_oneof![-1e6..1e6f64, Just(0.0), -1e-300..1e-300f64]
}

fn non_negative() -> impl Strategy<Value = f64> {
    prop_oneof![0.0..10.0f64, Just(0.0), 0.0..1e300f64]
}

fn rgb() -> impl Strategy<Value = [f64; 3]> {
    [non_negative(), non_negative(), non_negative()]
}

fn vec3() -> impl Strategy<Value = DVec3> {
    [finite(), finite(), finite()].prop_map(DVec3::from_array)
}

fn sky() -> impl Strategy<Value = SkySpec> {
    prop_oneof![
        rgb().prop_map(SkySpec::Constant),
        (rgb(), rgb()).prop_map(|(zenith, horizon)| SkySpec::Gradient { zenith, horizon }),
        Just(SkySpec::Photo),
    ]
}

prop_compose! {
    fn scene_file()(
        position in vec3(),
        // A view with a z component of at least 1 is never parallel to the default up.
        view in [-100.0..100.0f64, -100.0..100.0f64, 1.0..100.0f64],
        fov_y_deg in 0.01..179.99f64,
        size in proptest::option::of((1usize..5000, 1usize..5000)),
        voxel_size in proptest::option::of(prop_oneof![
            (1e-3..1e3f64).prop_map(DVec3::splat),
            [1e-3..1e3f64, 1e-3..1e3f64, 1e-3..1e3f64].prop_map(DVec3::from_array),
        ]),
        origin in proptest::option::of(vec3()),
        density_scale in 0.0..1e6f64,
        grid in proptest::option::of("[a-z]{1,8}"),
        direction in proptest::option::of([0.1..1.0f64, -1.0..1.0f64, -1.0..1.0f64]),
        color in rgb(),
        sky in sky(),
        atmosphere_distance in non_negative(),
    ) -> SceneFile {
        SceneFile {
            path: PathBuf::from("scene.json"),
            base_dir: PathBuf::from("/base"),
            volume: VolumeSpec {
                path: PathBuf::from("volumes/cloud.vdb"),
                grid,
                voxel_size,
                origin,
                density_scale,
            },
            camera: CameraSpec {
                position,
                look_at: position + DVec3::from_array(view),
                up: DVec3::Y,
                fov_y_deg,
                width: size.map(|s| s.0),
                height: size.map(|s| s.1),
            },
            sun: SunSpec {
                direction: direction.map(|d| DVec3::from_array(d).normalize()),
                color,
            },
            sky,
            atmosphere_distance,
            ranges: Default::default(),
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    #[test]
    fn written_scenes_parse_back_unchanged(scene in scene_file()) {
        let text = scene.to_json().unwrap();
        let again = parse_scene(&text, Path::new("/base"), Path::new("scene.json")).unwrap();
        prop_assert_eq!(again, scene);
    }

    #[test]
    fn the_scene_parser_never_panics_on_text(text in "[{}\\[\\]\",:0-9a-z_. -]{0,200}") {
        let _ = parse_scene(&text, Path::new("."), Path::new("scene.json"));
        let _ = parse_params(&text, Path::new("params.json"));
    }

    #[test]
    fn the_scene_parser_never_panics_on_edits(
        cut in 0usize..EXAMPLE_SCENE.len(),
        insert in "[{}\\[\\]\",:0-9e.-]{0,6}",
    ) {
        let mut text = EXAMPLE_SCENE[..cut].to_string();
        text.push_str(&insert);
        text.push_str(&EXAMPLE_SCENE[cut..]);
        if let Err(error) = parse_scene(&text, Path::new("."), Path::new("scene.json")) {
            prop_assert!(error.to_string().starts_with("scene.json: "), "{}", error);
        }
    }

    #[test]
    fn params_text_round_trips_bit_for_bit(
        extinction in non_negative(),
        albedo in non_negative(),
        ambient in non_negative(),
        air in rgb(),
    ) {
        let params = Params { extinction, albedo, ambient, air_extinction: air };
        let text = serde_json::json!({
            "extinction": extinction, "albedo": albedo, "ambient": ambient, "air_extinction": air,
        })
        .to_string();
        let (read, sun) = parse_params(&text, Path::new("params.json")).unwrap();
        prop_assert_eq!(read, params);
        prop_assert_eq!(sun, None);
    }
}
