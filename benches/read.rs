//! Reading benchmark (placeholder until the reader lands).
fn main() {}
