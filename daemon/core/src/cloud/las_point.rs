//! One LAS 1.4 point from one seafuse point, and the header that goes with
//! it: the single place where a point's class, GPS time, Point Source ID
//! and Extra Bytes are decided, so the whole-cloud writer and a streaming
//! writer (one point at a time into `las::Writer`) write the same file.
//!
//! Point format 6 (7 with colour): the LAS 1.4 formats, whose Extra Bytes
//! a default PDAL pipeline reads (it ignores them in 1.0–1.3 files) and
//! whose CRS is OGC WKT (global-encoding bit 4). Classes (ASPRS LAS 1.4
//! R15, table 17, and its topo-bathy domain profile):
//! - 40 bathymetry: an accepted multibeam sounding (`flags` = 0);
//! - 7 low point (noise): a sounding a filter flagged (`flags` ≠ 0),
//!   kept, never withheld, so a reader can still look at it;
//! - 64 (the first user-definable class): a photogrammetry model point
//!   (`source` = 2);
//! - 1 unclassified: a point of a cloud without `flags` or `source`.
//!
//! GPS time is adjusted standard GPS time (global-encoding bit 0) of the
//! `time` attribute (UTC seconds of the ping); 0 where a point has no time
//! (the photogrammetry model's points).

use super::{Attribute, CloudError, ScalarKind};
use crate::crs::UtmZone;
use las::point::Format;
use las::{Builder, GpsTimeType, Header, Transform, Vector, Version, Vlr};
use std::path::Path;

pub(super) const EXTRA_BYTES_USER: &str = "LASF_Spec";
pub(super) const EXTRA_BYTES_RECORD: u16 = 4;
pub(super) const DESCRIPTOR: usize = 192;

/// Bathymetric point (topo-bathy domain profile).
pub const CLASS_BATHYMETRY: u8 = 40;
/// Low point (noise).
pub const CLASS_NOISE: u8 = 7;
/// seafuse's class for photogrammetry model points (user definable range).
pub const CLASS_PHOTOGRAMMETRY: u8 = 64;
pub const CLASS_UNCLASSIFIED: u8 = 1;

/// `source` values (also the LAS Point Source ID).
pub(super) const SOURCE_PHOTOGRAMMETRY: f64 = 2.0;

/// What a LAS 1.4 point of a cloud with these attributes is made of.
#[derive(Debug, Clone)]
pub struct LasLayout {
    pub(super) attributes: Vec<(String, ScalarKind)>,
    pub(super) has_colour: bool,
    extra_size: usize,
    pub(super) flags: Option<usize>,
    pub(super) source: Option<usize>,
    pub(super) time: Option<usize>,
}

fn las_err(path: &Path, reason: impl std::fmt::Display) -> CloudError {
    CloudError::Las { path: path.to_path_buf(), reason: reason.to_string() }
}

impl LasLayout {
    /// `attributes` in the order their values will be given to [`Self::point`].
    pub fn new(attributes: &[(String, ScalarKind)], has_colour: bool) -> Self {
        let at = |n: &str| attributes.iter().position(|(a, _)| a == n);
        LasLayout {
            extra_size: attributes.iter().map(|(_, k)| k.size()).sum(),
            flags: at("flags"),
            source: at("source"),
            time: at("time"),
            attributes: attributes.to_vec(),
            has_colour,
        }
    }

    pub fn of_attributes(attributes: &[Attribute], has_colour: bool) -> Self {
        let pairs: Vec<(String, ScalarKind)> =
            attributes.iter().map(|a| (a.name.clone(), a.kind)).collect();
        Self::new(&pairs, has_colour)
    }

    /// The header: LAS 1.4, format 6/7 (LAZ-compressed when `compressed`),
    /// millimetre scale about `centre`, adjusted standard GPS time, the WKT
    /// of `crs_epsg` compound with the water level (`crate::crs`), and the
    /// Extra Bytes VLR. `path` is the file it is for, named in errors.
    pub fn header(
        &self,
        path: &Path,
        crs_epsg: Option<u32>,
        centre: [f64; 3],
        compressed: bool,
    ) -> Result<Header, CloudError> {
        let las_err = |e: String| las_err(path, e);
        let mut builder = Builder::from(Version::new(1, 4));
        let mut format =
            Format::new(if self.has_colour { 7 } else { 6 }).map_err(|e| las_err(e.to_string()))?;
        format.extra_bytes =
            u16::try_from(self.extra_size).map_err(|_| las_err("too many attributes".into()))?;
        format.is_compressed = compressed;
        builder.point_format = format;
        builder.gps_time_type = GpsTimeType::Standard;
        builder.has_wkt_crs = true;
        builder.system_identifier = "seafuse".to_string();
        builder.generating_software = "seafuse".to_string();
        builder.transforms = Vector {
            x: Transform { scale: 0.001, offset: centre[0] },
            y: Transform { scale: 0.001, offset: centre[1] },
            z: Transform { scale: 0.001, offset: centre[2] },
        };
        if let Some(epsg) = crs_epsg {
            let zone = UtmZone::from_epsg(epsg).ok_or_else(|| {
                las_err(format!("EPSG:{epsg} is not a WGS 84 / UTM zone, the grid seafuse writes"))
            })?;
            let mut wkt = zone.compound_wkt().into_bytes();
            // The specification's WKT strings are null-terminated.
            wkt.push(0);
            builder.vlrs.push(Vlr {
                user_id: "LASF_Projection".to_string(),
                record_id: 2112,
                description: "UTM + instantaneous water level".to_string(),
                data: wkt,
            });
        }
        if !self.attributes.is_empty() {
            builder.vlrs.push(self.extra_bytes_vlr());
        }
        builder.into_header().map_err(|e| las_err(e.to_string()))
    }

    fn extra_bytes_vlr(&self) -> Vlr {
        let mut data = Vec::with_capacity(DESCRIPTOR * self.attributes.len());
        for (name, kind) in &self.attributes {
            let mut d = [0u8; DESCRIPTOR];
            d[2] = las_type(*kind);
            let name = name.as_bytes();
            let n = name.len().min(31);
            d[4..4 + n].copy_from_slice(&name[..n]);
            let text = describe(std::str::from_utf8(&name[..n]).unwrap_or("")).as_bytes();
            let m = text.len().min(31);
            d[160..160 + m].copy_from_slice(&text[..m]);
            data.extend_from_slice(&d);
        }
        Vlr {
            user_id: EXTRA_BYTES_USER.to_string(),
            record_id: EXTRA_BYTES_RECORD,
            description: "seafuse attributes".to_string(),
            data,
        }
    }

    /// The point at `position` (metres, on the header's grid) with its
    /// colour and its attribute values, in the layout's order (a missing
    /// value is NaN), as `las::Point`: the reference the raw records of
    /// `las_record.rs` are checked against.
    #[cfg(test)]
    pub(super) fn point(
        &self,
        position: [f64; 3],
        colour: Option<[u8; 3]>,
        values: &[f64],
    ) -> las::Point {
        let value = |i: Option<usize>| i.and_then(|i| values.get(i)).copied();
        let flags = value(self.flags);
        let source = value(self.source);
        let class = if source == Some(SOURCE_PHOTOGRAMMETRY) {
            CLASS_PHOTOGRAMMETRY
        } else if let Some(f) = flags {
            if f == 0.0 { CLASS_BATHYMETRY } else { CLASS_NOISE }
        } else if source.is_some() {
            CLASS_BATHYMETRY
        } else {
            CLASS_UNCLASSIFIED
        };
        let gps_time = value(self.time)
            .filter(|t| t.is_finite())
            .map_or(0.0, crate::gps_time::adjusted_standard_gps_time);
        let mut extra_bytes = Vec::with_capacity(self.extra_size);
        for (i, (_, kind)) in self.attributes.iter().enumerate() {
            let v = values.get(i).copied().unwrap_or(f64::NAN);
            super::ply_write::put_scalar(&mut extra_bytes, v, *kind);
        }
        let c = colour.unwrap_or([0, 0, 0]);
        use las::Color;
        use las::point::Classification;
        las::Point {
            x: position[0],
            y: position[1],
            z: position[2],
            return_number: 1,
            number_of_returns: 1,
            classification: Classification::new(class).unwrap_or(Classification::Unclassified),
            gps_time: Some(gps_time),
            color: self.has_colour.then_some(Color {
                red: u16::from(c[0]) * 257,
                green: u16::from(c[1]) * 257,
                blue: u16::from(c[2]) * 257,
            }),
            extra_bytes,
            point_source_id: source.map_or(0, |v| v.clamp(0.0, f64::from(u16::MAX)) as u16),
            ..Default::default()
        }
    }
}

/// What an attribute holds, in the Extra Bytes descriptor's 32 characters.
fn describe(name: &str) -> &'static str {
    match name {
        "ping" => "ping number",
        "beam" => "beam number",
        "flags" => "filter flag bits, 0 = accepted",
        "uncertainty" => "vertical TPU, 1 sigma, m",
        "time" => "ping time, UTC s since 1970",
        "corrected" => "1 = navigation corrected",
        "distance" => "signed distance to PG model, m",
        "model_index" => "nearest PG model point, -1 none",
        "model_sigma" => "PG model local scatter, m",
        "source" => "1 multibeam, 2 photogrammetry",
        _ => "",
    }
}

/// LAS 1.4 Extra Bytes data type of an attribute kind (table 24).
pub(super) fn las_type(kind: ScalarKind) -> u8 {
    match kind {
        ScalarKind::U8 => 1,
        ScalarKind::I8 => 2,
        ScalarKind::U16 => 3,
        ScalarKind::I16 => 4,
        ScalarKind::U32 => 5,
        ScalarKind::I32 => 6,
        ScalarKind::F32 => 9,
        ScalarKind::F64 => 10,
    }
}
