//! Where the field frame sits on the earth: [`GeoReference`], an azimuthal
//! equidistant projection of WGS84 built on Karney's geodesics (`geo::Geodesic`).
//!
//! The projection keeps the geodesic distance and azimuth from its centre: a point
//! `d` metres from the centre at azimuth `a` (clockwise from north) projects to
//! `E = d sin a`, `N = d cos a`. Over a farm (a few kilometres) lengths and areas
//! away from the centre are off by less than `(d / 6371 km)^2 / 6`, about 10^-7 at
//! 5 km. The field frame is the projection shifted so that the field's south-west
//! corner is its origin: `(x, y) = (E, N) - (east_m, north_m)`.

use ::geo::{Bearing, Destination, Distance, Geodesic, Point as LonLat};
use serde::Serialize;

/// Where the field frame sits on the earth.
///
/// `origin_lon_deg`, `origin_lat_deg`: the centre of the azimuthal equidistant
/// projection, WGS84 degrees. `east_m`, `north_m`: where the field frame's origin
/// (its south-west corner) lies in that projection, metres east and north of the
/// centre (negative for west and south).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct GeoReference {
    /// Longitude of the projection centre, degrees east, in [-180, 180].
    pub origin_lon_deg: f64,
    /// Latitude of the projection centre, degrees north, in [-90, 90].
    pub origin_lat_deg: f64,
    /// Projected easting of the field frame's origin, metres.
    pub east_m: f64,
    /// Projected northing of the field frame's origin, metres.
    pub north_m: f64,
}

impl GeoReference {
    /// Field frame metres -> WGS84 (lon, lat) degrees.
    pub fn to_lon_lat(&self, x_m: f64, y_m: f64) -> (f64, f64) {
        let (e, n) = (x_m + self.east_m, y_m + self.north_m);
        let d = e.hypot(n);
        if d == 0.0 {
            return (self.origin_lon_deg, self.origin_lat_deg);
        }
        // Azimuth clockwise from north, degrees.
        let azimuth = e.atan2(n).to_degrees();
        let p = Geodesic.destination(self.centre(), azimuth, d);
        (p.x(), p.y())
    }

    /// WGS84 (lon, lat) degrees -> field frame metres.
    pub fn to_field(&self, lon_deg: f64, lat_deg: f64) -> (f64, f64) {
        let (e, n) = self.project(lon_deg, lat_deg);
        (e - self.east_m, n - self.north_m)
    }

    /// One line naming the projection, e.g. "azimuthal equidistant (WGS84) centred at
    /// lon 8.540000, lat 47.370000; field origin 123.4 m west, 56.7 m south of it".
    pub fn describe(&self) -> String {
        let side = |v: f64, pos: &str, neg: &str| {
            if v < 0.0 {
                format!("{:.1} m {neg}", -v)
            } else {
                format!("{v:.1} m {pos}")
            }
        };
        format!(
            "azimuthal equidistant (WGS84) centred at lon {:.6}, lat {:.6}; field origin {}, {} of it",
            self.origin_lon_deg,
            self.origin_lat_deg,
            side(self.east_m, "east", "west"),
            side(self.north_m, "north", "south"),
        )
    }

    /// The projected (east, north) metres of a WGS84 point, before the frame shift.
    pub(crate) fn project(&self, lon_deg: f64, lat_deg: f64) -> (f64, f64) {
        let (c, p) = (self.centre(), LonLat::new(lon_deg, lat_deg));
        let d = Geodesic.distance(c, p);
        if d == 0.0 {
            return (0.0, 0.0);
        }
        let azimuth = Geodesic.bearing(c, p).to_radians();
        (d * azimuth.sin(), d * azimuth.cos())
    }

    fn centre(&self) -> LonLat<f64> {
        LonLat::new(self.origin_lon_deg, self.origin_lat_deg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn zurich() -> GeoReference {
        GeoReference {
            origin_lon_deg: 8.54,
            origin_lat_deg: 47.37,
            east_m: -123.4,
            north_m: -56.7,
        }
    }

    #[test]
    fn the_centre_projects_to_minus_the_offset() {
        let g = zurich();
        let (x, y) = g.to_field(8.54, 47.37);
        assert!(
            (x - 123.4).abs() < 1e-9 && (y - 56.7).abs() < 1e-9,
            "{x} {y}"
        );
        let (lon, lat) = g.to_lon_lat(123.4, 56.7);
        assert_eq!((lon, lat), (8.54, 47.37));
    }

    #[test]
    fn axes_point_east_and_north_with_geodesic_lengths() {
        let g = zurich();
        let (lon, lat) = g.to_lon_lat(123.4 + 1000.0, 56.7);
        assert!(
            lon > 8.54 && (lat - 47.37).abs() < 1e-4,
            "east: {lon} {lat}"
        );
        let d = Geodesic.distance(LonLat::new(8.54, 47.37), LonLat::new(lon, lat));
        assert!((d - 1000.0).abs() < 1e-6, "{d}");
        let (lon, lat) = g.to_lon_lat(123.4, 56.7 + 1000.0);
        assert!(
            (lon - 8.54).abs() < 1e-12 && lat > 47.37,
            "north: {lon} {lat}"
        );
    }

    #[test]
    fn describe_names_the_centre_and_the_offset() {
        assert_eq!(
            zurich().describe(),
            "azimuthal equidistant (WGS84) centred at lon 8.540000, lat 47.370000; field origin 123.4 m west, 56.7 m south of it"
        );
    }
}
