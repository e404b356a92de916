//! The `tramline` program.

fn main() {}
