//! Why a message does not decode back into the value that was written.

use super::base64::Base64Error;
use super::raw::RawError;

#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    /// Not the JSON of its schema (the parser names line and column).
    #[error(transparent)]
    Json(#[from] serde_json::Error),
    #[error(transparent)]
    Raw(#[from] RawError),
    #[error("point_stride {stride} is not seafuse's {expected}")]
    PointStride { stride: u32, expected: usize },
    #[error("point fields are not seafuse's swath layout")]
    PointFields,
    #[error(transparent)]
    PointData(#[from] Base64Error),
    #[error("point data is {bytes} bytes, not a multiple of {stride}")]
    PointDataLength { bytes: usize, stride: usize },
    #[error("truncated sounding")]
    TruncatedSounding,
    #[error("timestamp out of range")]
    Timestamp,
    #[error("log level {0}")]
    LogLevel(u8),
    /// A `/registration/correction` message that is JSON but not an update
    /// (the message names the field).
    #[error(transparent)]
    Correction(#[from] seafuse_core::onboard::update::CorrectionError),
    #[error("no decoder for schema {schema:?} in {encoding:?}")]
    NoDecoder { schema: String, encoding: String },
}
