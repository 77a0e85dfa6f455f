//! A cloud file is written under a hidden name beside it and renamed into
//! place only once it is finished. A failed or interrupted write then never
//! leaves a file that looks whole (a PLY or LAS header announces every
//! point before the first is written), and never replaces a good file of
//! the same name with part of a new one. Two writers of one target at
//! once share the hidden file, as they would share the target itself.

use super::CloudError;
use std::path::{Path, PathBuf};

/// The hidden file a cloud is written to; removed unless persisted.
#[derive(Debug)]
pub(super) struct Partial {
    path: PathBuf,
    kept: bool,
}

impl Partial {
    /// `.NAME.partial.EXT` beside `target`: hidden, with the target's
    /// extension (which says the format), and the same name for every
    /// writer of that target, so that one a killed process left behind
    /// (no drop ran) is replaced by the next write rather than piling up.
    /// What was there is removed first, so that a link left there is not
    /// written through.
    pub(super) fn beside(target: &Path) -> Self {
        let name = target.file_name().map_or_else(|| "cloud".into(), |n| n.to_string_lossy());
        let ext = target.extension().map_or_else(String::new, |e| e.to_string_lossy().into());
        let path = target.with_file_name(format!(".{name}.partial.{ext}"));
        let _ = std::fs::remove_file(&path);
        Partial { path, kept: false }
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
    fn a_hidden_file_a_killed_writer_left_is_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let cloud = PointCloud::from_positions(vec![[1.0, 2.0, 3.0]]);
        std::fs::write(dir.path().join(".x.laz.partial.laz"), b"half a file").unwrap();
        let out = dir.path().join("x.laz");
        let mut w = CloudWriter::create(&out, &CloudLayout::of(&cloud, None)).unwrap();
        w.write(&cloud).unwrap();
        w.finish().unwrap();
        assert_eq!(names(dir.path()), ["x.laz"]);
        assert_eq!(crate::cloud::read_las(&out).unwrap().len(), 1);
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
