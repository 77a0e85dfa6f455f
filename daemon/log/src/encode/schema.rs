//! The JSON schemas of the processed channels (compact; Foxglove keys on
//! the schema name).

/// The schema a JSON channel declares: the name readers key on and the
/// JSON Schema text stored with it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JsonSchema {
    pub name: &'static str,
    pub text: &'static str,
}

/// The schema of a JSON channel that declares nothing but being an object.
pub(crate) const OBJECT_SCHEMA: &str = r#"{"type":"object"}"#;

pub(crate) const POINT_CLOUD: JsonSchema =
    JsonSchema { name: "foxglove.PointCloud", text: POINT_CLOUD_SCHEMA };
pub(crate) const POSE_IN_FRAME: JsonSchema =
    JsonSchema { name: "foxglove.PoseInFrame", text: POSE_IN_FRAME_SCHEMA };
pub(crate) const LOCATION_FIX: JsonSchema =
    JsonSchema { name: "foxglove.LocationFix", text: LOCATION_FIX_SCHEMA };
pub(crate) const LOG: JsonSchema = JsonSchema { name: "foxglove.Log", text: LOG_SCHEMA };
pub(crate) const FRAME_TRANSFORMS: JsonSchema =
    JsonSchema { name: "foxglove.FrameTransforms", text: FRAME_TRANSFORMS_SCHEMA };
pub(crate) const POSES_IN_FRAME: JsonSchema =
    JsonSchema { name: "foxglove.PosesInFrame", text: POSES_IN_FRAME_SCHEMA };

const POINT_CLOUD_SCHEMA: &str = r#"{"title":"foxglove.PointCloud","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"frame_id":{"type":"string"},"pose":{"type":"object","properties":{"position":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"orientation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}},"point_stride":{"type":"integer"},"fields":{"type":"array","items":{"type":"object","properties":{"name":{"type":"string"},"offset":{"type":"integer"},"type":{"type":"integer"}}}},"data":{"type":"string","contentEncoding":"base64"},"seafuse_swath":{"type":"object","description":"/mbes/swath: exact swath header; f64 values as round-trip decimal strings"},"seafuse_fused":{"type":"object","description":"/mbes/fused: ping, time, UTM zone and the correction applied (row-major 4x4)"}},"required":["timestamp","frame_id","pose","point_stride","fields","data"]}"#;

const POSE_IN_FRAME_SCHEMA: &str = r#"{"title":"foxglove.PoseInFrame","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"frame_id":{"type":"string"},"pose":{"type":"object","properties":{"position":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"orientation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}},"seafuse_pose":{"type":"object","description":"exact vehicle pose; f64 values as round-trip decimal strings"},"utm_zone":{"type":"integer"}},"required":["timestamp","frame_id","pose","seafuse_pose","utm_zone"]}"#;

const LOCATION_FIX_SCHEMA: &str = r#"{"title":"foxglove.LocationFix","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"frame_id":{"type":"string"},"latitude":{"type":"number"},"longitude":{"type":"number"},"altitude":{"type":["number","null"],"description":"metres above the WGS84 ellipsoid; null (NaN) when unknown"},"position_covariance":{"type":"array","items":{"type":"number"},"minItems":9,"maxItems":9},"position_covariance_type":{"type":"integer"},"seafuse_fix":{"type":"object","description":"exact fix; f64 values as round-trip decimal strings"},"time_utc_ns":{"type":"integer"}},"required":["timestamp","frame_id","latitude","longitude","altitude","position_covariance","position_covariance_type"]}"#;

const LOG_SCHEMA: &str = r#"{"title":"foxglove.Log","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"level":{"type":"integer","description":"1 debug, 2 info, 3 warning, 4 error, 5 fatal"},"message":{"type":"string"},"name":{"type":"string"},"file":{"type":"string"},"line":{"type":"integer"},"time_utc_ns":{"type":"integer"}},"required":["timestamp","level","message","name"]}"#;

const FRAME_TRANSFORMS_SCHEMA: &str = r#"{"title":"foxglove.FrameTransforms","type":"object","properties":{"transforms":{"type":"array","items":{"type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}},"required":["sec","nsec"]},"parent_frame_id":{"type":"string"},"child_frame_id":{"type":"string"},"translation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}},"required":["x","y","z"]},"rotation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}},"required":["x","y","z","w"]}},"required":["timestamp","parent_frame_id","child_frame_id","translation","rotation"]}}},"required":["transforms"]}"#;

const POSES_IN_FRAME_SCHEMA: &str = r#"{"title":"foxglove.PosesInFrame","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}},"required":["sec","nsec"]},"frame_id":{"type":"string"},"poses":{"type":"array","items":{"type":"object","properties":{"position":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}},"required":["x","y","z"]},"orientation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}},"required":["x","y","z","w"]}},"required":["position","orientation"]}}},"required":["timestamp","frame_id","poses"]}"#;
