//! The `cloudfit` command-line tool.
fn main() {}
