//! cloudfit-histogram.
#![deny(missing_docs)]
