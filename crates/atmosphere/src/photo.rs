//! The sky and cloud of a photograph (to be written).
