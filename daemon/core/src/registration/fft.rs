//! A small in-place radix-2 FFT, enough for the coarse search's height-map
//! correlations (power-of-two grids of 64..512 cells a side). Kept here
//! rather than adding a dependency: it is forty lines and deterministic.

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Complex {
    pub re: f64,
    pub im: f64,
}

impl Complex {
    pub const fn new(re: f64, im: f64) -> Self {
        Complex { re, im }
    }
    #[inline]
    pub fn mul(self, o: Complex) -> Complex {
        Complex::new(self.re * o.re - self.im * o.im, self.re * o.im + self.im * o.re)
    }
    #[inline]
    pub fn conj(self) -> Complex {
        Complex::new(self.re, -self.im)
    }
}

/// Twiddle factors and bit-reversal table for one transform length.
#[derive(Debug, Clone)]
pub struct Fft {
    n: usize,
    twiddles: Vec<Complex>,
    reversed: Vec<usize>,
}

impl Fft {
    /// `n` must be a power of two (callers round up).
    pub fn new(n: usize) -> Self {
        let n = n.max(1).next_power_of_two();
        let bits = n.trailing_zeros();
        let twiddles = (0..n / 2)
            .map(|k| {
                let a = -2.0 * std::f64::consts::PI * k as f64 / n as f64;
                Complex::new(a.cos(), a.sin())
            })
            .collect();
        let reversed = (0..n)
            .map(|i| if bits == 0 { 0 } else { i.reverse_bits() >> (usize::BITS - bits) })
            .collect();
        Fft { n, twiddles, reversed }
    }

    /// Forward (or inverse, unscaled) transform of one row of length `n`.
    pub fn run(&self, data: &mut [Complex], inverse: bool) {
        let n = self.n;
        if data.len() != n {
            return;
        }
        for i in 0..n {
            let j = self.reversed[i];
            if j > i {
                data.swap(i, j);
            }
        }
        let mut len = 2;
        while len <= n {
            let step = n / len;
            for start in (0..n).step_by(len) {
                for k in 0..len / 2 {
                    let mut w = self.twiddles[k * step];
                    if inverse {
                        w = w.conj();
                    }
                    let a = data[start + k];
                    let b = data[start + k + len / 2].mul(w);
                    data[start + k] = Complex::new(a.re + b.re, a.im + b.im);
                    data[start + k + len / 2] = Complex::new(a.re - b.re, a.im - b.im);
                }
            }
            len <<= 1;
        }
    }

    /// 2-D transform of an `n × n` row-major grid (unscaled inverse).
    pub fn run_2d(&self, grid: &mut [Complex], inverse: bool, column: &mut Vec<Complex>) {
        let n = self.n;
        if grid.len() != n * n {
            return;
        }
        for row in grid.chunks_exact_mut(n) {
            self.run(row, inverse);
        }
        column.clear();
        column.resize(n, Complex::default());
        for c in 0..n {
            for r in 0..n {
                column[r] = grid[r * n + c];
            }
            self.run(column, inverse);
            for r in 0..n {
                grid[r * n + c] = column[r];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_direct_dft_and_inverts() {
        let n = 16;
        let x: Vec<Complex> =
            (0..n).map(|i| Complex::new((i as f64 * 0.7).sin(), (i as f64 * 0.3).cos())).collect();
        let mut y = x.clone();
        let fft = Fft::new(n);
        fft.run(&mut y, false);
        for (k, yk) in y.iter().enumerate() {
            let mut s = Complex::default();
            for (t, xt) in x.iter().enumerate() {
                let a = -2.0 * std::f64::consts::PI * (k * t) as f64 / n as f64;
                s = Complex::new(
                    s.re + xt.re * a.cos() - xt.im * a.sin(),
                    s.im + xt.re * a.sin() + xt.im * a.cos(),
                );
            }
            assert!((s.re - yk.re).abs() < 1e-9 && (s.im - yk.im).abs() < 1e-9);
        }
        fft.run(&mut y, true);
        for (a, b) in x.iter().zip(&y) {
            assert!((a.re - b.re / n as f64).abs() < 1e-12);
        }
    }
}
