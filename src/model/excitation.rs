//! From motion and rail to the generalized force on the car (docs/model.md §4).
//!
//! The stations sit at the mean geometry (`S + l̄1`, `S − l̄2`), so the
//! excitation is deterministic in the random car parameters.

use super::load::GeneralizedLoad;
use super::motion::Motion;
use super::rail::{RailError, RailProfile};
use super::shoe::ShoeLaw;

/// Everything the car feels at every time step, per shoe and generalized.
#[derive(Debug, Clone, PartialEq)]
pub struct Excitation {
    pub t: Vec<f64>,
    pub y_upper: Vec<f64>,
    pub y_lower: Vec<f64>,
    pub d_upper_mm: Vec<f64>,
    pub d_lower_mm: Vec<f64>,
    /// Force of one upper shoe with the chosen law (N).
    pub f_upper: Vec<f64>,
    pub f_lower: Vec<f64>,
    /// The same with the other law (nonlinear ↔ linear), for comparison.
    pub f_upper_other: Vec<f64>,
    pub f_lower_other: Vec<f64>,
    /// Generalized force on x (N) and moment on θ (N·m).
    pub load: GeneralizedLoad,
}

/// Mean station geometry: upper station `l1` above, lower `l2` below the centroid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stations {
    pub l1: f64,
    pub l2: f64,
}

impl Stations {
    pub(crate) fn heights(&self, centroid: f64) -> (f64, f64) {
        (centroid + self.l1, centroid - self.l2)
    }

    /// What one shoe force at each station adds to `[force_x, moment]`:
    /// two shoes per station, the upper l̄1 above the centroid, the lower
    /// l̄2 below, so `[[2, −2 l̄1], [2, 2 l̄2]]` (upper, lower).
    pub fn directions(&self) -> [[f64; 2]; 2] {
        [[2.0, -2.0 * self.l1], [2.0, 2.0 * self.l2]]
    }

    /// `[2F_u + 2F_l, −2 l̄1 F_u + 2 l̄2 F_l]` for per-shoe forces F_u, F_l.
    pub(crate) fn generalized(&self, f_upper: f64, f_lower: f64) -> [f64; 2] {
        let [u, l] = self.directions();
        [
            u[0] * f_upper + l[0] * f_lower,
            u[1] * f_upper + l[1] * f_lower,
        ]
    }

    /// Lowest and highest rail heights a shoe reaches.
    pub fn reach(&self, motion: &Motion, duration: f64) -> (f64, f64) {
        let (s0, s1) = motion.height_range(duration);
        (s0 - self.l2, s1 + self.l1)
    }
}

/// Time grid `t_n = n·dt`, n = 0..=steps.
pub(crate) fn time_grid(steps: usize, dt: f64) -> Vec<f64> {
    (0..=steps).map(|n| n as f64 * dt).collect()
}

impl Excitation {
    pub fn build(
        t: &[f64],
        motion: &Motion,
        stations: Stations,
        rail: &RailProfile,
        law: &ShoeLaw,
    ) -> Result<Self, RailError> {
        let n = t.len();
        let mut e = Excitation {
            t: t.to_vec(),
            y_upper: Vec::with_capacity(n),
            y_lower: Vec::with_capacity(n),
            d_upper_mm: Vec::with_capacity(n),
            d_lower_mm: Vec::with_capacity(n),
            f_upper: Vec::with_capacity(n),
            f_lower: Vec::with_capacity(n),
            f_upper_other: Vec::with_capacity(n),
            f_lower_other: Vec::with_capacity(n),
            load: GeneralizedLoad::with_capacity(n),
        };
        for &ti in t {
            let (yu, yl) = stations.heights(motion.at(ti).position);
            let (du, dl) = (rail.deviation_at(yu)?, rail.deviation_at(yl)?);
            let (fu, fl) = (law.force(du * 1e-3), law.force(dl * 1e-3));
            e.y_upper.push(yu);
            e.y_lower.push(yl);
            e.d_upper_mm.push(du);
            e.d_lower_mm.push(dl);
            e.f_upper.push(fu);
            e.f_lower.push(fl);
            e.f_upper_other.push(law.other_force(du * 1e-3));
            e.f_lower_other.push(law.other_force(dl * 1e-3));
            e.load.push(stations.generalized(fu, fl));
        }
        Ok(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{MotionConfig, ShoeConfig};

    #[test]
    fn generalized_force_is_the_moment_balance_of_four_shoes() {
        let s = Stations { l1: 1.6, l2: 1.4 };
        let [fx, m] = s.generalized(10.0, -4.0);
        assert_eq!(fx, 2.0 * 10.0 + 2.0 * -4.0);
        // two shoes at +1.6 m pushing +10 N, two at −1.4 m pushing −4 N:
        // moment of lateral forces about the centroid, θ positive when x − hθ.
        assert!((m - (-2.0 * 1.6 * 10.0 + 2.0 * 1.4 * -4.0)).abs() < 1e-12);
    }

    #[test]
    fn upper_station_meets_the_first_joint_first() {
        let motion = Motion::from_config(&MotionConfig::default());
        let s = Stations { l1: 1.6, l2: 1.4 };
        let rail = RailProfile::survey(vec![-2.0, 60.0], vec![0.0, 0.0]).unwrap();
        let law = ShoeLaw::new(&ShoeConfig::default(), 1e-3);
        let t = time_grid(6250, 1e-3);
        let e = Excitation::build(&t, &motion, s, &rail, &law).unwrap();
        assert_eq!(e.y_upper[0], 1.6);
        assert_eq!(e.y_lower[0], -1.4);
        assert!((e.y_upper[6250] - 51.6).abs() < 1e-9);
        assert!(e.load.force_x.iter().all(|&f| f == 0.0));
    }

    #[test]
    fn a_rail_too_short_is_an_error_not_zero() {
        let motion = Motion::from_config(&MotionConfig::default());
        let s = Stations { l1: 1.6, l2: 1.4 };
        let rail = RailProfile::survey(vec![-2.0, 30.0], vec![0.0, 0.0]).unwrap();
        let law = ShoeLaw::new(&ShoeConfig::default(), 1e-3);
        let t = time_grid(6250, 1e-3);
        let err = Excitation::build(&t, &motion, s, &rail, &law).unwrap_err();
        assert!(matches!(err, RailError::OutOfRange { .. }), "{err}");
    }
}
