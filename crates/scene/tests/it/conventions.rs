//! docs/CONVENTIONS.md and the README cannot drift from the parsers: every JSON example they show
//! parses, and the convention's examples are the ones these tests use.

use std::path::{Path, PathBuf};

use cloudfit_integrator::Params;
use cloudfit_scene::{parse_params, parse_scene};

use crate::common::EXAMPLE_SCENE;

fn repository_file(name: &str) -> (PathBuf, String) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(name);
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|error| panic!("read {}: {error}", path.display()));
    (path, text)
}

/// The fenced code blocks of a Markdown text whose info string is `json`.
fn json_blocks(markdown: &str) -> Vec<String> {
    let mut blocks = Vec::new();
    let mut current: Option<String> = None;
    for line in markdown.lines() {
        let fence = line.trim_start();
        match current.as_mut() {
            None if fence.starts_with("```") && fence.trim_start_matches('`').trim() == "json" => {
                current = Some(String::new());
            }
            None => {}
            Some(_) if fence.starts_with("```") => blocks.extend(current.take()),
            Some(block) => {
                block.push_str(line);
                block.push('\n');
            }
        }
    }
    assert!(current.is_none(), "a json block is not closed");
    blocks
}

/// Parses every JSON example of a Markdown file as a scene or a params file (by its first key)
/// and returns how many of each there were.
fn check_examples(name: &str) -> (Vec<String>, Vec<String>) {
    let (path, text) = repository_file(name);
    let (mut scenes, mut params) = (Vec::new(), Vec::new());
    for block in json_blocks(&text) {
        if block.contains("\"volume\"") {
            parse_scene(&block, Path::new("/base"), Path::new("scene.json")).unwrap_or_else(
                |error| panic!("{}: example scene: {error}\n{block}", path.display()),
            );
            scenes.push(block);
        } else {
            parse_params(&block, Path::new("params.json")).unwrap_or_else(|error| {
                panic!("{}: example params: {error}\n{block}", path.display())
            });
            params.push(block);
        }
    }
    (scenes, params)
}

#[test]
fn the_conventions_examples_parse_and_are_the_tests_examples() {
    let (scenes, params) = check_examples("docs/CONVENTIONS.md");
    assert_eq!(
        (scenes.len(), params.len()),
        (1, 1),
        "one example of each file"
    );
    let base = Path::new("/base");
    let documented = parse_scene(&scenes[0], base, Path::new("scene.json")).unwrap();
    let tested = parse_scene(EXAMPLE_SCENE, base, Path::new("scene.json")).unwrap();
    assert_eq!(documented, tested);
    let (documented, sun) = parse_params(&params[0], Path::new("params.json")).unwrap();
    let tested = Params {
        extinction: 0.42,
        albedo: 0.61,
        ambient: 0.18,
        air_extinction: [0.35, 0.62, 1.13],
    };
    assert_eq!((documented, sun), (tested, None));
}

#[test]
fn the_readme_examples_parse() {
    let (scenes, params) = check_examples("README.md");
    assert!(
        !scenes.is_empty() && !params.is_empty(),
        "the README shows both files"
    );
}

/// The `.json` files under `dir`, recursively, sorted.
fn json_files(dir: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    let mut pending = vec![dir.to_path_buf()];
    while let Some(dir) = pending.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                pending.push(path);
            } else if path.extension().is_some_and(|e| e == "json") {
                files.push(path);
            }
        }
    }
    files.sort();
    files
}

/// `path` with its `.` and `..` components resolved by name (no file system access).
fn lexically_normal(path: &Path) -> PathBuf {
    use std::path::Component;
    let mut out = PathBuf::new();
    for component in path.components() {
        match component {
            Component::CurDir => {}
            Component::ParentDir => {
                if !out.pop() {
                    out.push("..");
                }
            }
            other => out.push(other),
        }
    }
    out
}

#[test]
fn every_shipped_scene_parses_and_points_inside_the_repository() {
    let root = lexically_normal(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."));
    let mut scenes = 0;
    for folder in ["examples", "testdata"] {
        for path in json_files(&root.join(folder)) {
            let text = std::fs::read_to_string(&path).unwrap();
            let value: serde_json::Value = serde_json::from_str(&text).unwrap();
            if value.get("volume").is_none() {
                continue; // a params file
            }
            let scene = parse_scene(&text, path.parent().unwrap(), &path)
                .unwrap_or_else(|error| panic!("{error}"));
            let volume = lexically_normal(&scene.volume_path());
            assert!(
                volume.starts_with(&root),
                "{}: the volume {} lies outside the repository; ship a path inside it (a \
                 git-ignored folder for data that is downloaded)",
                path.display(),
                scene.volume.path.display()
            );
            scenes += 1;
        }
    }
    assert!(scenes >= 4, "found only {scenes} scenes");
}
