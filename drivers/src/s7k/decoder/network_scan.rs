//! Network mode: DRFs wrapped in 7k network frames, one packet or many
//! to a record, read out of the stream and reassembled.

use super::super::FrameError;
use super::super::frame::could_be_frame_start;
use super::super::network::{
    Dropped, NF_LEN, NetworkFrame, Reassembled, packet_cap, pending_bound,
};
use super::{Decoded, S7kDecoder};

impl S7kDecoder {
    pub(super) fn scan_network<F: FnMut(Decoded<'_>)>(
        &mut self,
        d: &[u8],
        base: u64,
        eof: bool,
        sink: &mut F,
    ) -> usize {
        let mut pos = 0usize;
        let mut dropped = std::mem::take(&mut self.dropped);
        let max_total = self.scanner.max_len;
        loop {
            let found = d.get(pos..).and_then(|s| self.nf_finder.find(s)).map(|r| pos + r);
            let Some(start) = found else {
                let keep_from = if eof { d.len() } else { d.len().saturating_sub(3).max(pos) };
                self.scanner.summary.skipped_bytes += (keep_from - pos) as u64;
                pos = keep_from;
                break;
            };
            self.scanner.summary.skipped_bytes += (start - pos) as u64;
            pos = start;
            let offset = base + start as u64;
            let rest = d.get(start..).unwrap_or_default();
            let Some(nf) = NetworkFrame::parse(rest) else {
                if eof {
                    self.bad(
                        offset,
                        FrameError::Truncated { have: rest.len() as u64, need: NF_LEN as u64 },
                        sink,
                    );
                    pos += 1;
                    continue;
                }
                break;
            };
            if let Some((field, value)) = nf.implausible(max_total) {
                self.bad(offset, FrameError::BadNetworkFrame { field, value }, sink);
                pos += 1;
                continue;
            }
            let Some(packet) = rest.get(..nf.packet_size as usize) else {
                if eof {
                    let e = FrameError::Truncated {
                        have: rest.len() as u64,
                        need: u64::from(nf.packet_size),
                    };
                    self.bad(offset, e, sink);
                    pos += 1;
                    continue;
                }
                break;
            };
            let payload = packet.get(usize::from(nf.offset)..).unwrap_or_default();
            let payload_base = offset + u64::from(nf.offset);
            // A packet that should begin a record but does not is garbage
            // that happens to look like a network frame.
            if nf.sequence_number == 0 && !could_be_frame_start(payload) {
                self.bad(offset, FrameError::BadNetworkFrame { field: "payload", value: 0 }, sink);
                pos += 1;
                continue;
            }
            if nf.total_packets == 1 {
                // Common case: the whole transmission in one packet, decoded
                // in place. Network frames carry no checksum, so a packet cut
                // short (and so running into the next ones) shows only in its
                // record; then resync instead of swallowing what follows.
                // The payload is stream bytes at their offsets, but the
                // checkpoints may index a reassembled payload: start afresh.
                self.scanner.sums.reset();
                if !self.scanner.fits(payload, payload_base, 0, true) {
                    let e = FrameError::BadNetworkFrame {
                        field: "payload",
                        value: u64::from(nf.packet_size),
                    };
                    self.bad(offset, e, sink);
                    pos += 1;
                    continue;
                }
                pos += packet.len();
                let n = self.scanner.scan(payload, payload_base, true, sink);
                debug_assert_eq!(n, payload.len());
                continue;
            }
            pos += packet.len();
            // A lower record limit than the default lowers the packet cap too.
            let outcome = if nf.total_packets as usize > packet_cap(max_total) {
                Reassembled::Rejected("more packets than the largest record needs")
            } else {
                self.reassembler.add(&nf, payload, offset, pending_bound(max_total), &mut dropped)
            };
            match outcome {
                Reassembled::Complete { payload, offset } => {
                    self.scanner.sums.reset();
                    self.scanner.scan(&payload, offset + NF_LEN as u64, true, sink);
                }
                Reassembled::Waiting => {}
                Reassembled::Rejected(why) => {
                    self.scanner.summary.skipped_bytes += packet.len() as u64;
                    let e = FrameError::PacketRejected {
                        transmission_id: nf.transmission_id,
                        reason: why,
                    };
                    self.scanner.summary.issue_with(offset, || e.to_string());
                    sink(Decoded::Bad { offset, error: e });
                }
            }
            self.report_dropped(&mut dropped, sink);
        }
        self.report_dropped(&mut dropped, sink);
        self.dropped = dropped;
        pos
    }

    fn bad<F: FnMut(Decoded<'_>)>(&mut self, offset: u64, error: FrameError, sink: &mut F) {
        self.scanner.summary.skipped_bytes += 1;
        self.scanner.summary.issue_with(offset, || error.to_string());
        sink(Decoded::Bad { offset, error });
    }

    pub(super) fn report_dropped<F: FnMut(Decoded<'_>)>(
        &mut self,
        dropped: &mut Vec<Dropped>,
        sink: &mut F,
    ) {
        for d in dropped.drain(..) {
            self.scanner.summary.skipped_bytes += d.bytes as u64;
            let e = FrameError::IncompleteTransmission {
                transmission_id: d.id,
                received: d.received,
                total_packets: d.total_packets,
            };
            self.scanner.summary.issue_with(d.offset, || e.to_string());
            sink(Decoded::Bad { offset: d.offset, error: e });
        }
    }
}
