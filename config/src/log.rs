//! `[log]`: the crash-safe MCAP log.

use crate::Validator;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// What the log asks of the disk after each chunk is closed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FsyncPolicy {
    /// `fdatasync` after every chunk: the data (not the access times) is on
    /// the medium before the next chunk starts. One call per flush period
    /// (a few ms on eMMC/SSD), so a power cut loses at most one period.
    Data,
    /// `fsync` after every chunk (metadata too): slightly dearer, for file
    /// systems where the file size is only durable with a full sync.
    Full,
    /// Leave it to the kernel's writeback (up to ~30 s on Linux defaults):
    /// a SIGKILL loses nothing already flushed, a power cut may lose more.
    None,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LogConfig {
    /// Directory for MCAP files.
    pub dir: PathBuf,
    /// Close and flush the open chunk at least this often, seconds: the most a power cut can lose.
    pub flush_period_s: f64,
    /// Close a chunk early once this much uncompressed data is in it, KiB.
    pub chunk_size_kib: u64,
    /// Start a new file past this size, MiB.
    pub rotate_size_mib: u64,
    /// Start a new file past this duration, seconds.
    pub rotate_duration_s: f64,
    /// zstd level for chunks.
    pub zstd_level: i32,
    /// Disk sync after each chunk.
    pub fsync: FsyncPolicy,
    /// Stop logging (finishing the file cleanly, loud in health) when the
    /// log directory's file system has less than this free, MiB.
    pub min_free_mib: u64,
    /// Data waiting for the log writer thread, KiB. Past it, raw data
    /// waits (the pipeline slows, sources back up: raw is never dropped
    /// before it is logged) and processed outputs are dropped and counted.
    pub queue_kib: u64,
    /// After logging failed (full disk), try again this often, seconds;
    /// a retry starts a new file once free space is back above `min_free_mib`.
    pub retry_period_s: f64,
    /// File name: `{vehicle}` and `{utc}` (start time of the file,
    /// `YYYYMMDDTHHMMSSZ`) are replaced; must contain `{utc}` and end in `.mcap`.
    pub file_name: String,
    /// Also write each file as a rosbag2 MCAP beside it
    /// (`<name>.ros2.mcap`: `cdr` messages, `ros2msg` schemas, the
    /// conversion `seafuse convert --ros2` makes), live, for vehicles
    /// whose software stack is ROS 2.
    pub ros2: bool,
}

impl Default for LogConfig {
    fn default() -> Self {
        Self {
            dir: PathBuf::from("/var/lib/seafuse/log"),
            flush_period_s: 2.0,
            chunk_size_kib: 4096,
            rotate_size_mib: 1024,
            rotate_duration_s: 3600.0,
            zstd_level: 3,
            fsync: FsyncPolicy::Data,
            min_free_mib: 256,
            queue_kib: 64 * 1024,
            retry_period_s: 10.0,
            file_name: "{vehicle}_{utc}.mcap".to_string(),
            ros2: false,
        }
    }
}

impl LogConfig {
    pub(crate) fn validate(&self, v: &mut Validator) {
        v.check(!self.dir.as_os_str().is_empty(), "log.dir", "\"\"", "must be a directory path");
        v.range("log.flush_period_s", self.flush_period_s, 0.05, 5.0);
        v.int_range("log.chunk_size_kib", self.chunk_size_kib, 64, 1 << 20);
        v.int_range("log.rotate_size_mib", self.rotate_size_mib, 1, 1 << 20);
        v.range("log.rotate_duration_s", self.rotate_duration_s, 10.0, 86400.0);
        v.int_range("log.zstd_level", self.zstd_level, 1, 19);
        v.check(
            self.min_free_mib <= 1 << 20,
            "log.min_free_mib",
            self.min_free_mib,
            "must be at most 1048576",
        );
        v.int_range("log.queue_kib", self.queue_kib, 64, 4 << 20);
        v.range("log.retry_period_s", self.retry_period_s, 0.1, 3600.0);
        let name = &self.file_name;
        let ok = name.contains("{utc}")
            && name.ends_with(".mcap")
            && !name.contains('/')
            && !name.contains('\0')
            && !name.starts_with('.');
        v.check(
            ok,
            "log.file_name",
            name,
            "must contain {utc}, end in .mcap, and be a plain file name (no '/', not hidden)",
        );
        v.check(
            !name.ends_with(".ros2.mcap"),
            "log.file_name",
            name,
            "must not end in .ros2.mcap: that names the ROS 2 files written beside the logs \
             (log.ros2), which log directories leave out, so every log would be hidden",
        );
    }
}

#[cfg(test)]
mod tests {
    use crate::Config;

    #[test]
    fn log_keys_parse_and_validate() {
        let c = Config::from_toml_str(
            "[log]\nfsync = \"full\"\nmin_free_mib = 10\nfile_name = \"{vehicle}-{utc}.mcap\"\nros2 = true\n",
            "t.toml",
        )
        .unwrap();
        assert_eq!(c.log.fsync, super::FsyncPolicy::Full);
        assert_eq!(c.log.min_free_mib, 10);
        assert!(c.log.ros2 && !super::LogConfig::default().ros2);
    }

    #[test]
    fn queue_and_retry_are_checked() {
        let e = crate::validate::problems("[log]\nqueue_kib = 1\nretry_period_s = 0.0\n");
        assert!(e.contains("log.queue_kib = 1"), "{e}");
        assert!(e.contains("log.retry_period_s = 0"), "{e}");
    }

    #[test]
    fn bad_file_name_is_named() {
        let err = Config::from_toml_str("[log]\nfile_name = \"x/{utc}.mcap\"\n", "t.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("log.file_name"), "{err}");
        let err = Config::from_toml_str("[log]\nfile_name = \"fixed.mcap\"\n", "t.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("log.file_name"), "{err}");
        let err = Config::from_toml_str("[log]\nfile_name = \"{utc}.ros2.mcap\"\n", "t.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("log.file_name") && err.contains(".ros2.mcap"), "{err}");
        let err = Config::from_toml_str("[log]\nfsync = \"sometimes\"\n", "t.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("fsync"), "{err}");
    }
}
