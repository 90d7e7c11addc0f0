//! No code: this crate's dependency list is what it is for (see its Cargo.toml).
