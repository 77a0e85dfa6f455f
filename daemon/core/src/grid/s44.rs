//! IHO S-44 (6th edition, 2020) total vertical uncertainty: the largest
//! TVU an order allows at a depth `d` is `sqrt(a² + (b·d)²)` at 95 %
//! confidence (table 1). Orders 1a and 1b allow the same TVU (they differ
//! in feature search and coverage, which a TVU check cannot judge), so
//! they pass or fail together here.

use serde::Serialize;

/// One survey order's TVU coefficients: `a` (m) and `b` (per metre of depth).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Order {
    pub name: &'static str,
    pub a: f64,
    pub b: f64,
}

/// From the strictest to the loosest.
pub const ORDERS: [Order; 5] = [
    Order { name: "Exclusive", a: 0.15, b: 0.0075 },
    Order { name: "Special", a: 0.25, b: 0.0075 },
    Order { name: "1a", a: 0.5, b: 0.013 },
    Order { name: "1b", a: 0.5, b: 0.013 },
    Order { name: "2", a: 1.0, b: 0.023 },
];

/// Coverage factor from 1 σ to the 95 % confidence S-44 states TVU at
/// (normal distribution, one dimension).
pub const K95: f64 = 1.96;

impl Order {
    /// The largest TVU (95 %, m) this order allows at `depth` (m, positive down).
    pub fn max_tvu(&self, depth: f64) -> f64 {
        (self.a * self.a + (self.b * depth) * (self.b * depth)).sqrt()
    }
}

/// The TVU at 95 % of a 1 σ vertical uncertainty.
pub fn tvu95(sigma: f64) -> f64 {
    K95 * sigma
}

/// Index into [`ORDERS`] of the strictest order a cell meets, none when it
/// meets not even order 2.
pub fn best_order(depth: f64, tvu: f64) -> Option<usize> {
    ORDERS.iter().position(|o| tvu <= o.max_tvu(depth))
}

/// How many cells meet each order (a cell meeting an order meets every
/// looser one too).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct OrderTally {
    pub cells: u64,
    /// Per order of [`ORDERS`].
    pub meeting: [u64; 5],
}

/// One order's share, for reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OrderFraction {
    pub order: &'static str,
    pub a_m: f64,
    pub b: f64,
    pub cells_meeting: u64,
    pub fraction: f64,
}

impl OrderTally {
    pub fn add(&mut self, depth: f64, tvu: f64) {
        self.cells += 1;
        for (m, o) in self.meeting.iter_mut().zip(ORDERS) {
            if tvu <= o.max_tvu(depth) {
                *m += 1;
            }
        }
    }

    pub fn fractions(&self) -> Vec<OrderFraction> {
        ORDERS
            .iter()
            .zip(self.meeting)
            .map(|(o, m)| OrderFraction {
                order: o.name,
                a_m: o.a,
                b: o.b,
                cells_meeting: m,
                fraction: if self.cells == 0 { 0.0 } else { m as f64 / self.cells as f64 },
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tvu_limits_at_depth() {
        // Special order at 40 m: sqrt(0.25² + 0.3²) = 0.3905.
        assert!((ORDERS[1].max_tvu(40.0) - 0.390_512).abs() < 1e-5);
        assert!((ORDERS[0].max_tvu(0.0) - 0.15).abs() < 1e-12);
        assert_eq!(best_order(57.0, 0.2), Some(0));
        assert_eq!(best_order(57.0, 0.47), Some(1));
        assert_eq!(best_order(57.0, 0.85), Some(2));
        assert_eq!(best_order(57.0, 1.6), Some(4));
        assert_eq!(best_order(57.0, 1.7), None);
        let mut t = OrderTally::default();
        t.add(57.0, 0.2);
        t.add(57.0, 1.6);
        let f = t.fractions();
        assert_eq!(f[0].fraction, 0.5);
        assert_eq!(f[4].fraction, 1.0);
    }
}
