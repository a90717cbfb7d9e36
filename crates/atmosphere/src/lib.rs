//! cloudfit-atmosphere.
#![deny(missing_docs)]
