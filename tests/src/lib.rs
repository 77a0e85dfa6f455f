//! Shared helpers for the workspace integration tests in `tests/tests/`.
//! Those tests are declared as `[[test]]` targets of the `seafuse-cli`
//! package so that Cargo builds the binaries they run; they find them with
//! `env!("CARGO_BIN_EXE_seafused")`.

pub use seafuse_fixtures::{fixture, repo_root};
