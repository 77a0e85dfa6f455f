//! Mean, standard deviation and median of a survey's signed distances in
//! bounded memory, bit for bit what sorting them all in memory gives.
//!
//! The distances are `f32` (the fusion's), so they are kept on disk as 4
//! bytes each in a file beside the report, not in memory: the mean is a
//! running sum in arrival order (what summing the whole vector does), the
//! standard deviation one read of the file once the mean is known, and the
//! median a radix selection over the values' total order (a count per high
//! half of the key while they arrive, then per low half inside the one
//! bucket that holds the middle rank).

use anyhow::Context;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

const HALF: usize = 1 << 16;

/// `f32::total_cmp`'s order as an unsigned key.
fn key(v: f32) -> u32 {
    let bits = v.to_bits() as i32;
    let ordered = bits ^ ((((bits >> 31) as u32) >> 1) as i32);
    (ordered as u32) ^ 0x8000_0000
}

fn value(k: u32) -> f32 {
    let ordered = (k ^ 0x8000_0000) as i32;
    f32::from_bits((ordered ^ ((((ordered >> 31) as u32) >> 1) as i32)) as u32)
}

/// Distances as they arrive, spilled to `path`.
pub struct Spill {
    path: PathBuf,
    out: Option<BufWriter<File>>,
    sum: f64,
    len: u64,
    high: Vec<u64>,
}

impl Spill {
    pub fn create(path: &Path) -> anyhow::Result<Self> {
        let f = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        Ok(Spill {
            path: path.to_path_buf(),
            out: Some(BufWriter::with_capacity(1 << 20, f)),
            sum: -0.0,
            len: 0,
            high: vec![0; HALF],
        })
    }

    pub fn len(&self) -> u64 {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn push(&mut self, v: f32) -> anyhow::Result<()> {
        let k = key(v);
        if let Some(c) = self.high.get_mut((k >> 16) as usize) {
            *c += 1;
        }
        self.sum += f64::from(v);
        self.len += 1;
        if let Some(out) = &mut self.out {
            out.write_all(&v.to_le_bytes())
                .with_context(|| format!("cannot write {}", self.path.display()))?;
        }
        Ok(())
    }

    /// Every value in arrival order, from the file.
    fn replay(&mut self, mut f: impl FnMut(f32)) -> anyhow::Result<()> {
        if let Some(mut out) = self.out.take() {
            out.flush().with_context(|| format!("cannot write {}", self.path.display()))?;
        }
        let file = File::open(&self.path)
            .with_context(|| format!("cannot read {}", self.path.display()))?;
        let mut r = BufReader::with_capacity(1 << 20, file);
        let mut b = [0u8; 4];
        for _ in 0..self.len {
            r.read_exact(&mut b).with_context(|| format!("cannot read {}", self.path.display()))?;
            f(f32::from_le_bytes(b));
        }
        Ok(())
    }

    /// (mean, standard deviation, median), NaN when empty; removes the file.
    pub fn stats(&mut self) -> anyhow::Result<(f64, f64, f64)> {
        let result = self.compute();
        drop(self.out.take());
        let _ = std::fs::remove_file(&self.path);
        result
    }

    fn compute(&mut self) -> anyhow::Result<(f64, f64, f64)> {
        if self.len == 0 {
            return Ok((f64::NAN, f64::NAN, f64::NAN));
        }
        let n = self.len as f64;
        let mean = self.sum / n;
        let rank = self.len / 2;
        let (mut below, mut bucket) = (0u64, 0u32);
        for (b, &c) in self.high.iter().enumerate() {
            if below + c > rank {
                bucket = b as u32;
                break;
            }
            below += c;
        }
        let mut low = vec![0u64; HALF];
        let mut var_sum = -0.0;
        self.replay(|v| {
            var_sum += (f64::from(v) - mean).powi(2);
            let k = key(v);
            if k >> 16 == bucket
                && let Some(c) = low.get_mut((k & 0xffff) as usize)
            {
                *c += 1;
            }
        })?;
        let mut median = f64::NAN;
        for (l, &c) in low.iter().enumerate() {
            if below + c > rank {
                median = f64::from(value((bucket << 16) | l as u32));
                break;
            }
            below += c;
        }
        Ok((mean, (var_sum / n).sqrt(), median))
    }
}

impl Drop for Spill {
    fn drop(&mut self) {
        drop(self.out.take());
        let _ = std::fs::remove_file(&self.path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What the report computed with every distance in memory.
    fn in_memory(v: &[f32]) -> (f64, f64, f64) {
        let mut v: Vec<f64> = v.iter().map(|x| f64::from(*x)).collect();
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        v.sort_by(f64::total_cmp);
        (mean, var.sqrt(), v[v.len() / 2])
    }

    #[test]
    fn keys_keep_the_total_order_and_come_back() {
        let vs = [f32::MIN, -1.0f32, -0.5, -0.0, 0.0, 1e-30, 0.25, 1.0, f32::MAX];
        for w in vs.windows(2) {
            assert!(key(w[0]) <= key(w[1]), "{} {}", w[0], w[1]);
        }
        for v in vs {
            assert_eq!(value(key(v)).to_bits(), v.to_bits());
        }
    }

    #[test]
    fn statistics_are_those_of_sorting_in_memory() {
        let dir = tempfile::tempdir().unwrap();
        // Many values in one high bucket, both signs, zeros of both signs.
        let mut state = 12345u64;
        let mut vals = Vec::new();
        for i in 0..100_001u32 {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let r = ((state >> 33) as f32 / (1u64 << 31) as f32) * 0.2 - 0.05;
            vals.push(if i % 1000 == 0 { -0.0 } else { r });
        }
        for v in [&vals[..], &vals[..1], &vals[..2], &vals[..7]] {
            let mut s = Spill::create(&dir.path().join("d")).unwrap();
            for x in v {
                s.push(*x).unwrap();
            }
            let got = s.stats().unwrap();
            let want = in_memory(v);
            assert_eq!(got.0.to_bits(), want.0.to_bits());
            assert_eq!(got.1.to_bits(), want.1.to_bits());
            assert_eq!(got.2.to_bits(), want.2.to_bits());
        }
        assert!(!dir.path().join("d").exists());
    }
}
