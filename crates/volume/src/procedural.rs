//! procedural (to be written).
