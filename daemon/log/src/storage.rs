//! Where log files go: a directory on the vehicle's disk, or (in tests) a
//! sink that fails like a full disk.

use seafuse_config::FsyncPolicy;
use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// One freshly created log file.
pub struct NewFile {
    pub path: PathBuf,
    pub writer: Box<dyn Write + Send>,
    /// Makes what was written durable, per the fsync policy.
    pub sync: Box<dyn FnMut(FsyncPolicy) -> io::Result<()> + Send>,
}

/// Creates log files and reports free space. The writer owns one, so the
/// full-disk path can be tested without filling a real disk.
pub trait Storage: Send {
    /// Creates a new file named `name` (never overwriting one).
    fn create(&mut self, name: &str) -> io::Result<NewFile>;
    /// Bytes available to this process on the file system, if known.
    fn free_bytes(&self) -> Option<u64>;
}

/// Log files in a directory.
#[derive(Debug, Clone)]
pub struct DirStorage {
    dir: PathBuf,
}

impl DirStorage {
    /// Uses `dir`, creating it if needed, once a file could be made in it:
    /// a directory found read-only only at the first log file would let a
    /// dive start without a log.
    pub fn new(dir: &Path) -> io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        probe_writable(dir)?;
        Ok(Self { dir: dir.to_path_buf() })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

/// Creates and removes a probe file in `dir`. Making a file is the one test
/// that answers alike for root (which `access(W_OK)` waves through
/// permission bits), ACLs, read-only mounts and a unit's sandbox.
pub fn probe_writable(dir: &Path) -> io::Result<()> {
    let probe = dir.join(format!(".seafuse-probe-{}", std::process::id()));
    OpenOptions::new().write(true).create(true).truncate(true).open(&probe)?;
    std::fs::remove_file(&probe)
}

/// Sorts log file paths in the order they were started: by name, with a
/// same-second `-1`, `-2`, ... after the file it follows (plain name order
/// would put `x-1.mcap` before `x.mcap`).
pub fn sort_log_files(files: &mut [std::path::PathBuf]) {
    fn key(p: &Path) -> (String, u32) {
        let stem = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        match stem.rsplit_once('-') {
            Some((head, n)) if !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()) => {
                (head.to_string(), n.parse().unwrap_or(u32::MAX))
            }
            _ => (stem, 0),
        }
    }
    files.sort_by_cached_key(|p| key(p));
}

/// How the name of a ROS 2 file (`log.ros2`) ends.
pub const ROS2_SUFFIX: &str = ".ros2.mcap";

/// The `.mcap` files of a log directory, in the order they were started.
pub fn log_files_in(dir: &Path) -> io::Result<Vec<std::path::PathBuf>> {
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        // Not the ROS 2 files `log.ros2` writes beside the log's own.
        let ros2 = path.file_name().is_some_and(|n| n.to_string_lossy().ends_with(ROS2_SUFFIX));
        if path.extension().is_some_and(|e| e == "mcap") && !ros2 {
            files.push(path);
        }
    }
    sort_log_files(&mut files);
    Ok(files)
}

impl Storage for DirStorage {
    fn create(&mut self, name: &str) -> io::Result<NewFile> {
        // A ROS 2 file (`log.ros2`) keeps its whole suffix: `X-1.ros2.mcap`
        // stays out of `log_files_in`, where `X.ros2-1.mcap` would not.
        let (stem, ext) = match name.strip_suffix(ROS2_SUFFIX) {
            Some(stem) => (stem, ROS2_SUFFIX.trim_start_matches('.')),
            None => name.rsplit_once('.').unwrap_or((name, "")),
        };
        // Two files starting in the same second (rotation after a restart)
        // get `-1`, `-2`, ...: an existing log is never overwritten.
        for n in 0u32..1000 {
            let candidate = if n == 0 { name.to_string() } else { format!("{stem}-{n}.{ext}") };
            let path = self.dir.join(&candidate);
            match OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(file) => {
                    let syncer = file.try_clone()?;
                    let mut dir_synced = false;
                    let dir = self.dir.clone();
                    let sync = move |policy: FsyncPolicy| -> io::Result<()> {
                        match policy {
                            FsyncPolicy::None => return Ok(()),
                            FsyncPolicy::Data => syncer.sync_data()?,
                            FsyncPolicy::Full => syncer.sync_all()?,
                        }
                        // The new directory entry must be durable too, once.
                        if !dir_synced {
                            File::open(&dir)?.sync_all()?;
                            dir_synced = true;
                        }
                        Ok(())
                    };
                    return Ok(NewFile {
                        path,
                        writer: Box::new(BufWriter::with_capacity(256 * 1024, file)),
                        sync: Box::new(sync),
                    });
                }
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(e),
            }
        }
        Err(io::Error::new(io::ErrorKind::AlreadyExists, format!("{name}: 1000 files already")))
    }

    fn free_bytes(&self) -> Option<u64> {
        free_bytes(&self.dir)
    }
}

/// Free bytes for an unprivileged writer on the file system holding `path`.
pub fn free_bytes(path: &Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(path.as_os_str().as_bytes()).ok()?;
    let mut st = std::mem::MaybeUninit::<libc::statvfs>::zeroed();
    // SAFETY: `c` is a valid NUL-terminated path and `st` is writable memory
    // of the right type; statvfs only writes into it.
    let rc = unsafe { libc::statvfs(c.as_ptr(), st.as_mut_ptr()) };
    if rc != 0 {
        return None;
    }
    // SAFETY: statvfs returned 0, so it filled the struct.
    let st = unsafe { st.assume_init() };
    Some(st.f_bavail.saturating_mul(st.f_frsize))
}

/// `YYYYMMDDTHHMMSSZ` for a UTC time in nanoseconds since the epoch.
pub fn utc_stamp(utc_ns: i64) -> String {
    let secs = utc_ns.div_euclid(1_000_000_000);
    let days = secs.div_euclid(86_400);
    let tod = secs.rem_euclid(86_400);
    let (y, m, d) = civil_from_days(days);
    format!("{y:04}{m:02}{d:02}T{:02}{:02}{:02}Z", tod / 3600, tod / 60 % 60, tod % 60)
}

/// Proleptic Gregorian date of a day count since 1970-01-01 (H. Hinnant's
/// algorithm), so no date crate is needed for a file name.
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

/// The file name for a log starting at `utc_ns`.
pub fn file_name(pattern: &str, vehicle: &str, utc_ns: i64) -> String {
    pattern.replace("{vehicle}", vehicle).replace("{utc}", &utc_stamp(utc_ns))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_stamps() {
        assert_eq!(utc_stamp(0), "19700101T000000Z");
        // 2026-12-11T08:03:43Z
        assert_eq!(utc_stamp(1_796_976_223_000_000_000), "20261211T080343Z");
        // 2000-02-29T23:59:59Z
        assert_eq!(utc_stamp(951_868_799_999_999_999), "20000229T235959Z");
        assert_eq!(file_name("{vehicle}_{utc}.mcap", "gavia", 0), "gavia_19700101T000000Z.mcap");
    }

    #[test]
    fn never_overwrites() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = DirStorage::new(dir.path()).unwrap();
        let a = s.create("x.mcap").unwrap();
        let b = s.create("x.mcap").unwrap();
        assert_ne!(a.path, b.path);
        assert!(b.path.ends_with("x-1.mcap"));
        assert!(s.free_bytes().unwrap() > 0);
    }

    #[test]
    fn a_second_ros2_file_of_a_name_is_still_not_a_log() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = DirStorage::new(dir.path()).unwrap();
        let _stale = s.create("x.ros2.mcap").unwrap();
        let b = s.create("x.ros2.mcap").unwrap();
        assert!(b.path.ends_with("x-1.ros2.mcap"), "{}", b.path.display());
        assert!(log_files_in(dir.path()).unwrap().is_empty());
    }
}
