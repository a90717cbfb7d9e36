//! Integration tests of cloudfit-histogram: exact sRGB encoding, histogram construction and the
//! similarity of eq. 5.

mod histogram;
mod srgb;
