//! The coordinate reference system seafuse's products are on: WGS 84 / UTM
//! (the zone of the survey) for easting and northing, compound with the
//! vertical reference the heights are on.
//!
//! seafuse applies no tide or datum correction: a sounding's depth is below
//! the sea surface at the time of its ping (the vehicle's pressure depth plus
//! its height above the sounding). That surface is EPSG's "Instantaneous
//! Water Level" (datum 5113, height CRS 5829, depth CRS 5831), so products
//! say so rather than claim a chart datum they are not on. The WKT is OGC
//! WKT 1 (OGC 01-009), what the LAS 1.4 specification asks of its WKT VLR
//! and what PDAL, GDAL, laspy/pyproj and CloudCompare read; the authority
//! codes let a reader recognise both parts without parsing the definition.

/// EPSG's instantaneous water level height (positive up): heights of
/// soundings as seafuse writes them, negative below the surface.
pub const WATER_LEVEL_HEIGHT_EPSG: u32 = 5829;

/// A projected WGS 84 / UTM zone, from its EPSG code (326zz north, 327zz south).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UtmZone {
    /// 1..=60.
    pub number: u8,
    pub north: bool,
}

impl UtmZone {
    /// The zone of a WGS 84 / UTM EPSG code; none for any other code.
    pub fn from_epsg(epsg: u32) -> Option<Self> {
        let (base, north) = match epsg {
            32601..=32660 => (32600, true),
            32701..=32760 => (32700, false),
            _ => return None,
        };
        u8::try_from(epsg - base).ok().map(|number| UtmZone { number, north })
    }

    pub fn epsg(self) -> u32 {
        (if self.north { 32600 } else { 32700 }) + u32::from(self.number)
    }

    /// Longitude of the zone's central meridian, degrees.
    pub fn central_meridian(self) -> i32 {
        i32::from(self.number) * 6 - 183
    }

    pub fn name(self) -> String {
        format!("WGS 84 / UTM zone {}{}", self.number, if self.north { 'N' } else { 'S' })
    }

    /// OGC WKT 1 of the horizontal CRS alone.
    pub fn wkt(self) -> String {
        format!(
            concat!(
                r#"PROJCS["{name}",GEOGCS["WGS 84",DATUM["WGS_1984","#,
                r#"SPHEROID["WGS 84",6378137,298.257223563,AUTHORITY["EPSG","7030"]],"#,
                r#"AUTHORITY["EPSG","6326"]],PRIMEM["Greenwich",0,AUTHORITY["EPSG","8901"]],"#,
                r#"UNIT["degree",0.0174532925199433,AUTHORITY["EPSG","9122"]],"#,
                r#"AUTHORITY["EPSG","4326"]],PROJECTION["Transverse_Mercator"],"#,
                r#"PARAMETER["latitude_of_origin",0],PARAMETER["central_meridian",{cm}],"#,
                r#"PARAMETER["scale_factor",0.9996],PARAMETER["false_easting",500000],"#,
                r#"PARAMETER["false_northing",{fn_}],UNIT["metre",1,AUTHORITY["EPSG","9001"]],"#,
                r#"AXIS["Easting",EAST],AXIS["Northing",NORTH],AUTHORITY["EPSG","{epsg}"]]"#
            ),
            name = self.name(),
            cm = self.central_meridian(),
            fn_ = if self.north { 0 } else { 10_000_000 },
            epsg = self.epsg(),
        )
    }

    /// OGC WKT 1 of the zone compound with the instantaneous water level
    /// height: the CRS of every seafuse product.
    pub fn compound_wkt(self) -> String {
        format!(
            concat!(
                r#"COMPD_CS["{name} + Instantaneous Water Level height (no tide or datum correction)",{h},"#,
                r#"VERT_CS["Instantaneous Water Level height",VERT_DATUM["Instantaneous Water Level",2005,"#,
                r#"AUTHORITY["EPSG","5113"]],UNIT["metre",1,AUTHORITY["EPSG","9001"]],"#,
                r#"AXIS["Gravity-related height",UP],AUTHORITY["EPSG","{v}"]]]"#
            ),
            name = self.name(),
            h = self.wkt(),
            v = WATER_LEVEL_HEIGHT_EPSG,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zones_round_trip_their_codes_and_meridians() {
        let z = UtmZone::from_epsg(32633).unwrap();
        assert_eq!((z.number, z.north, z.central_meridian()), (33, true, 15));
        assert_eq!(z.epsg(), 32633);
        let s = UtmZone::from_epsg(32701).unwrap();
        assert_eq!((s.number, s.north, s.central_meridian()), (1, false, -177));
        assert!(s.wkt().contains(r#""false_northing",10000000"#));
        assert_eq!(UtmZone::from_epsg(4326), None);
        assert_eq!(UtmZone::from_epsg(32661), None);
    }

    #[test]
    fn compound_wkt_brackets_balance_and_name_both_parts() {
        let w = UtmZone::from_epsg(32633).unwrap().compound_wkt();
        assert_eq!(w.matches('[').count(), w.matches(']').count());
        assert!(w.contains(r#"AUTHORITY["EPSG","32633"]"#));
        assert!(w.contains(r#"AUTHORITY["EPSG","5829"]"#));
    }
}
