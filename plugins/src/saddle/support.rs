//! Does the scan support the fitted model? `SeamRefine`'s stations told apart by what the
//! data say there (issue 11 item 4: "a seam no data supports is not a result").
//!
//! A station that could not be refined is one of four things:
//! - **no data**: fewer than [`NO_DATA_POINTS`] cloud points within its radius at all (the far
//!   side of a single view, a shadow, a model seam out in the air). Not `min_points`: a 2–3 mm
//!   scan holds 10–25 points in a 7 mm disc where it sees both surfaces, too few to refine but
//!   plenty to test the model against;
//! - **one side**: points around it, but under [`SIDE_POINTS`] on one of the fitted surfaces
//!   clear of the corner zone (within `band` of it, farther than `corner` from the other):
//!   they support one surface, not the seam where it meets the other (the edge of a view, a
//!   wrong fit's seam running along one real surface, or two wrongly fitted surfaces
//!   crossing at a shallow angle, where the points of one real surface lie near both);
//! - **thin**: at least [`SIDE_POINTS`] points on each surface clear of the corner zone, at
//!   most half of all the points off both surfaces, but too few on a side to fit (a sparse
//!   scan): the data agree with the model, they are only too few to measure an offset;
//! - **off the model**: the data there contradict the fit: both sides held `min_points` but
//!   the fit or the two-surface solve rejected them (offsets beyond the band or
//!   `max_correction`), the station disagrees with its neighbours (inconsistent), or over
//!   half of the points around it lie off both fitted surfaces (outside the band).
//!
//! Flank stations (the surfaces meet at under `min_angle`) and stations off the model seam
//! are decided by the geometry, not the data. Two guards follow ([`SupportCounts::check`]):
//! too many stations off the model among those with data (`max_off_model`), and too few
//! stations whose data lie on the model, refined or thin (`min_supported`): a fit whose seam
//! runs where the scan has nothing (a branch fitted as the main pipe, R 1922 mm for 57 mm).

use super::refine::{Station, StationStatus};

/// Fewer cloud points than this within a station's radius: no data there. A few stray points
/// (outliers, mixed pixels) say nothing about the model.
pub const NO_DATA_POINTS: usize = 5;
/// A station's data support the seam only with at least this many points on each surface.
pub const SIDE_POINTS: usize = 2;

/// What the data say at one station (module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Support {
    /// Refined from its own data: the data fit the model here.
    Refined,
    /// Points on the model, too few to refine.
    Thin,
    /// Too few points around to say anything.
    NoData,
    /// Points on one fitted surface only.
    OneSide,
    /// Data that the refinement rejected or that lie off the fitted surfaces.
    OffModel,
    /// Flank or off the model seam: decided by the geometry.
    Geometry,
}

/// The support of one station with `min_points` per side.
pub fn support(st: &Station, min_points: usize) -> Support {
    let on = st.on_model[0] + st.on_model[1];
    match st.status {
        StationStatus::Refined => Support::Refined,
        StationStatus::Flank | StationStatus::OffModel => Support::Geometry,
        StationStatus::Inconsistent => Support::OffModel,
        StationStatus::Weak if st.points.iter().all(|&k| k >= min_points) => Support::OffModel,
        StationStatus::Weak if st.near < NO_DATA_POINTS => Support::NoData,
        // over half the points off both surfaces (the corner zone's are neither on nor off)
        StationStatus::Weak if 2 * st.near.saturating_sub(on + st.corner_zone) > st.near => {
            Support::OffModel
        }
        StationStatus::Weak if st.on_model.iter().any(|&k| k < SIDE_POINTS) => Support::OneSide,
        StationStatus::Weak => Support::Thin,
    }
}

/// The stations counted by [`Support`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SupportCounts {
    pub refined: usize,
    pub thin: usize,
    pub no_data: usize,
    pub one_side: usize,
    pub off_model: usize,
    pub geometry: usize,
}

impl SupportCounts {
    pub fn of(stations: &[Station], min_points: usize) -> Self {
        let mut c = SupportCounts::default();
        for st in stations {
            match support(st, min_points) {
                Support::Refined => c.refined += 1,
                Support::Thin => c.thin += 1,
                Support::NoData => c.no_data += 1,
                Support::OneSide => c.one_side += 1,
                Support::OffModel => c.off_model += 1,
                Support::Geometry => c.geometry += 1,
            }
        }
        c
    }

    pub fn total(&self) -> usize {
        self.refined + self.thin + self.no_data + self.one_side + self.off_model + self.geometry
    }

    /// Stations whose data lie on the model: refined or thin.
    pub fn supported(&self) -> usize {
        self.refined + self.thin
    }

    /// Stations with data on both surfaces or off them: supported or off the model (one-sided
    /// stations neither support nor contradict the seam).
    pub fn with_data(&self) -> usize {
        self.supported() + self.off_model
    }

    /// Share (0..1) of the stations with data whose data contradict the model; 0 when no
    /// station has data.
    pub fn off_model_share(&self) -> f64 {
        share(self.off_model, self.with_data())
    }

    /// Share (0..1) of all stations whose data lie on the model.
    pub fn supported_share(&self) -> f64 {
        share(self.supported(), self.total())
    }

    /// `Err` with the counts when more than `max_off_model` of the stations with data
    /// contradict the model, or fewer than `min_supported` of all stations have data on it
    /// (shares 0..1; `max_off_model` 1 and `min_supported` 0 never fail).
    pub fn check(&self, max_off_model: f64, min_supported: f64, model: &str) -> Result<(), String> {
        let counts = format!(
            "{} stations: {} refined, {} with too few points on the model to refine, {} with \
             no data around them, {} with data clear of the corner on one surface only, {} off \
             the model, {} flank",
            self.total(),
            self.refined,
            self.thin,
            self.no_data,
            self.one_side,
            self.off_model,
            self.geometry
        );
        let hint = "check the fit (is the part in view, are the units right?)";
        if max_off_model < 1.0 && self.off_model_share() > max_off_model {
            return Err(format!(
                "the scan contradicts the fitted model ({model}): {:.0} % of the stations with \
                 data reject it (points off the fitted surfaces, implausible offsets or \
                 disagreeing with their neighbours; above max_off_model = {:.0} %) — {counts}; \
                 {hint} or set max_off_model: 1 to accept the model seam",
                100.0 * self.off_model_share(),
                100.0 * max_off_model,
            ));
        }
        if self.supported_share() < min_supported {
            return Err(format!(
                "no data supports the fitted model ({model}): only {:.0} % of the stations \
                 have scan points on both fitted surfaces (below min_supported = {:.0} %) — \
                 {counts}; {hint} or set min_supported: 0 to accept the model seam",
                100.0 * self.supported_share(),
                100.0 * min_supported,
            ));
        }
        Ok(())
    }
}

fn share(k: usize, n: usize) -> f64 {
    if n == 0 { 0.0 } else { k as f64 / n as f64 }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Point3, Vector3};

    use super::*;

    fn station(status: StationStatus, near: usize) -> Station {
        Station {
            model: Point3::origin(),
            tangent: Vector3::x(),
            status,
            offsets: [0.0; 2],
            applied: [0.0; 2],
            points: [0; 2],
            near,
            on_model: [0; 2],
            corner_zone: 0,
            refined: Point3::origin(),
        }
    }

    /// A weak station: `near` points around, `points` used per side, `on` within the band.
    fn weak(near: usize, points: [usize; 2], on: [usize; 2]) -> Station {
        Station {
            points,
            on_model: on,
            ..station(StationStatus::Weak, near)
        }
    }

    #[test]
    fn no_data_one_side_thin_data_and_data_off_the_model_are_told_apart() {
        use StationStatus::*;
        // min_points 10
        let st = [
            station(Refined, 500),
            weak(4, [0, 0], [2, 2]),      // next to nothing around: no data
            weak(60, [12, 14], [25, 30]), // both sides full, yet rejected: off the model
            weak(40, [12, 6], [14, 8]),   // over half on the surfaces, too few to fit: thin
            weak(12, [3, 2], [4, 3]),     // a sparse scan's station: thin, not "no data"
            weak(40, [12, 7], [10, 8]),   // most points around off both surfaces: off the model
            weak(20, [11, 0], [18, 1]),   // data on the main surface only: one side
            station(Inconsistent, 300),
            station(Flank, 400),
            station(OffModel, 0),
        ];
        let kinds: Vec<Support> = st.iter().map(|s| support(s, 10)).collect();
        use Support as S;
        assert_eq!(
            kinds,
            [
                S::Refined,
                S::NoData,
                S::OffModel,
                S::Thin,
                S::Thin,
                S::OffModel,
                S::OneSide,
                S::OffModel,
                S::Geometry,
                S::Geometry
            ]
        );
        let c = SupportCounts::of(&st, 10);
        assert_eq!((c.total(), c.supported(), c.with_data()), (10, 3, 6));
        assert!((c.off_model_share() - 0.5).abs() < 1e-12);
        assert!((c.supported_share() - 0.3).abs() < 1e-12);
        assert!(c.check(0.5, 0.3, "m").is_ok());
        assert!(c.check(1.0, 0.0, "m").is_ok());
        let e = c.check(0.4, 0.0, "main R 57.2 mm").unwrap_err();
        assert!(
            e.contains("contradicts the fitted model (main R 57.2 mm): 50 %")
                && e.contains("max_off_model = 40 %")
                && e.contains(
                    "10 stations: 1 refined, 2 with too few points on the model to refine, 1 \
                     with no data around them, 1 with data clear of the corner on one surface \
                     only, 3 off the model, 2 flank"
                ),
            "{e}"
        );
        let e = c.check(1.0, 0.35, "m").unwrap_err();
        assert!(
            e.contains("only 30 %") && e.contains("min_supported = 35 %"),
            "{e}"
        );
    }

    #[test]
    fn a_sparse_scan_on_the_model_is_supported_a_seam_in_the_air_or_along_one_surface_is_not() {
        // a sparse single view of the right pipes: a third of the stations see 8-20 points on
        // both surfaces (none refined), the rest nothing
        let sparse: Vec<Station> = (0..64)
            .map(|i| {
                if i < 22 {
                    weak(8 + i % 13, [3, 2], [(9 + i % 13) / 2, 3])
                } else {
                    weak(i % 3, [0, 0], [0, 0])
                }
            })
            .collect();
        let c = SupportCounts::of(&sparse, 30);
        assert_eq!((c.thin, c.no_data, c.off_model), (22, 42, 0));
        assert!(c.check(0.5, 0.25, "m").is_ok());
        // a wrong fit whose seam runs where the scan has nothing
        let air: Vec<Station> = (0..500).map(|_| weak(2, [0, 0], [0, 0])).collect();
        let c = SupportCounts::of(&air, 30);
        assert_eq!((c.no_data, c.with_data()), (500, 0));
        assert_eq!(c.off_model_share(), 0.0);
        assert!(c.check(0.5, 0.0, "m").is_ok());
        let e = c.check(0.5, 0.1, "m").unwrap_err();
        assert!(
            e.starts_with("no data supports the fitted model (m): only 0 %"),
            "{e}"
        );
        // a wrong fit whose seam runs along one real surface: data, but on one side only
        let along: Vec<Station> = (0..100).map(|_| weak(40, [25, 0], [38, 0])).collect();
        let c = SupportCounts::of(&along, 30);
        assert_eq!((c.one_side, c.supported()), (100, 0));
        assert!(c.check(0.5, 0.1, "m").is_err());
        // two wrongly fitted surfaces crossing at a shallow angle over one real surface: its
        // points lie within the band of both, in the corner zone, neither on a side nor off
        let crossing: Vec<Station> = (0..100)
            .map(|_| Station {
                corner_zone: 27,
                ..weak(30, [1, 1], [1, 1])
            })
            .collect();
        let c = SupportCounts::of(&crossing, 30);
        assert_eq!((c.one_side, c.off_model, c.supported()), (100, 0, 0));
        assert!(c.check(0.5, 0.25, "m").is_err());
    }
}
