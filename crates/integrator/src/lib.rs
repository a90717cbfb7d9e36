//! cloudfit-integrator.
#![deny(missing_docs)]
