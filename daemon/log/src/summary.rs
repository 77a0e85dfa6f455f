//! A finished file's [`FileTotals`], read from its end: the footer, the
//! summary section's metadata indexes, and the one record they point to.
//! Every length read is checked against the file before anything is
//! sized by it, and anything out of place is an error, never a panic.

use super::frame::{MAGIC, parse};
use super::totals::{FileTotals, MAX_TOTALS_BYTES, TOTALS_METADATA, TotalsError};
use mcap::records::{Record, op};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// Footer record (opcode, length, three fields) and the closing magic.
const FOOTER_AND_MAGIC: u64 = 1 + 8 + 8 + 8 + 4 + 8;
/// The most summary section read: a log's summary is its chunk and
/// metadata indexes, a few hundred kilobytes per gigabyte of log.
const MAX_SUMMARY_BYTES: u64 = 64 << 20;

/// The totals a finished file carries; none for a file cut off, without
/// a summary, or written without them (`totals.rs`).
pub fn read_totals(path: &Path) -> Result<Option<FileTotals>, TotalsError> {
    let file = path.display().to_string();
    let io = |source| TotalsError::Io { file: file.clone(), source };
    let f = File::open(path).map_err(io)?;
    let len = f.metadata().map_err(io)?.len();
    read_totals_from(f, &file, len)
}

/// [`read_totals`] of `len` bytes from any seekable source; `file` names
/// it in errors.
pub fn read_totals_from<R: Read + Seek>(
    mut f: R,
    file: &str,
    len: u64,
) -> Result<Option<FileTotals>, TotalsError> {
    let io = |source| TotalsError::Io { file: file.to_string(), source };
    let bad =
        |what: &str| TotalsError::Malformed { file: file.to_string(), what: what.to_string() };
    if len < FOOTER_AND_MAGIC + MAGIC.len() as u64 {
        return Ok(None);
    }
    let footer_at = len - FOOTER_AND_MAGIC;
    let mut footer = [0u8; FOOTER_AND_MAGIC as usize];
    read_at(&mut f, footer_at, &mut footer).map_err(io)?;
    let (head, magic) = footer.split_at(footer.len() - MAGIC.len());
    if magic != MAGIC || head.first() != Some(&op::FOOTER) {
        return Ok(None);
    }
    let u64_at = |at: usize| {
        head.get(at..at + 8).and_then(|b| b.try_into().ok()).map_or(0, u64::from_le_bytes)
    };
    let (summary_start, crc_at) = (u64_at(9), 25);
    let crc =
        head.get(crc_at..crc_at + 4).and_then(|b| b.try_into().ok()).map_or(0, u32::from_le_bytes);
    if summary_start == 0 {
        return Ok(None);
    }
    if summary_start >= footer_at || footer_at - summary_start > MAX_SUMMARY_BYTES {
        return Err(bad("the footer's summary start is out of the file"));
    }
    let mut summary = vec![0u8; usize::try_from(footer_at - summary_start).unwrap_or(0)];
    read_at(&mut f, summary_start, &mut summary).map_err(io)?;
    if crc != 0 {
        let mut h = crc32fast::Hasher::new();
        h.update(&summary);
        h.update(head.get(..crc_at).unwrap_or_default());
        if h.finalize() != crc {
            return Err(bad("the summary's CRC does not match"));
        }
    }
    let mut index = None;
    let mut rest = summary.as_slice();
    while let Some((&opcode, tail)) = rest.split_first() {
        let n = tail.first_chunk::<8>().map(|b| u64::from_le_bytes(*b));
        let body = n
            .and_then(|n| usize::try_from(n).ok())
            .and_then(|n| tail.get(8..8usize.checked_add(n)?))
            .ok_or_else(|| bad("a summary record runs past the summary"))?;
        rest = tail.get(8 + body.len()..).unwrap_or_default();
        if opcode != op::METADATA_INDEX {
            continue;
        }
        if let Ok(Record::MetadataIndex(m)) = parse(opcode, body)
            && m.name == TOTALS_METADATA
        {
            index = Some((m.offset, m.length));
        }
    }
    // Up to 64 MiB, not to be held beside the record and its parse.
    drop(summary);
    let Some((offset, length)) = index else {
        return Ok(None);
    };
    if !(9..=MAX_TOTALS_BYTES).contains(&length)
        || offset.checked_add(length).is_none_or(|e| e > summary_start)
    {
        return Err(bad("the totals' index points out of the data section"));
    }
    let mut record = vec![0u8; usize::try_from(length).unwrap_or(0)];
    read_at(&mut f, offset, &mut record).map_err(io)?;
    let (opcode, body) = (record.first().copied(), record.get(9..).unwrap_or_default());
    let claimed = record.get(1..9).and_then(|b| b.try_into().ok()).map(u64::from_le_bytes);
    if opcode != Some(op::METADATA) || claimed != Some(length - 9) {
        return Err(bad("the totals' index does not point at a metadata record"));
    }
    match parse(op::METADATA, body) {
        Ok(Record::Metadata(m)) if m.name == TOTALS_METADATA => {
            FileTotals::from_metadata(&m.metadata)
                .map(Some)
                .map_err(|what| bad(&format!("{TOTALS_METADATA}: {what}")))
        }
        _ => Err(bad("the totals' record does not parse")),
    }
}

fn read_at<R: Read + Seek>(f: &mut R, at: u64, buf: &mut [u8]) -> std::io::Result<()> {
    f.seek(SeekFrom::Start(at))?;
    f.read_exact(buf)
}
