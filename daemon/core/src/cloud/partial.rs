//! A cloud file is written under a hidden name beside it and renamed into
//! place only once it is finished. A failed or interrupted write then never
//! leaves a file that looks whole (a PLY or LAS header announces every
//! point before the first is written), and never replaces a good file of
//! the same name with part of a new one.

use super::CloudError;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Writers made by this process: each gets a name of its own, so two
/// writers of one path (an export that starts again) never share one.
static NEXT: AtomicU64 = AtomicU64::new(0);

/// The hidden file a cloud is written to; removed unless persisted.
#[derive(Debug)]
pub(super) struct Partial {
    path: PathBuf,
    kept: bool,
}

impl Partial {
    /// `.NAME.PID-N.partial.EXT` beside `target`: hidden, unique to this
    /// writer, and with the target's extension, which says the format.
    pub(super) fn beside(target: &Path) -> Self {
        let name = target.file_name().map_or_else(|| "cloud".into(), |n| n.to_string_lossy());
        let ext = target.extension().map_or_else(String::new, |e| e.to_string_lossy().into());
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let file = format!(".{name}.{}-{n}.partial.{ext}", std::process::id());
        Partial { path: target.with_file_name(file), kept: false }
    }

    pub(super) fn path(&self) -> &Path {
        &self.path
    }

    /// Renames the finished file to `target`, replacing what was there.
    pub(super) fn persist(mut self, target: &Path) -> Result<(), CloudError> {
        std::fs::rename(&self.path, target).map_err(|e| CloudError::io(target, e))?;
        self.kept = true;
        Ok(())
    }
}

impl Drop for Partial {
    fn drop(&mut self) {
        if !self.kept {
            // Nothing to report to: the write that made it has failed
            // already, and a file never created is not an error either.
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::cloud::{CloudLayout, CloudWriter, PointCloud};

    fn names(dir: &std::path::Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn a_cloud_appears_only_when_finished() {
        let dir = tempfile::tempdir().unwrap();
        let cloud = PointCloud::from_positions(vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
        for ext in ["ply", "xyz", "las", "laz"] {
            let out = dir.path().join(format!("x.{ext}"));
            let mut w = CloudWriter::create(&out, &CloudLayout::of(&cloud, Some(32633))).unwrap();
            w.write(&cloud).unwrap();
            assert!(!out.exists(), "{ext}: there before it is finished");
            let hidden = names(dir.path()).into_iter().filter(|n| n.starts_with(".x.")).count();
            assert_eq!(hidden, 1, "{ext}: written beside it, hidden");
            w.finish().unwrap();
            assert!(out.exists(), "{ext}");
        }
        assert_eq!(names(dir.path()), ["x.las", "x.laz", "x.ply", "x.xyz"]);
    }

    #[test]
    fn a_cloud_given_up_leaves_nothing_and_keeps_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let cloud = PointCloud::from_positions(vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
        let out = dir.path().join("x.ply");
        std::fs::write(&out, b"the export before").unwrap();
        // Dropped before its points came; then finished short of them.
        let w = CloudWriter::create(&out, &CloudLayout::of(&cloud, None)).unwrap();
        drop(w);
        let mut w = CloudWriter::create(&out, &CloudLayout::of(&cloud, None)).unwrap();
        w.write(&PointCloud::from_positions(vec![[1.0, 2.0, 3.0]])).unwrap();
        assert!(w.finish().is_err());
        assert_eq!(names(dir.path()), ["x.ply"]);
        assert_eq!(std::fs::read(&out).unwrap(), b"the export before");
    }
}
