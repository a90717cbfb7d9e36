//! Integration tests of cloudfit-scene: the file formats of DESIGN section 4.

mod common;
mod encoding;
mod mask;
mod output;
mod params_file;
mod photo;
mod properties;
mod scene_file;
