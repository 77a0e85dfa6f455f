//! The 36-byte network frame (NF) that wraps records on a 7k socket, the
//! encoder that splits records into packets, and the reassembly of
//! multi-packet transmissions.

use std::collections::{BTreeMap, VecDeque};

use serde::{Deserialize, Serialize};

use super::frame::{DEFAULT_MAX_RECORD_LEN, PROTOCOL_VERSION};

/// Network frame length; the payload starts here.
pub const NF_LEN: usize = 36;
/// Teledyne's example code caps packets at this size (NF included).
pub const DEFAULT_MAX_PACKET: usize = 60_000;
/// Largest packet accepted when decoding (the DFD allows 64 KiB UDP
/// datagrams; TCP senders may use more, so allow some slack).
pub const MAX_PACKET_ACCEPTED: u32 = 1 << 20;
/// Transmissions in progress at once; older incomplete ones are dropped
/// (and reported) so a lost packet cannot grow memory without bound.
pub const MAX_PENDING_TRANSMISSIONS: usize = 8;
/// The smallest payload a sender would cut a record into: below a UDP
/// datagram's room on a 1500-byte link, well above the zero a crafted
/// frame may claim.
pub const MIN_SENSIBLE_PAYLOAD: usize = 1024;
/// Packets one transmission may have: the largest record accepted, cut
/// into the smallest sensible payloads. A frame claiming more is rejected
/// before anything is stored for it.
pub const MAX_PACKETS_PER_TRANSMISSION: u32 =
    (DEFAULT_MAX_RECORD_LEN / MIN_SENSIBLE_PAYLOAD) as u32;
/// What a stored packet costs beyond its payload (its map entry and buffer
/// header), counted in the reassembler's memory bound so that a swarm of
/// tiny packets cannot hide behind a small payload total.
pub const PACKET_OVERHEAD: usize = 64;

/// Packets one transmission of records up to `max_record` bytes may have:
/// [`MAX_PACKETS_PER_TRANSMISSION`] for the default limit.
pub fn packet_cap(max_record: usize) -> usize {
    (max_record / MIN_SENSIBLE_PAYLOAD).max(1)
}

/// What the reassembler may hold for records up to `max_record` bytes: the
/// largest record plus the overhead of the most packets it may come in, so
/// that a valid transmission never pushes itself out.
pub fn pending_bound(max_record: usize) -> usize {
    max_record.saturating_add(packet_cap(max_record).saturating_mul(PACKET_OVERHEAD))
}

/// The network frame header.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct NetworkFrame {
    pub version: u16,
    /// Start of the payload from the start of the NF (36).
    pub offset: u16,
    pub total_packets: u32,
    pub total_records: u16,
    pub transmission_id: u16,
    /// This packet's size, NF included.
    pub packet_size: u32,
    /// All payloads of the transmission together, NFs excluded.
    pub total_size: u32,
    pub sequence_number: u32,
    pub dest_device_id: u32,
    pub dest_enumerator: u16,
    pub src_enumerator: u16,
    pub src_device_id: u32,
}

impl NetworkFrame {
    pub fn parse(b: &[u8]) -> Option<Self> {
        let h: &[u8; NF_LEN] = b.get(..NF_LEN)?.try_into().ok()?;
        let u16_at = |i: usize| u16::from_le_bytes([h[i], h[i + 1]]);
        let u32_at = |i: usize| u32::from_le_bytes([h[i], h[i + 1], h[i + 2], h[i + 3]]);
        Some(Self {
            version: u16_at(0),
            offset: u16_at(2),
            total_packets: u32_at(4),
            total_records: u16_at(8),
            transmission_id: u16_at(10),
            packet_size: u32_at(12),
            total_size: u32_at(16),
            sequence_number: u32_at(20),
            dest_device_id: u32_at(24),
            dest_enumerator: u16_at(28),
            src_enumerator: u16_at(30),
            src_device_id: u32_at(32),
        })
    }

    pub fn to_bytes(&self) -> [u8; NF_LEN] {
        let mut h = [0u8; NF_LEN];
        h[0..2].copy_from_slice(&self.version.to_le_bytes());
        h[2..4].copy_from_slice(&self.offset.to_le_bytes());
        h[4..8].copy_from_slice(&self.total_packets.to_le_bytes());
        h[8..10].copy_from_slice(&self.total_records.to_le_bytes());
        h[10..12].copy_from_slice(&self.transmission_id.to_le_bytes());
        h[12..16].copy_from_slice(&self.packet_size.to_le_bytes());
        h[16..20].copy_from_slice(&self.total_size.to_le_bytes());
        h[20..24].copy_from_slice(&self.sequence_number.to_le_bytes());
        h[24..28].copy_from_slice(&self.dest_device_id.to_le_bytes());
        h[28..30].copy_from_slice(&self.dest_enumerator.to_le_bytes());
        h[30..32].copy_from_slice(&self.src_enumerator.to_le_bytes());
        h[32..36].copy_from_slice(&self.src_device_id.to_le_bytes());
        h
    }

    /// Why this header cannot be a network frame, if it cannot.
    pub(crate) fn implausible(&self, max_total: usize) -> Option<(&'static str, u64)> {
        if self.version != PROTOCOL_VERSION {
            return Some(("version", u64::from(self.version)));
        }
        let off = usize::from(self.offset);
        if off < NF_LEN {
            return Some(("offset", u64::from(self.offset)));
        }
        if self.packet_size < u32::from(self.offset) || self.packet_size > MAX_PACKET_ACCEPTED {
            return Some(("packet_size", u64::from(self.packet_size)));
        }
        if self.total_packets == 0
            || self.sequence_number >= self.total_packets
            || self.total_packets > self.total_size.max(1)
        {
            return Some(("sequence_number", u64::from(self.sequence_number)));
        }
        let payload = self.packet_size - u32::from(self.offset);
        if self.total_size as usize > max_total || payload > self.total_size {
            return Some(("total_size", u64::from(self.total_size)));
        }
        None
    }
}

/// Addressing written into every network frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct NetworkAddress {
    pub dest_device_id: u32,
    pub dest_enumerator: u16,
    pub src_device_id: u32,
    pub src_enumerator: u16,
}

/// Splits records into network packets, as a 7k sonar sends them on TCP.
#[derive(Debug, Clone)]
pub struct NetworkEncoder {
    /// Largest packet, NF included.
    pub max_packet_size: usize,
    pub address: NetworkAddress,
    next_transmission_id: u16,
}

impl Default for NetworkEncoder {
    fn default() -> Self {
        Self::new(DEFAULT_MAX_PACKET, NetworkAddress::default())
    }
}

impl NetworkEncoder {
    /// `max_packet_size` is raised to at least NF + 1 byte.
    pub fn new(max_packet_size: usize, address: NetworkAddress) -> Self {
        Self { max_packet_size: max_packet_size.max(NF_LEN + 1), address, next_transmission_id: 0 }
    }

    /// Appends to `out` the packets of one transmission carrying `records`
    /// (one or more whole encoded DRFs, `record_count` of them).
    pub fn encode_into(&mut self, records: &[u8], record_count: u16, out: &mut Vec<u8>) {
        let chunk = self.max_packet_size - NF_LEN;
        let total_packets = records.len().div_ceil(chunk).max(1);
        let id = self.next_transmission_id;
        self.next_transmission_id = id.wrapping_add(1);
        let mut pieces = records.chunks(chunk);
        for seq in 0..total_packets {
            let piece = pieces.next().unwrap_or_default();
            let nf = NetworkFrame {
                version: PROTOCOL_VERSION,
                offset: NF_LEN as u16,
                total_packets: total_packets as u32,
                total_records: record_count,
                transmission_id: id,
                packet_size: (NF_LEN + piece.len()) as u32,
                total_size: records.len() as u32,
                sequence_number: seq as u32,
                dest_device_id: self.address.dest_device_id,
                dest_enumerator: self.address.dest_enumerator,
                src_enumerator: self.address.src_enumerator,
                src_device_id: self.address.src_device_id,
            };
            out.extend_from_slice(&nf.to_bytes());
            out.extend_from_slice(piece);
        }
    }

    /// The packets of one transmission carrying one record.
    pub fn encode(&mut self, record: &[u8]) -> Vec<u8> {
        let mut out =
            Vec::with_capacity(record.len() + NF_LEN * (1 + record.len() / self.max_packet_size));
        self.encode_into(record, 1, &mut out);
        out
    }
}

/// A transmission whose packets are still arriving.
#[derive(Debug)]
struct Pending {
    id: u16,
    total_packets: u32,
    total_size: u32,
    /// Stream offset of its first packet to arrive.
    offset: u64,
    /// Payloads by sequence number.
    parts: BTreeMap<u32, Vec<u8>>,
    received: u32,
    bytes: usize,
}

impl Pending {
    fn cost(&self) -> usize {
        self.bytes + self.parts.len() * PACKET_OVERHEAD
    }
}

/// What the reassembler did with one packet.
#[derive(Debug, PartialEq, Eq)]
pub enum Reassembled {
    /// The transmission is now complete: its payload and the stream offset of its first packet.
    Complete { payload: Vec<u8>, offset: u64 },
    /// Stored, waiting for more packets.
    Waiting,
    /// Packet ignored (empty, implausible, duplicate or inconsistent with
    /// earlier ones); nothing was stored or dropped for it.
    Rejected(&'static str),
}

/// Collects multi-packet transmissions by transmission id and sequence number.
///
/// Memory is bounded: at most [`MAX_PENDING_TRANSMISSIONS`] open at once,
/// their payloads plus [`PACKET_OVERHEAD`] per packet within the bound
/// given to [`Reassembler::add`], at most [`MAX_PACKETS_PER_TRANSMISSION`]
/// packets each. Hostile packets are rejected or push out the oldest
/// transmissions (reported as [`Dropped`]); nothing panics.
#[derive(Debug, Default)]
pub struct Reassembler {
    pending: VecDeque<Pending>,
}

/// A transmission given up on; its bytes count as skipped.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Dropped {
    /// Transmission id.
    pub id: u16,
    /// Stream offset of its first packet to arrive.
    pub offset: u64,
    pub received: u32,
    pub total_packets: u32,
    /// Payload bytes it held.
    pub bytes: usize,
}

impl Reassembler {
    pub fn new() -> Self {
        Self::default()
    }

    /// Transmissions still waiting for packets.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    /// What the open transmissions hold: payloads plus per-packet overhead.
    pub fn held_bytes(&self) -> usize {
        self.pending.iter().map(Pending::cost).sum()
    }

    /// Adds one packet (`nf` its header, `payload` what follows it, `offset`
    /// its stream offset). `max_pending_bytes` bounds [`Self::held_bytes`];
    /// the oldest transmissions are dropped past it, into `dropped`.
    pub fn add(
        &mut self,
        nf: &NetworkFrame,
        payload: &[u8],
        offset: u64,
        max_pending_bytes: usize,
        dropped: &mut Vec<Dropped>,
    ) -> Reassembled {
        // Checks that need no state come first, so that a rejected packet
        // neither opens a transmission nor pushes out another.
        if payload.is_empty() {
            return Reassembled::Rejected("empty payload");
        }
        if nf.total_packets > MAX_PACKETS_PER_TRANSMISSION {
            return Reassembled::Rejected("more packets than the largest record needs");
        }
        if nf.sequence_number >= nf.total_packets {
            return Reassembled::Rejected("sequence number past the packet count");
        }
        if payload.len() > nf.total_size as usize {
            return Reassembled::Rejected("packets carry more than the transmission's total size");
        }
        if let Some(p) = self.pending.iter().find(|p| p.id == nf.transmission_id) {
            if p.total_packets != nf.total_packets || p.total_size != nf.total_size {
                return Reassembled::Rejected(
                    "packet disagrees with its transmission's packet count or size",
                );
            }
            if p.parts.contains_key(&nf.sequence_number) {
                return Reassembled::Rejected("duplicate packet");
            }
            if p.bytes + payload.len() > p.total_size as usize {
                return Reassembled::Rejected(
                    "packets carry more than the transmission's total size",
                );
            }
        }
        let cost = payload.len() + PACKET_OVERHEAD;
        while self.held_bytes() + cost > max_pending_bytes
            && let Some(p) = self.pending.pop_front()
        {
            dropped.push(Self::drop_note(p));
        }
        let idx = match self.pending.iter().position(|p| p.id == nf.transmission_id) {
            Some(i) => i,
            None => {
                if self.pending.len() >= MAX_PENDING_TRANSMISSIONS
                    && let Some(p) = self.pending.pop_front()
                {
                    dropped.push(Self::drop_note(p));
                }
                self.pending.push_back(Pending {
                    id: nf.transmission_id,
                    total_packets: nf.total_packets,
                    total_size: nf.total_size,
                    offset,
                    parts: BTreeMap::new(),
                    received: 0,
                    bytes: 0,
                });
                self.pending.len() - 1
            }
        };
        let Some(p) = self.pending.get_mut(idx) else { return Reassembled::Rejected("internal") };
        p.parts.insert(nf.sequence_number, payload.to_vec());
        p.received += 1;
        p.bytes += payload.len();
        if p.received < p.total_packets {
            return Reassembled::Waiting;
        }
        let Some(p) = self.pending.remove(idx) else { return Reassembled::Rejected("internal") };
        let mut out = Vec::with_capacity(p.bytes);
        for part in p.parts.into_values() {
            out.extend_from_slice(&part);
        }
        Reassembled::Complete { payload: out, offset: p.offset }
    }

    /// Gives up on every transmission still open (end of stream).
    pub fn drain(&mut self, dropped: &mut Vec<Dropped>) {
        dropped.extend(self.pending.drain(..).map(Self::drop_note));
    }

    fn drop_note(p: Pending) -> Dropped {
        Dropped {
            id: p.id,
            offset: p.offset,
            received: p.received,
            total_packets: p.total_packets,
            bytes: p.bytes,
        }
    }
}
