//! `[filters]`: the swath filter chain.

use crate::Validator;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FiltersConfig {}

impl FiltersConfig {
    pub(crate) fn validate(&self, _v: &mut Validator) {}
}
