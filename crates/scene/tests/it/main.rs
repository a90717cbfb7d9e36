//! Integration tests of cloudfit-scene: the file formats of DESIGN section 4.

mod common;
mod mask;
mod output;
mod params_file;
mod photo;
mod properties;
mod scene_file;
