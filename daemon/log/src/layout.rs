//! The length prefixes inside an MCAP record body, checked against the
//! body before the mcap crate parses it. The crate reads strings and
//! arrays through binrw, which reserves a prefix's claimed length before
//! reading it: a 40-byte channel record whose topic claims 4 GiB would have
//! it ask for 4 GiB (an abort where memory is short, not an error). It also
//! slices an attachment by its fields without checking them.
//!
//! Layouts are those of the MCAP specification; fields after the last
//! prefixed one are only required where the crate slices them.

/// A cursor over one record body; every step stays inside it.
struct Walk<'a> {
    body: &'a [u8],
    at: usize,
}

impl Walk<'_> {
    fn skip(&mut self, n: usize) -> Option<()> {
        self.at = self.at.checked_add(n).filter(|&end| end <= self.body.len())?;
        Some(())
    }

    fn u32(&mut self) -> Option<usize> {
        let b: [u8; 4] = self.body.get(self.at..self.at.checked_add(4)?)?.try_into().ok()?;
        self.at += 4;
        usize::try_from(u32::from_le_bytes(b)).ok()
    }

    fn u64(&mut self) -> Option<usize> {
        let b: [u8; 8] = self.body.get(self.at..self.at.checked_add(8)?)?.try_into().ok()?;
        self.at += 8;
        usize::try_from(u64::from_le_bytes(b)).ok()
    }

    /// A string, a u32-prefixed byte array or a map of fixed-size entries.
    fn prefixed32(&mut self) -> Option<()> {
        let n = self.u32()?;
        self.skip(n)
    }

    fn prefixed64(&mut self) -> Option<()> {
        let n = self.u64()?;
        self.skip(n)
    }

    /// A u32-prefixed array or map of `entry`-byte items. The crate reads
    /// items while it has read fewer bytes than the prefix says, so a
    /// length that is not a whole number of items would have it read past
    /// it, and every later field from the wrong place.
    fn fixed32(&mut self, entry: usize) -> Option<()> {
        let n = self.u32()?;
        if n % entry != 0 {
            return None;
        }
        self.skip(n)
    }

    /// A map of strings to strings: its byte length, then each key and value.
    fn string_map(&mut self) -> Option<()> {
        let n = self.u32()?;
        let end = self.at.checked_add(n).filter(|&end| end <= self.body.len())?;
        let mut inner = Walk { body: self.body.get(..end)?, at: self.at };
        while inner.at < end {
            inner.prefixed32()?;
            inner.prefixed32()?;
        }
        self.at = end;
        Some(())
    }
}

/// Whether every length prefix of a record body with `opcode` lies within
/// it. Records without prefixes (message, footer, data end…) pass.
pub(crate) fn prefixes_fit(opcode: u8, body: &[u8]) -> bool {
    let mut w = Walk { body, at: 0 };
    let walked = match opcode {
        // Header: profile, library.
        0x01 => w.prefixed32().and_then(|()| w.prefixed32()),
        // Schema: id, name, encoding, data.
        0x03 => (|| {
            w.skip(2)?;
            w.prefixed32()?;
            w.prefixed32()?;
            w.prefixed32()
        })(),
        // Channel: id, schema id, topic, message encoding, metadata.
        0x04 => (|| {
            w.skip(4)?;
            w.prefixed32()?;
            w.prefixed32()?;
            w.string_map()
        })(),
        // Chunk: start, end, uncompressed size, CRC, compression, records.
        0x06 => (|| {
            w.skip(28)?;
            w.prefixed32()?;
            w.prefixed64()
        })(),
        // Message index: channel id, (time, offset) pairs.
        0x07 => w.skip(2).and_then(|()| w.fixed32(16)),
        // Chunk index: four u64, message index offsets, their length, compression, two sizes.
        0x08 => (|| {
            w.skip(32)?;
            w.fixed32(10)?;
            w.skip(8)?;
            w.prefixed32()
        })(),
        // Attachment: log time, create time, name, media type, data, CRC.
        0x09 => (|| {
            w.skip(16)?;
            w.prefixed32()?;
            w.prefixed32()?;
            w.prefixed64()?;
            w.skip(4)
        })(),
        // Attachment index: five u64, name, media type.
        0x0A => (|| {
            w.skip(40)?;
            w.prefixed32()?;
            w.prefixed32()
        })(),
        // Statistics: counts and times, then per-channel message counts.
        0x0B => w.skip(42).and_then(|()| w.fixed32(10)),
        // Metadata: name, map.
        0x0C => w.prefixed32().and_then(|()| w.string_map()),
        // Metadata index: offset, length, name.
        0x0D => w.skip(16).and_then(|()| w.prefixed32()),
        _ => Some(()),
    };
    walked.is_some()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn string(s: &[u8]) -> Vec<u8> {
        [(s.len() as u32).to_le_bytes().as_slice(), s].concat()
    }

    #[test]
    fn a_channel_topic_claiming_more_than_the_body_is_refused() {
        let mut good = vec![1, 0, 0, 0];
        good.extend(string(b"/nav/pose"));
        good.extend(string(b"json"));
        let map = [string(b"k"), string(b"v")].concat();
        good.extend(string(&map));
        assert!(prefixes_fit(0x04, &good));
        let mut bad = vec![1, 0, 0, 0];
        bad.extend(u32::MAX.to_le_bytes());
        bad.extend(b"/nav");
        assert!(!prefixes_fit(0x04, &bad));
        // A map value whose length runs past the map, though not past the body.
        let mut inner = vec![1, 0, 0, 0];
        inner.extend(string(b"t"));
        inner.extend(string(b"json"));
        let lying = [string(b"k"), 200u32.to_le_bytes().to_vec()].concat();
        inner.extend(string(&lying));
        inner.extend([0u8; 300]);
        assert!(!prefixes_fit(0x04, &inner));
    }

    #[test]
    fn a_chunk_index_whose_offsets_are_not_whole_entries_is_refused() {
        // Four u64, offsets claiming 5 bytes (half an entry), length, compression, sizes.
        let mut body = vec![0u8; 32];
        body.extend_from_slice(&5u32.to_le_bytes());
        body.extend_from_slice(&[0u8; 5]);
        body.extend_from_slice(&0u64.to_le_bytes());
        body.extend_from_slice(&string(b"zstd"));
        body.extend_from_slice(&[0u8; 16]);
        assert!(!prefixes_fit(0x08, &body));
        // Whole entries pass.
        let mut good = vec![0u8; 32];
        good.extend_from_slice(&10u32.to_le_bytes());
        good.extend_from_slice(&[0u8; 10]);
        good.extend_from_slice(&0u64.to_le_bytes());
        good.extend_from_slice(&string(b"zstd"));
        good.extend_from_slice(&[0u8; 16]);
        assert!(prefixes_fit(0x08, &good));
    }

    #[test]
    fn an_attachment_without_room_for_its_crc_is_refused() {
        let mut a = vec![0u8; 16];
        a.extend(string(b"n"));
        a.extend(string(b"m"));
        a.extend(2u64.to_le_bytes());
        a.extend([7, 7]);
        assert!(!prefixes_fit(0x09, &a));
        a.extend([0u8; 4]);
        assert!(prefixes_fit(0x09, &a));
    }
}
