//! Integration tests of `cloudfit-model`: one binary, a module a concern.

mod exif;
mod model;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use cloudfit_scene::Photo;

/// A fresh folder under the system's temporary folder, removed on drop.
pub struct TempDir {
    path: PathBuf,
}

impl TempDir {
    /// A new, empty folder whose name holds `label`, the process id and a counter.
    pub fn new(label: &str) -> Self {
        static COUNTER: AtomicUsize = AtomicUsize::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let path =
            std::env::temp_dir().join(format!("cloudfit-model-{label}-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&path);
        std::fs::create_dir_all(&path).expect("create a temporary folder");
        Self { path }
    }

    /// `name` inside the folder.
    pub fn join(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.path);
    }
}

/// The sRGB code of a linear value.
pub fn code(linear: f64) -> u8 {
    let v = linear.clamp(0.0, 1.0);
    let encoded = if v < 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    };
    (255.0 * encoded + 0.5).floor() as u8
}

/// A blue gradient sky of `width x height` with, where `cloud(x, y)` gives an opacity, a
/// white-grey cloud over it: `photo = opacity * (0.75 + 0.15 * shade) + (1 - opacity) * sky`.
pub fn photo_with(width: usize, height: usize, cloud: impl Fn(f64, f64) -> f64) -> Photo {
    let codes = (0..width * height)
        .map(|p| {
            let (x, y) = ((p % width) as f64, (p / width) as f64);
            let up = 1.0 - y / height as f64;
            let sky = [0.12 + 0.1 * (1.0 - up), 0.25 + 0.1 * (1.0 - up), 0.75];
            let opacity = cloud(x, y).clamp(0.0, 1.0);
            let shade = (x * 0.21).sin() * (y * 0.17).cos();
            let own = 0.72 + 0.12 * shade;
            let colour = [1.0, 0.97, 0.92];
            std::array::from_fn(|c| code(opacity * own * colour[c] + (1.0 - opacity) * sky[c]))
        })
        .collect();
    Photo {
        width,
        height,
        codes,
    }
}

/// An elliptic puff of semi-axes `(a, b)` centred at `(cx, cy)`, flat below `base` rows under
/// its centre, opaque inside with a 2-pixel translucent rim.
pub fn puff(cx: f64, cy: f64, a: f64, b: f64, base: f64) -> impl Fn(f64, f64) -> f64 {
    move |x, y| {
        if y > cy + base {
            return 0.0;
        }
        let r = ((x - cx) / a).hypot((y - cy) / b);
        let edge = (1.0 - r) * a.min(b);
        (edge / 2.0).clamp(0.0, 1.0)
    }
}
