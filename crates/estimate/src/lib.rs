//! cloudfit-estimate.
#![deny(missing_docs)]
