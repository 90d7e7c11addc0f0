//! Empty: it exists so that the `[build-dependencies]` of this crate are compiled for the host,
//! where they unify the features of the host crates (see Cargo.toml).
fn main() {}
