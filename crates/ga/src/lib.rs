//! cloudfit-ga.
#![deny(missing_docs)]
