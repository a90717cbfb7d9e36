//! Integration tests of cloudfit-atmosphere.

mod photo;
