//! cloudfit-lightpath.
#![deny(missing_docs)]
