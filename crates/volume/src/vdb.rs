//! vdb (to be written).
