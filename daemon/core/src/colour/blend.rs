//! Each sounding's best views, the exposure gains that even out the
//! photographs, and the blend of the views into one colour.
//!
//! Gains. The same sounding seen in two photographs should have one colour;
//! a difference common to all the soundings two images share is exposure
//! (or white balance: there is one gain per channel). Per image, the log
//! gain is solved by Jacobi iterations on the soundings seen at least twice,
//! each view pulled to the sounding's weighted mean, with a weak pull to 1
//! so that an image that shares nothing keeps its own exposure; the gains
//! are then scaled so their geometric mean is 1 (overall exposure is kept).

/// The most views kept per sounding.
pub const MAX_VIEWS: usize = 4;

/// One camera's sample of one sounding.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct View {
    pub camera: u32,
    /// 0 marks an empty slot.
    pub weight: f32,
    pub rgb: [u8; 3],
}

/// The best views of every sounding, stored only for soundings that have one.
#[derive(Debug, Clone, Default)]
pub struct ViewStore {
    slot: Vec<u32>,
    pool: Vec<[View; MAX_VIEWS]>,
    keep: usize,
}

const NONE: u32 = u32::MAX;

impl ViewStore {
    /// Room for `soundings`, keeping the best `keep` views of each (1..=MAX_VIEWS).
    pub fn new(soundings: usize, keep: usize) -> Self {
        ViewStore { slot: vec![NONE; soundings], pool: Vec::new(), keep: keep.clamp(1, MAX_VIEWS) }
    }

    /// Offers a view; it replaces the weakest kept one when it is better.
    pub fn offer(&mut self, sounding: usize, view: View) {
        let Some(slot) = self.slot.get_mut(sounding) else { return };
        if *slot == NONE {
            let Ok(next) = u32::try_from(self.pool.len()) else { return };
            *slot = next;
            self.pool.push([View::default(); MAX_VIEWS]);
        }
        let Some(views) = self.pool.get_mut(*slot as usize) else { return };
        let kept = &mut views[..self.keep];
        if let Some(weakest) = kept.iter_mut().min_by(|a, b| a.weight.total_cmp(&b.weight))
            && view.weight > weakest.weight
        {
            *weakest = view;
        }
    }

    /// The kept views of a sounding.
    pub fn views(&self, sounding: usize) -> &[View] {
        let views = self.slot.get(sounding).and_then(|&s| self.pool.get(s as usize));
        match views {
            Some(v) => {
                let n = v.iter().take(self.keep).take_while(|v| v.weight > 0.0).count();
                // Slots fill in order and are only replaced, so the filled ones lead.
                v.get(..n).unwrap_or(&[])
            }
            None => &[],
        }
    }

    pub fn len(&self) -> usize {
        self.slot.len()
    }

    pub fn is_empty(&self) -> bool {
        self.slot.is_empty()
    }
}

fn ln(v: u8) -> f64 {
    (f64::from(v) + 1.0).ln()
}

/// Per camera and channel, the gain that evens out exposure (see the module doc).
pub fn exposure_gains(store: &ViewStore, cameras: usize) -> Vec<[f64; 3]> {
    let mut log_gain = vec![[0.0f64; 3]; cameras];
    // A pull of one sounding's worth towards gain 1.
    let prior = 1.0;
    for _ in 0..30 {
        let mut sum = vec![[0.0f64; 3]; cameras];
        let mut count = vec![0.0f64; cameras];
        for s in 0..store.len() {
            let views = store.views(s);
            if views.len() < 2 {
                continue;
            }
            let total: f64 = views.iter().map(|v| f64::from(v.weight)).sum();
            let mut mean = [0.0; 3];
            for v in views {
                let g = log_gain.get(v.camera as usize).copied().unwrap_or([0.0; 3]);
                for k in 0..3 {
                    mean[k] += f64::from(v.weight) * (g[k] + ln(v.rgb[k])) / total;
                }
            }
            for v in views {
                let c = v.camera as usize;
                if let (Some(s), Some(n)) = (sum.get_mut(c), count.get_mut(c)) {
                    for k in 0..3 {
                        s[k] += mean[k] - ln(v.rgb[k]);
                    }
                    *n += 1.0;
                }
            }
        }
        for ((g, s), n) in log_gain.iter_mut().zip(&sum).zip(&count) {
            if *n > 0.0 {
                *g = [0, 1, 2].map(|k| s[k] / (n + prior));
            }
        }
        let shared: Vec<&[f64; 3]> =
            log_gain.iter().zip(&count).filter(|(_, n)| **n > 0.0).map(|(g, _)| g).collect();
        if !shared.is_empty() {
            let mean =
                [0, 1, 2].map(|k| shared.iter().map(|g| g[k]).sum::<f64>() / shared.len() as f64);
            for (g, n) in log_gain.iter_mut().zip(&count) {
                if *n > 0.0 {
                    for k in 0..3 {
                        g[k] -= mean[k];
                    }
                }
            }
        }
    }
    log_gain.iter().map(|g| g.map(f64::exp)).collect()
}

/// The weighted blend of a sounding's views after their images' gains.
pub fn blend(views: &[View], gains: &[[f64; 3]]) -> Option<[u8; 3]> {
    let total: f64 = views.iter().map(|v| f64::from(v.weight)).sum();
    if views.is_empty() || total <= 0.0 {
        return None;
    }
    let mut c = [0.0; 3];
    for v in views {
        let g = gains.get(v.camera as usize).copied().unwrap_or([1.0; 3]);
        for k in 0..3 {
            // The +1 of the log domain, undone.
            let corrected = (f64::from(v.rgb[k]) + 1.0) * g[k] - 1.0;
            c[k] += f64::from(v.weight) * corrected / total;
        }
    }
    Some(c.map(|v| v.round().clamp(0.0, 255.0) as u8))
}
