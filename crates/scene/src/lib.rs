//! cloudfit-scene.
#![deny(missing_docs)]
