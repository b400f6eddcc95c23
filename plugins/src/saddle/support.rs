//! Does the scan support the fitted model? `SeamRefine`'s stations told apart by what the
//! data say there (issue 11 item 4: "a seam no data supports is not a result").
//!
//! A station that could not be refined is one of three things:
//! - **no data**: fewer than `min_points` cloud points within its radius at all (the far side
//!   of a single view, a shadow, a model seam out in the air);
//! - **thin**: points around it, at least half of them on the fitted surfaces (inside the
//!   `band`, outside the corner zone), but too few on a side to fit (a sparse scan): the data
//!   agree with the model, they are only too few to measure an offset;
//! - **off the model**: the data there contradict the fit: both sides held `min_points` but
//!   the fit or the two-surface solve rejected them (offsets beyond the band or
//!   `max_correction`), the station disagrees with its neighbours (inconsistent), or most of
//!   the points around it lie off both fitted surfaces.
//!
//! Flank stations (the surfaces meet at under `min_angle`) and stations off the model seam
//! are decided by the geometry, not the data. Two guards follow ([`SupportCounts::check`]):
//! too many stations off the model among those with data (`max_off_model`), and too few
//! stations whose data lie on the model, refined or thin (`min_supported`): a fit whose seam
//! runs where the scan has nothing (a branch fitted as the main pipe, R 1922 mm for 57 mm).

use super::refine::{Station, StationStatus};

/// What the data say at one station (module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Support {
    /// Refined from its own data: the data fit the model here.
    Refined,
    /// Points on the model, too few to refine.
    Thin,
    /// Too few points around to say anything.
    NoData,
    /// Data that the refinement rejected or that lie off the fitted surfaces.
    OffModel,
    /// Flank or off the model seam: decided by the geometry.
    Geometry,
}

/// The support of one station with `min_points` per side.
pub fn support(st: &Station, min_points: usize) -> Support {
    let on = st.points[0] + st.points[1];
    match st.status {
        StationStatus::Refined => Support::Refined,
        StationStatus::Flank | StationStatus::OffModel => Support::Geometry,
        StationStatus::Inconsistent => Support::OffModel,
        StationStatus::Weak if st.points.iter().all(|&k| k >= min_points) => Support::OffModel,
        StationStatus::Weak if st.near < min_points => Support::NoData,
        StationStatus::Weak if 2 * on >= st.near => Support::Thin,
        StationStatus::Weak => Support::OffModel,
    }
}

/// The stations counted by [`Support`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SupportCounts {
    pub refined: usize,
    pub thin: usize,
    pub no_data: usize,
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
                Support::OffModel => c.off_model += 1,
                Support::Geometry => c.geometry += 1,
            }
        }
        c
    }

    pub fn total(&self) -> usize {
        self.refined + self.thin + self.no_data + self.off_model + self.geometry
    }

    /// Stations whose data lie on the model: refined or thin.
    pub fn supported(&self) -> usize {
        self.refined + self.thin
    }

    /// Stations with data: supported or off the model.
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
             no data around them, {} off the model, {} flank",
            self.total(),
            self.refined,
            self.thin,
            self.no_data,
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
                 have scan points on the fitted surfaces (below min_supported = {:.0} %) — \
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
            refined: Point3::origin(),
        }
    }

    fn weak(near: usize, points: [usize; 2]) -> Station {
        Station {
            points,
            ..station(StationStatus::Weak, near)
        }
    }

    #[test]
    fn no_data_thin_data_and_data_off_the_model_are_told_apart() {
        use StationStatus::*;
        // min_points 10
        let st = [
            station(Refined, 500),
            weak(9, [0, 0]),    // next to nothing around: no data
            weak(60, [12, 14]), // both sides full, yet rejected: off the model
            weak(40, [12, 9]),  // about half the points on the surfaces, one side short: thin
            weak(40, [12, 7]),  // most points around off both surfaces: off the model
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
                S::OffModel,
                S::OffModel,
                S::Geometry,
                S::Geometry
            ]
        );
        let c = SupportCounts::of(&st, 10);
        assert_eq!((c.total(), c.supported(), c.with_data()), (8, 2, 5));
        assert!((c.off_model_share() - 0.6).abs() < 1e-12);
        assert!((c.supported_share() - 0.25).abs() < 1e-12);
        assert!(c.check(0.6, 0.25, "m").is_ok());
        assert!(c.check(1.0, 0.0, "m").is_ok());
        let e = c.check(0.5, 0.0, "main R 57.2 mm").unwrap_err();
        assert!(
            e.contains("contradicts the fitted model (main R 57.2 mm): 60 %")
                && e.contains("max_off_model = 50 %")
                && e.contains(
                    "8 stations: 1 refined, 1 with too few points on the model to \
                               refine, 1 with no data around them, 3 off the model, 2 flank"
                ),
            "{e}"
        );
        let e = c.check(1.0, 0.3, "m").unwrap_err();
        assert!(
            e.contains("only 25 %") && e.contains("min_supported = 30 %"),
            "{e}"
        );
    }

    #[test]
    fn a_sparse_scan_on_the_model_is_supported_a_seam_in_the_air_is_not() {
        // a sparse scan of the right pipes: every station thin
        let sparse: Vec<Station> = (0..64).map(|_| weak(70, [20, 18])).collect();
        let c = SupportCounts::of(&sparse, 30);
        assert_eq!((c.thin, c.off_model), (64, 0));
        assert!(c.check(0.5, 0.5, "m").is_ok());
        // a wrong fit whose seam runs where the scan has nothing
        let air: Vec<Station> = (0..500).map(|_| weak(2, [0, 0])).collect();
        let c = SupportCounts::of(&air, 30);
        assert_eq!((c.no_data, c.with_data()), (500, 0));
        assert_eq!(c.off_model_share(), 0.0);
        assert!(c.check(0.5, 0.0, "m").is_ok());
        let e = c.check(0.5, 0.1, "m").unwrap_err();
        assert!(
            e.starts_with("no data supports the fitted model (m): only 0 %"),
            "{e}"
        );
    }
}
