//! [`PpsPairer`]: PPS edges paired with the UTC second their time message
//! names.

use super::state::NS_PER_S;

/// Whether a receiver's time message comes after the PPS edge it labels
/// (NMEA ZDA/RMC/GGA from most receivers: the edge starts the second the
/// message then names) or before it (messages announcing the next pulse;
/// 7k record 7400 `pulse_flag` 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LabelOrder {
    MessageFollowsEdge,
    MessagePrecedesEdge,
}

/// Pairs PPS edges with the UTC second they mark, the way gpsd does: an
/// edge and a time message received within `max_separation_ns` of each
/// other, in the configured order, with the message naming a whole second.
/// Edges and receive times must be on the same (host) clock. Each edge is
/// paired at most once; a message that names a fraction of a second (a
/// 10 Hz fix at .1, .2, ...) labels nothing.
#[derive(Debug, Clone)]
pub struct PpsPairer {
    order: LabelOrder,
    max_separation_ns: i64,
    /// Most recent unpaired edge.
    edge_ns: Option<i64>,
    /// Most recent unused label: `(utc_second, receive_ns)`.
    label: Option<(i64, i64)>,
}

/// A message time further than this from a whole second labels no edge.
const LABEL_FRACTION_NS: i64 = 20_000_000;

impl PpsPairer {
    /// `max_separation_s`: receivers send the message 50-900 ms after the
    /// edge; 0.95 s pairs those without ever reaching the next edge.
    pub fn new(order: LabelOrder, max_separation_s: f64) -> Self {
        Self {
            order,
            max_separation_ns: (max_separation_s * NS_PER_S) as i64,
            edge_ns: None,
            label: None,
        }
    }

    /// A PPS edge at `edge_ns` (host clock). Returns a pair when a
    /// preceding message labels it.
    pub fn push_edge(&mut self, edge_ns: i64) -> Option<(i64, i64)> {
        match self.order {
            LabelOrder::MessageFollowsEdge => {
                self.edge_ns = Some(edge_ns);
                None
            }
            LabelOrder::MessagePrecedesEdge => {
                let (second, rx) = self.label.take()?;
                let gap = edge_ns.saturating_sub(rx);
                (0..=self.max_separation_ns).contains(&gap).then_some((edge_ns, second))
            }
        }
    }

    /// A time message naming UTC `message_utc_ns`, received at `receive_ns`
    /// (host clock). Returns `(edge_ns, utc_second)` when it labels an edge.
    pub fn push_label(&mut self, message_utc_ns: i64, receive_ns: i64) -> Option<(i64, i64)> {
        let second = message_utc_ns.div_euclid(1_000_000_000);
        let frac = message_utc_ns.rem_euclid(1_000_000_000);
        let whole = if frac <= LABEL_FRACTION_NS {
            second
        } else if 1_000_000_000 - frac <= LABEL_FRACTION_NS {
            second + 1
        } else {
            return None;
        };
        match self.order {
            LabelOrder::MessageFollowsEdge => {
                let edge = self.edge_ns?;
                let gap = receive_ns.saturating_sub(edge);
                if (0..=self.max_separation_ns).contains(&gap) {
                    self.edge_ns = None;
                    Some((edge, whole))
                } else {
                    None
                }
            }
            LabelOrder::MessagePrecedesEdge => {
                self.label = Some((whole, receive_ns));
                None
            }
        }
    }
}
