//! What goes into each channel, byte for byte, and back.
//!
//! Processed channels are JSON with Foxglove's well-known schema names, so
//! the file opens in Foxglove as it is. Where Foxglove's fields cannot hold
//! a value exactly (quaternions, JSON floats that a parser may round by one
//! ulp, NaN altitudes), an extra `seafuse_*` object carries the exact value
//! with each `f64` written as its shortest round-trip decimal *string*
//! (`"NaN"` included); Foxglove ignores the extra key, and [`super::LogReader`]
//! reads the exact values back.
//!
//! Raw channels are protobuf `seafuse.RawBytes { bytes data = 1; uint64
//! rx_mono_ns = 2; }` with its `FileDescriptorSet` as schema: Foxglove shows
//! it, any protobuf tool decodes it, and the sensor bytes sit contiguous and
//! untouched after a 2-6 byte prefix.

mod base64;
mod error;
mod exact;
mod line;
mod model;
mod nav;
mod raw;
mod schema;
mod swath;
mod topics;

pub use base64::Base64Error;

/// Frame names every message uses (the tree itself is `crate::frames`'s):
/// kept with the encoders, which name the vehicle frame in `/nav/fix`.
pub const MISSION_FRAME: &str = "mission";
pub const VEHICLE_FRAME: &str = "vehicle";
pub const SONAR_FRAME: &str = "sonar";
pub(crate) use base64::{base64_decode, base64_encode};
pub use error::DecodeError;
pub(crate) use exact::{Quaternion, Time, Vector3, utm_frame};
pub use line::decode_log;
pub(crate) use line::encode_log;
pub use line::{LogLevel, LogLine};
pub use model::{MAX_MODEL_POINTS, ModelRecord};
pub use nav::{Fix, PoseRecord};
pub use nav::{decode_fix, decode_pose};
pub(crate) use nav::{encode_fix, encode_pose};
pub(crate) use raw::{RAW_SCHEMA, raw_prefix, raw_suffix};
pub use raw::{RawError, decode_raw};
pub use schema::JsonSchema;
pub(crate) use schema::{
    FRAME_TRANSFORMS, LOCATION_FIX, LOG, OBJECT_SCHEMA, POINT_CLOUD, POSE_IN_FRAME, POSES_IN_FRAME,
};
pub use swath::POINT_STRIDE;
pub(crate) use swath::{FLOAT32, UINT8, UINT16, UINT32};
pub(crate) use swath::{PackedField, SwathEncoder};
pub use swath::{SwathCount, decode_swath, swath_count};
pub(crate) use topics::{REGISTRATION_UPDATE, known as known_schema};
