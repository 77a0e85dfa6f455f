//! Shared helpers for the workspace integration tests in `tests/tests/`.
pub use seafuse_fixtures::{fixture, repo_root};
