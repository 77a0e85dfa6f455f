//! A LAS header's counts and offsets, checked against the file before the
//! `las` crate reads it. The crate sizes extended VLR data by a u64 from
//! the file and a LAZ chunk table by a u32 count from the file, so a header
//! that lies would have it allocate what the file never holds: an abort,
//! not an error.
//!
//! Offsets are those of the LAS 1.4 R15 public header block (table 3);
//! 1.0 to 1.3 headers are prefixes of it.

use super::{CloudError, Location, MAX_CLOUD_POINTS};
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// The LAS 1.0–1.2 header size, the shortest a reader may meet.
const MIN_HEADER: u16 = 227;
/// The LAS 1.4 header size, which holds the 64-bit counts.
const HEADER_14: usize = 375;
const VLR_HEADER: u64 = 54;
const EVLR_HEADER: u64 = 60;
/// How many header bytes [`check_header`] needs to see.
pub(super) const HEAD_LEN: usize = HEADER_14;

/// What the rest of the reader needs from a header that passed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Layout {
    /// The claimed point count (the larger of the legacy and 1.4 fields).
    pub points: u64,
    pub offset_to_points: u64,
    /// LAZ: point format with a compression bit set.
    pub compressed: bool,
    /// First extended VLR and how many there are.
    pub evlrs: Option<(u64, u32)>,
}

fn field<const N: usize>(head: &[u8], at: usize) -> Option<[u8; N]> {
    head.get(at..at + N)?.try_into().ok()
}

fn u16_at(head: &[u8], at: usize) -> Option<u16> {
    field(head, at).map(u16::from_le_bytes)
}

fn u32_at(head: &[u8], at: usize) -> Option<u32> {
    field(head, at).map(u32::from_le_bytes)
}

fn u64_at(head: &[u8], at: usize) -> Option<u64> {
    field(head, at).map(u64::from_le_bytes)
}

/// Checks the public header block (`head`, at least its first 227 bytes)
/// against a file of `file_len` bytes. Pure: no reads beyond `head`.
pub(super) fn check_header(path: &Path, head: &[u8], file_len: u64) -> Result<Layout, CloudError> {
    let bad =
        |at: usize, reason: String| CloudError::parse(path, Location::Offset(at as u64), reason);
    let short =
        || bad(head.len(), format!("file ends inside the LAS header ({} bytes)", head.len()));
    if head.get(..4) != Some(b"LASF".as_slice()) {
        return Err(bad(0, "not a LAS file (no LASF signature)".into()));
    }
    let minor = *head.get(25).ok_or_else(short)?;
    let header_size = u16_at(head, 94).ok_or_else(short)?;
    if header_size < MIN_HEADER || u64::from(header_size) > file_len {
        return Err(bad(
            94,
            format!("header size {header_size} does not fit a {file_len}-byte file"),
        ));
    }
    let offset_to_points = u64::from(u32_at(head, 96).ok_or_else(short)?);
    if offset_to_points < u64::from(header_size) || offset_to_points > file_len {
        return Err(bad(
            96,
            format!(
                "offset to point data {offset_to_points} is outside the header's end {header_size} and the file's {file_len} bytes"
            ),
        ));
    }
    let vlrs = u64::from(u32_at(head, 100).ok_or_else(short)?);
    let vlr_room = offset_to_points - u64::from(header_size);
    if vlrs.saturating_mul(VLR_HEADER) > vlr_room {
        return Err(bad(
            100,
            format!(
                "{vlrs} variable length records cannot fit the {vlr_room} bytes before the point data"
            ),
        ));
    }
    let format = *head.get(104).ok_or_else(short)?;
    let record_len = u64::from(u16_at(head, 105).ok_or_else(short)?);
    let legacy = u64::from(u32_at(head, 107).ok_or_else(short)?);
    // The las crate reads the 1.4 fields whenever the version is 1.4 or
    // later, whatever the header size says, so the checks do too.
    let major = *head.get(24).ok_or_else(short)?;
    let has_14 = (major, minor) >= (1, 4);
    if has_14 && head.len() < HEAD_LEN {
        return Err(short());
    }
    let (points, count_at) = match has_14.then(|| u64_at(head, 247)).flatten() {
        Some(wide) if wide > legacy => (wide, 247),
        _ => (legacy, 107),
    };
    if points > MAX_CLOUD_POINTS {
        return Err(bad(
            count_at,
            format!(
                "header claims {points} points, more than the {MAX_CLOUD_POINTS} seafuse reads"
            ),
        ));
    }
    let compressed = format & 0xC0 != 0;
    let room = file_len - offset_to_points;
    if !compressed && points.saturating_mul(record_len) > room {
        return Err(bad(
            count_at,
            format!(
                "header claims {points} points of {record_len} bytes, but the file holds {room} bytes of point data"
            ),
        ));
    }
    let evlrs = if has_14 {
        let start = u64_at(head, 235).ok_or_else(short)?;
        let count = u32_at(head, 243).ok_or_else(short)?;
        if count == 0 {
            None
        } else if start > file_len
            || u64::from(count).saturating_mul(EVLR_HEADER) > file_len - start
        {
            return Err(bad(
                243,
                format!(
                    "{count} extended VLRs from byte {start} cannot fit a {file_len}-byte file"
                ),
            ));
        } else {
            Some((start, count))
        }
    } else {
        None
    };
    Ok(Layout { points, offset_to_points, compressed, evlrs })
}

/// Checks one extended VLR header (60 bytes at `at`): its data must end
/// inside the file. Returns where the next one starts.
pub(super) fn check_evlr(
    path: &Path,
    at: u64,
    header: &[u8],
    file_len: u64,
) -> Result<u64, CloudError> {
    let len = u64_at(header, 20).ok_or_else(|| {
        CloudError::parse(path, Location::Offset(at), "file ends inside an extended VLR header")
    })?;
    at.checked_add(EVLR_HEADER)
        .and_then(|n| n.checked_add(len))
        .filter(|&end| end <= file_len)
        .ok_or_else(|| {
            CloudError::parse(
                path,
                Location::Offset(at + 20),
                format!(
                    "extended VLR claims {len} bytes, more than the file holds after byte {at}"
                ),
            )
        })
}

/// Checks a LAZ chunk table's chunk count: every chunk holds at least one
/// compressed byte, so no more chunks than bytes of point data.
pub(super) fn check_chunk_count(
    path: &Path,
    table: u64,
    data_start: u64,
    count: u32,
) -> Result<(), CloudError> {
    let room = table.saturating_sub(data_start + 8);
    if u64::from(count) > room {
        return Err(CloudError::parse(
            path,
            Location::Offset(table + 4),
            format!("LAZ chunk table claims {count} chunks in {room} bytes of point data"),
        ));
    }
    Ok(())
}

/// Reads what [`check_header`] needs and walks the extended VLRs and the
/// LAZ chunk table count, seeking in `file`. Leaves `file` anywhere.
pub(super) fn check_file<R: Read + Seek>(
    path: &Path,
    file: &mut R,
    file_len: u64,
) -> Result<Layout, CloudError> {
    let io = |e| CloudError::io(path, e);
    let mut head = Vec::with_capacity(HEAD_LEN);
    file.by_ref().take(HEAD_LEN as u64).read_to_end(&mut head).map_err(io)?;
    let layout = check_header(path, &head, file_len)?;
    if let Some((mut at, count)) = layout.evlrs {
        let mut header = [0u8; EVLR_HEADER as usize];
        for _ in 0..count {
            file.seek(SeekFrom::Start(at)).map_err(io)?;
            file.read_exact(&mut header).map_err(|_| {
                CloudError::parse(
                    path,
                    Location::Offset(at),
                    "file ends inside an extended VLR header",
                )
            })?;
            at = check_evlr(path, at, &header, file_len)?;
        }
    }
    if layout.compressed {
        check_laz_table(path, file, &layout, file_len)?;
    }
    Ok(layout)
}

/// Finds the chunk table as the `laz` crate does (the offset at the start
/// of the point data, or in the file's last 8 bytes when a streaming
/// writer could not go back) and checks its count.
fn check_laz_table<R: Read + Seek>(
    path: &Path,
    file: &mut R,
    layout: &Layout,
    file_len: u64,
) -> Result<(), CloudError> {
    let io = |e| CloudError::io(path, e);
    let data_start = layout.offset_to_points;
    let mut word = [0u8; 8];
    let mut read_i64 = |file: &mut R, at: SeekFrom| -> Result<Option<i64>, CloudError> {
        file.seek(at).map_err(io)?;
        Ok(file.read_exact(&mut word).ok().map(|()| i64::from_le_bytes(word)))
    };
    let mut table = read_i64(file, SeekFrom::Start(data_start))?;
    if table.is_some_and(|t| t <= data_start as i64) && file_len >= 8 {
        table = read_i64(file, SeekFrom::End(-8))?;
    }
    let Some(table) = table.and_then(|t| u64::try_from(t).ok()).filter(|&t| t > data_start) else {
        // No table: the crate reports that itself, without allocating.
        return Ok(());
    };
    let mut count = [0u8; 4];
    file.seek(SeekFrom::Start(table.saturating_add(4))).map_err(io)?;
    if file.read_exact(&mut count).is_ok() {
        check_chunk_count(path, table, data_start, u32::from_le_bytes(count))?;
    }
    Ok(())
}
