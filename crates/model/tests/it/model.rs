//! Modelling: the volume's projection is the photo's cloud, the scene loads as the estimate
//! reads it, the shape is what the method says, and bad input is refused with nothing written.

use cloudfit_lightpath::{Camera, Medium, ViewConfig, cloud_pixels};
use cloudfit_model::{
    MASK_FILE, ModelConfig, ModelError, ModelJob, PREVIEW_FILE, REPORT_FILE, SCENE_FILE,
    VOLUME_FILE, model_scene, run_model,
};
use cloudfit_scene::{Photo, SkySpec, load_scene, write_mask_png, write_png_codes};
use cloudfit_volume::Occupancy;

use crate::{TempDir, photo_with, puff};

const W: usize = 160;
const H: usize = 120;

fn config() -> ModelConfig {
    ModelConfig {
        resolution: 64,
        ..ModelConfig::default()
    }
}

/// A puff well inside the frame, flat-bottomed, with a second, smaller one beside it.
fn two_puffs() -> Photo {
    let big = puff(70.0, 62.0, 40.0, 24.0, 10.0);
    let small = puff(128.0, 70.0, 14.0, 10.0, 5.0);
    photo_with(W, H, move |x, y| big(x, y).max(small(x, y)))
}

/// The pixels whose ray meets the scene's volume, seen by the scene's camera at `w x h`.
fn footprint(scene_path: &std::path::Path, w: usize, h: usize) -> Vec<bool> {
    let scene = load_scene(scene_path).unwrap();
    let (w, h) = scene.resolve_size(Some((w as u32, h as u32))).unwrap();
    let c = &scene.camera;
    let camera = Camera::new(c.position, c.look_at, c.up, c.fov_y_deg, w, h).unwrap();
    let occupancy = Occupancy::new(&scene.volume, 4);
    let medium = Medium::new(&scene.volume, Some(&occupancy));
    cloud_pixels(&medium, &camera, &ViewConfig::default())
}

fn iou(a: &[bool], b: &[bool]) -> f64 {
    let both = a.iter().zip(b).filter(|(x, y)| **x && **y).count();
    let either = a.iter().zip(b).filter(|(x, y)| **x || **y).count();
    both as f64 / either as f64
}

#[test]
fn the_volume_seen_from_the_scenes_camera_covers_the_mask() {
    let dir = TempDir::new("cover");
    let out = dir.join("scene");
    let scene = model_scene(&two_puffs(), None, 45.0, &out, &config()).unwrap();
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, {
        let mut expected = [
            MASK_FILE,
            REPORT_FILE,
            SCENE_FILE,
            VOLUME_FILE,
            PREVIEW_FILE,
        ]
        .map(String::from);
        expected.sort();
        expected
    });
    // Read back from the files, through the scene, as the estimate reads them.
    let mask = cloudfit_scene::load_mask(&scene.mask_path, W, H).unwrap();
    let seen = footprint(&scene.scene_path, W, H);
    let overlap = iou(&seen, &mask);
    assert!(
        overlap > 0.9,
        "IoU {overlap}, in memory {}",
        scene.footprint_iou
    );
    assert!((overlap - scene.footprint_iou).abs() < 0.02);
    // Both puffs are modelled.
    assert!(seen[62 * W + 70] && seen[70 * W + 128] && !seen[10 * W + 10]);
    // The same at another size of the same framing (the camera scales with the photo).
    let mask_half = cloudfit_scene::resize_mask(&mask, W, H, W / 2, H / 2);
    assert!(iou(&footprint(&scene.scene_path, W / 2, H / 2), &mask_half) > 0.85);
}

#[test]
fn the_scene_leaves_the_size_and_the_suns_direction_to_be_found() {
    let dir = TempDir::new("scene");
    let scene = model_scene(&two_puffs(), None, 45.0, &dir.join("s"), &config()).unwrap();
    let loaded = load_scene(&scene.scene_path).unwrap();
    assert_eq!(loaded.sky, SkySpec::Photo);
    assert_eq!(loaded.sun.direction, None);
    assert_eq!((loaded.camera.width, loaded.camera.height), (None, None));
    assert_eq!(loaded.camera.fov_y_deg, 45.0);
    assert_eq!(loaded.volume_path, scene.volume_path);
    let text = std::fs::read_to_string(&scene.scene_path).unwrap();
    assert!(text.contains("\"cloud.vdb\""), "{text}");
    // The sun's colour is the cloud's: the photo's cloud is [1, 0.97, 0.92] times a grey.
    let sun = loaded.sun.color;
    assert!(
        (sun[0] - 1.0).abs() < 0.01 && (sun[1] - 0.97).abs() < 0.03,
        "{sun:?}"
    );
    assert!((sun[2] - 0.92).abs() < 0.03, "{sun:?}");
    let preview = cloudfit_scene::load_photo(&scene.preview_path).unwrap();
    assert_eq!((preview.width, preview.height), (W, H));
    // The preview shows a cloud where the mask is: brighter than the blue sky's red channel.
    assert!(preview.code(70, 60)[0] > preview.code(10, 60)[0] + 60);
}

#[test]
fn the_cloud_is_symmetric_about_its_mid_plane_and_rests_on_a_flat_base() {
    let dir = TempDir::new("shape");
    let one = photo_with(W, H, puff(70.0, 62.0, 40.0, 24.0, 10.0));
    let scene = model_scene(&one, None, 45.0, &dir.join("s"), &config()).unwrap();
    let grid = cloudfit_volume::read_volume(&scene.volume_path, None).unwrap();
    let [nx, ny, nz] = grid.dims();
    // Each voxel weighted by the solid angle it fills (1 / z^2): per ray the density is
    // symmetric about the mid-plane, but the far half holds more voxels a ray.
    let (mut mass, mut moment) = (0.0f64, 0.0f64);
    let mut lowest = f64::INFINITY;
    let base_slope = (1.0 - 2.0 * 73.0 / H as f64) * (22.5f64).to_radians().tan();
    for i in 0..nx {
        for j in 0..ny {
            for k in 0..nz {
                let d = f64::from(grid.get(i, j, k));
                let centre = grid.voxel_centre(i, j, k);
                mass += d / (centre.z * centre.z);
                moment += d / centre.z;
                if d > 0.5 {
                    lowest = lowest.min(centre.y - base_slope * centre.z);
                }
            }
        }
    }
    let mean_z = moment / mass;
    assert!(
        (mean_z - scene.mid_plane).abs() < 1.0,
        "the density's mean depth along the rays {mean_z} against the mid-plane {}",
        scene.mid_plane
    );
    // The big puff's base row is 72 (its centre's row 62 plus 10): the plane y = v z through
    // the camera and that row's lower edge (heights above it measured along y).
    assert!(lowest >= -0.5, "dense voxel {lowest} below the base");
    assert!(
        lowest < 3.0,
        "the densest part starts {lowest} above the base"
    );
}

#[test]
fn a_photo_without_cloud_is_refused_naming_it_and_nothing_is_written() {
    let dir = TempDir::new("nocloud");
    let photo = dir.join("clear.png");
    let sky = photo_with(W, H, |_, _| 0.0);
    write_png_codes(&photo, W, H, &sky.codes).unwrap();
    let out = dir.join("out");
    let error = run_model(&job(&photo, None, &out)).unwrap_err();
    assert!(matches!(error, ModelError::NoCloud { .. }), "{error:?}");
    assert!(error.to_string().contains("clear.png"), "{error}");
    assert!(!out.exists());
}

#[test]
fn an_empty_mask_is_refused_naming_it() {
    let dir = TempDir::new("emptymask");
    let photo = dir.join("photo.png");
    write_png_codes(&photo, W, H, &two_puffs().codes).unwrap();
    let mask = dir.join("black.png");
    write_mask_png(&mask, W, H, &vec![false; W * H]).unwrap();
    let out = dir.join("out");
    let error = run_model(&job(&photo, Some(&mask), &out)).unwrap_err();
    assert!(error.to_string().contains("black.png"), "{error}");
    assert!(!out.exists());
    // A mask too small to survive the working size, given in memory.
    let mut speck = vec![false; W * H];
    speck[60 * W + 60] = true;
    let small = ModelConfig {
        max_size: 40,
        ..config()
    };
    let error = model_scene(&two_puffs(), Some(&speck), 45.0, &out, &small).unwrap_err();
    assert!(matches!(error, ModelError::EmptyMask { .. }), "{error:?}");
    assert!(error.to_string().contains("working image"), "{error}");
}

#[test]
fn a_cloud_cut_by_the_frame_is_refused_naming_the_edges_unless_allowed() {
    let dir = TempDir::new("edge");
    let photo = dir.join("cut.png");
    let cut = photo_with(W, H, puff(10.0, 12.0, 40.0, 24.0, 10.0));
    write_png_codes(&photo, W, H, &cut.codes).unwrap();
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("keep.txt"), b"x").unwrap();
    let error = run_model(&job(&photo, None, &out)).unwrap_err();
    assert!(matches!(error, ModelError::CloudAtEdge { .. }), "{error:?}");
    let text = error.to_string();
    assert!(
        text.contains("cut.png") && text.contains("left and top edges"),
        "{text}"
    );
    let left: Vec<_> = std::fs::read_dir(&out).unwrap().collect();
    assert_eq!(left.len(), 1, "only the file that was there before");
    let mut allowed = job(&photo, None, &out);
    allowed.config.allow_cut = true;
    let scene = run_model(&allowed).unwrap();
    assert!(scene.footprint_iou > 0.85, "{}", scene.footprint_iou);
}

#[test]
fn a_failed_write_leaves_none_of_the_outputs() {
    let dir = TempDir::new("failwrite");
    let out = dir.join("out");
    // A folder where the scene file should go: the scene cannot be put in place.
    std::fs::create_dir_all(out.join(SCENE_FILE).join("inside")).unwrap();
    let error = model_scene(&two_puffs(), None, 45.0, &out, &config()).unwrap_err();
    assert!(error.to_string().contains(SCENE_FILE), "{error}");
    let mut left: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    left.sort();
    assert_eq!(left, [SCENE_FILE.to_string()]);
}

#[test]
fn bad_settings_are_refused_before_anything_is_done() {
    let out = std::env::temp_dir().join("cloudfit-model-never-written");
    for (config, field) in [
        (
            ModelConfig {
                resolution: 2,
                ..config()
            },
            "resolution",
        ),
        (
            ModelConfig {
                max_size: 4,
                ..config()
            },
            "max_size",
        ),
        (
            ModelConfig {
                detail: 3.0,
                ..config()
            },
            "detail",
        ),
        (
            ModelConfig {
                reference_extinction: 0.0,
                ..config()
            },
            "reference_extinction",
        ),
    ] {
        let error = model_scene(&two_puffs(), None, 45.0, &out, &config).unwrap_err();
        assert!(error.to_string().contains(field), "{error}");
    }
    let error = model_scene(&two_puffs(), None, 180.0, &out, &config()).unwrap_err();
    assert!(error.to_string().contains("field of view"), "{error}");
    assert!(!out.exists());
}

fn job(photo: &std::path::Path, mask: Option<&std::path::Path>, out: &std::path::Path) -> ModelJob {
    ModelJob {
        photo: photo.to_path_buf(),
        mask: mask.map(std::path::Path::to_path_buf),
        fov_y_deg: Some(45.0),
        out_dir: out.to_path_buf(),
        config: config(),
    }
}
