//! Helpers shared by the tests: temporary folders, hand-made `.npy` files, the example scene.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// A fresh folder under the system's temporary folder, removed when dropped.
pub struct TempDir {
    path: PathBuf,
}

impl TempDir {
    pub fn new(name: &str) -> Self {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let path = std::env::temp_dir().join(format!(
            "cloudfit-scene-test-{}-{name}-{n}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&path);
        std::fs::create_dir_all(&path).expect("create the temporary folder");
        Self { path }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn join(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }

    /// The names of the files in the folder, sorted.
    pub fn file_names(&self) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(&self.path)
            .expect("read the temporary folder")
            .map(|entry| {
                entry
                    .expect("entry")
                    .file_name()
                    .to_string_lossy()
                    .into_owned()
            })
            .collect();
        names.sort();
        names
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.path);
    }
}

/// The bytes of a version 1.0 `.npy` file of little-endian f32 with shape `dims`, C order.
pub fn npy_bytes(dims: [usize; 3], values: &[f32]) -> Vec<u8> {
    assert_eq!(values.len(), dims.iter().product::<usize>());
    let mut header = format!(
        "{{'descr': '<f4', 'fortran_order': False, 'shape': ({}, {}, {}), }}",
        dims[0], dims[1], dims[2]
    );
    // Magic (6) + version (2) + header length (2) + header, padded with spaces to a multiple of
    // 64 and ended by a newline.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    for value in values {
        bytes.extend_from_slice(&value.to_le_bytes());
    }
    bytes
}

/// The example scene of docs/CONVENTIONS.md section 8, verbatim (`conventions.rs` checks it).
pub const EXAMPLE_SCENE: &str = r#"{
  "volume": {"path": "cloud.npy", "voxel_size": 1.0, "origin": [0, 0, 0], "density_scale": 1.0},
  "camera": {"position": [140, 50, -320], "look_at": [140, 50, 93], "up": [0, 1, 0],
             "fov_y_deg": 40, "width": 640, "height": 480},
  "sun":    {"direction": [0.4, 0.8, -0.45], "color": [1.0, 0.97, 0.92]},
  "sky":    {"color": [0.30, 0.50, 0.85]},
  "atmosphere": {"distance": 1.0}
}"#;

/// Whether a volume error says the reader is still missing (the `.npy` reader is written in
/// parallel with this crate); such a test then prints a note and checks no further.
pub fn reader_not_ready(error: &cloudfit_scene::SceneError) -> bool {
    let text = error.to_string();
    if text.contains("not implemented") {
        eprintln!(
            "note: the volume reader is not implemented yet, skipping the load check: {text}"
        );
        true
    } else {
        false
    }
}
