//! `[registration]`: registration against the photogrammetry model.

use crate::Validator;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RegistrationConfig {
    /// The photogrammetry model (PLY, XYZ, LAS/LAZ); none disables registration.
    pub model: Option<PathBuf>,
}

impl RegistrationConfig {
    pub(crate) fn validate(&self, _v: &mut Validator) {}
}
