//! vol (to be written).
