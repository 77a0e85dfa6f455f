//! `.s7k` file framing records: 7200 file header, 7300 file catalog.

use serde::{Deserialize, Serialize};

use crate::s7k::S7kError;
use crate::s7k::bytes::{Reader, Writer};
use crate::s7k::time::SevenKTime;

/// Record 7200: file header, first record of a `.s7k` file.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FileHeader {
    pub file_id: [u8; 16],
    pub version: u16,
    pub reserved: u16,
    pub session_id: [u8; 16],
    pub record_data_size: u32,
    pub recording_name: String,
    pub recording_program_version: String,
    pub user_defined_name: String,
    pub notes: String,
    /// (device id, system enumerator) of each device in the file.
    pub devices: Vec<(u32, u16)>,
}

impl FileHeader {
    pub const RTH_LEN: usize = 316;

    /// Catalog size and file offset from the optional data of a 7200 record
    /// (present when `optional_data_id` is 7300).
    pub fn catalog_pointer(optional: &[u8]) -> Option<(u32, u64)> {
        let size = u32::from_le_bytes(optional.get(0..4)?.try_into().ok()?);
        let offset = u64::from_le_bytes(optional.get(4..12)?.try_into().ok()?);
        Some((size, offset))
    }

    pub(super) fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
        let file_id = r.array("file_id")?;
        let version = r.u16("version")?;
        let reserved = r.u16("reserved")?;
        let session_id = r.array("session_id")?;
        let record_data_size = r.u32("record_data_size")?;
        let n = r.u32("device_count")?;
        let recording_name = r.string(64, "recording_name")?;
        let recording_program_version = r.string(16, "recording_program_version")?;
        let user_defined_name = r.string(64, "user_defined_name")?;
        let notes = r.string(128, "notes")?;
        let n = r.check_count(u64::from(n), 6, "devices")?;
        let mut devices = Vec::with_capacity(n);
        for _ in 0..n {
            devices.push((r.u32("device_id")?, r.u16("system_enumerator")?));
        }
        Ok(Self {
            file_id,
            version,
            reserved,
            session_id,
            record_data_size,
            recording_name,
            recording_program_version,
            user_defined_name,
            notes,
            devices,
        })
    }

    pub(super) fn write(&self, w: &mut Writer) {
        w.bytes(&self.file_id);
        w.u16(self.version);
        w.u16(self.reserved);
        w.bytes(&self.session_id);
        w.u32(self.record_data_size);
        w.u32(self.devices.len() as u32);
        w.string(&self.recording_name, 64);
        w.string(&self.recording_program_version, 16);
        w.string(&self.user_defined_name, 64);
        w.string(&self.notes, 128);
        for (id, e) in &self.devices {
            w.u32(*id);
            w.u16(*e);
        }
    }
}

/// Record 7300: file catalog, last record of a `.s7k` file.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FileCatalog {
    /// RTH size as stored (14).
    pub rth_size: u32,
    pub version: u16,
    pub reserved: u32,
    pub entries: Vec<CatalogEntry>,
}

/// One record listed in a 7300 catalog (48 bytes; type and device are u16 here).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct CatalogEntry {
    pub size: u32,
    pub offset: u64,
    pub record_type: u16,
    pub device_id: u16,
    pub system_enumerator: u16,
    pub time: SevenKTime,
    pub record_count: u32,
    pub reserved: [u16; 8],
}

impl FileCatalog {
    pub const RTH_LEN: usize = 14;

    pub(super) fn read(r: &mut Reader<'_>) -> Result<Self, S7kError> {
        let rth_size = r.u32("rth_size")?;
        let version = r.u16("version")?;
        let n = r.u32("entry_count")?;
        let reserved = r.u32("reserved")?;
        let n = r.check_count(u64::from(n), 48, "entries")?;
        let mut entries = Vec::with_capacity(n);
        for _ in 0..n {
            let mut e = CatalogEntry {
                size: r.u32("size")?,
                offset: r.u64("offset")?,
                record_type: r.u16("record_type")?,
                device_id: r.u16("device_id")?,
                system_enumerator: r.u16("system_enumerator")?,
                time: r.time("time")?,
                record_count: r.u32("record_count")?,
                reserved: [0; 8],
            };
            for x in &mut e.reserved {
                *x = r.u16("reserved")?;
            }
            entries.push(e);
        }
        Ok(Self { rth_size, version, reserved, entries })
    }

    pub(super) fn write(&self, w: &mut Writer) {
        w.u32(self.rth_size);
        w.u16(self.version);
        w.u32(self.entries.len() as u32);
        w.u32(self.reserved);
        for e in &self.entries {
            w.u32(e.size);
            w.u64(e.offset);
            w.u16(e.record_type);
            w.u16(e.device_id);
            w.u16(e.system_enumerator);
            w.time(&e.time);
            w.u32(e.record_count);
            for x in e.reserved {
                w.u16(x);
            }
        }
    }
}
