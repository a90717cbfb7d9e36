//! Integration tests of cloudfit-scene: the file formats of docs/CONVENTIONS.md.

mod common;
mod conventions;
mod encoding;
mod mask;
mod output;
mod params_file;
mod photo;
mod properties;
mod scene_file;
