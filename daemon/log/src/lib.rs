//! seafuse-log: the crash-safe MCAP log, everything received, raw, and
//! everything the pipeline made of it. Synchronous: the service runs the
//! writer on a thread of its own (`seafuse_service::sink`).
//!
//! # Channels
//! | topic | schema (encoding) | log time |
//! |---|---|---|
//! | `/raw/<sensor>` | `seafuse.RawBytes` (protobuf: `bytes data = 1; uint64 rx_mono_ns = 2`) | host UTC receive time |
//! | `/mbes/swath` | `foxglove.PointCloud` (JSON, points base64, f64 x/y/z exact) | ping time |
//! | `/nav/pose` | `foxglove.PoseInFrame` (JSON) | pose time |
//! | `/nav/fix` | `foxglove.LocationFix` (JSON) | fix time |
//! | `/log` | `foxglove.Log` (JSON) | line time |
//! | `/registration/correction` | `seafuse.RegistrationUpdate` (JSON, see `onboard::Update`, without `seconds`) | update data time |
//! | `/registration/timing` | `seafuse.<topic>` (JSON: `time_utc_ns`, `kind`, `seconds` of host compute, `soundings_in_map`, `accepted`); diagnostics, the only registration topic not identical between replays | update data time |
//! | `/mbes/fused` | `foxglove.PointCloud` (JSON, f32 points from the vehicle, layout in `registration.rs`) | ping time |
//! | `/tf` | `foxglove.FrameTransforms` (JSON, see `frames.rs`), with every pose | pose time |
//! | `/coverage/grid`, `/change/grid` | `foxglove.Grid` (JSON, f32 cells base64, in `mission`; see `grid.rs`), with each modem summary | summary data time |
//! | `/model/points`, `/model/tf` | `foxglove.PointCloud` (f32, frame `model`) and `foxglove.FrameTransforms` (`mission` → `model`), once, see `model.rs` | first pose time |
//! | `/nav/track` | `foxglove.PosesInFrame` (JSON, the track in `mission`, every 10 s) | pose time |
//! | others (`/health`, `/health/modem`, `/raw_events`) | `seafuse.<topic>`, the JSON Schema of `encode/topics.rs` (JSON) | caller's time |
//!
//! Every file starts with the metadata records `seafuse` (vehicle, start,
//! version) and, from the service, `seafuse.config` (the configuration as
//! TOML, key `seafused.toml`). A file the writer closes or rotates ends
//! with `seafuse.totals` ([`FileTotals`]: its soundings, their bounds and
//! its corrections), so an export reads it in one pass.
//!
//! Publish time equals log time. Every processed message carries, beside
//! Foxglove's fields, a `seafuse_*` object with its values exact (see
//! `encode/`), so [`LogReader`] gives back bit-identical values.
//!
//! # Durability
//! Chunks are zstd-compressed in memory and appended whole; nothing written
//! is ever rewritten. A chunk is closed, flushed and synced (fdatasync by
//! default, `log.fsync`) at least every `log.flush_period_s` and at
//! `log.chunk_size_kib`. A SIGKILL or power cut therefore leaves a valid
//! prefix: every closed chunk reads with any streaming MCAP reader, and
//! [`recover()`] (`seafuse recover`) rewrites it into a finished file. Files
//! rotate by size and by the span of their messages' log times; names come
//! from `log.file_name` with vehicle and UTC start and never overwrite.
//!
//! # Failure
//! A write error (full disk) or free space under `log.min_free_mib` stops
//! logging: [`LogWriter`] turns [`LogState::Failed`] with the reason, logs
//! it once at error level, and from then on counts messages as dropped.
//! Nothing panics, and the caller keeps running.
//!
//! # Using it
//! [`LogWriter`] writes one file set; the service's log thread
//! (`seafuse_service::sink`) owns it so that a chunk close (a zstd frame
//! end plus one `fdatasync`) never stalls the ping path. Replay and export
//! read with [`LogReader`] and [`LogMessage::decode`].
//!
//! # Costs (see `daemon/log/benches/log.rs`)
//! Per message, after warm-up: no allocation for raw, pose, fix and log
//! lines beyond the library's index entry; swaths reuse their point,
//! base64 and JSON buffers.

mod encode;
mod frame;
mod frames;
mod grid;
mod layout;
mod mcap_reason;
mod model;
mod reader;
mod recover;
mod registration;
mod ros2;
mod storage;
mod summary;
mod totals;
mod writer;

pub use encode::{
    Base64Error, DecodeError, Fix, JsonSchema, LogLevel, LogLine, POINT_STRIDE, PoseRecord,
    RawError, SwathCount, decode_fix, decode_log, decode_pose, decode_raw, decode_swath,
    swath_count,
};
pub use frame::{MAX_CHUNK_BYTES, MAX_RECORD_BYTES};
pub use frames::{
    MISSION_FRAME, SONAR_FRAME, SonarMount, TF_TOPIC, TRACK_TOPIC, VEHICLE_FRAME, mission_origin,
};
pub use grid::{CHANGE_GRID_TOPIC, COVERAGE_GRID_TOPIC, GridRecord};
pub use model::{MAX_MODEL_POINTS, MODEL_FRAME, MODEL_TF_TOPIC, MODEL_TOPIC, ModelRecord};
pub use reader::{ChannelInfo, Damage, Decoded, LogMessage, LogReadError, LogReader, RawRecord};
pub use recover::{RecoverError, RecoverReport, recover, recover_to};
pub use registration::{
    FUSED_STRIDE, FUSED_TOPIC, REGISTRATION_TIMING_TOPIC, REGISTRATION_TOPIC, decode_correction,
    fused_origin, fused_points,
};
pub use ros2::{
    ROS2_FORMAT, ROS2_POINT_STEP, Ros2Error, Ros2Report, Ros2Type, convert_to_ros2, ros2_live,
    ros2_type,
};
pub use storage::{
    DirStorage, NewFile, Storage, file_name, free_bytes, log_files_in, probe_writable,
    sort_log_files, utc_stamp,
};
pub use summary::{read_totals, read_totals_from};
pub use totals::{FileTotals, TOTALS_METADATA, TotalsError};
pub use writer::{
    ChunkClock, ConvertError, Converted, ConvertedFormat, ConvertedHealth, Converter, FIX_TOPIC,
    LOG_TOPIC, LogError, LogHealth, LogSettings, LogState, LogWriter, MessageTap, POSE_TOPIC,
    RAW_PREFIX, SIDE_QUEUE_BYTES, SWATH_TOPIC, SideMode, TappedChannel,
};
