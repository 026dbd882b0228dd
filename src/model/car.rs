//! The 2-DOF car (lateral x, rotation θ about the centroid; paper Eq. 21).

use nalgebra::{Matrix2, SymmetricEigen};

/// Physical car parameters (one realization or the means).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarParameters {
    pub m: f64,
    pub j: f64,
    pub k: f64,
    pub c: f64,
    pub l1: f64,
    pub l2: f64,
}

impl CarParameters {
    /// From values in `config::PARAMETER_NAMES` order.
    pub fn from_array(p: [f64; 6]) -> Self {
        Self {
            m: p[0],
            j: p[1],
            k: p[2],
            c: p[3],
            l1: p[4],
            l2: p[5],
        }
    }

    pub fn mass(&self) -> Matrix2<f64> {
        Matrix2::new(self.m, 0.0, 0.0, self.j)
    }

    /// Four shoes of stiffness `s`, two at +l1 and two at −l2.
    fn shoe_matrix(&self, s: f64) -> Matrix2<f64> {
        let off = -2.0 * s * (self.l1 - self.l2);
        Matrix2::new(
            4.0 * s,
            off,
            off,
            2.0 * s * (self.l1 * self.l1 + self.l2 * self.l2),
        )
    }

    pub fn stiffness(&self) -> Matrix2<f64> {
        self.shoe_matrix(self.k)
    }

    pub fn damping(&self) -> Matrix2<f64> {
        self.shoe_matrix(self.c)
    }

    /// Undamped natural frequencies (Hz), ascending: eigenvalues of
    /// M^{-1/2} K M^{-1/2}.
    pub fn natural_frequencies_hz(&self) -> [f64; 2] {
        let s = Matrix2::new(1.0 / self.m.sqrt(), 0.0, 0.0, 1.0 / self.j.sqrt());
        let eig = SymmetricEigen::new(s * self.stiffness() * s);
        let mut w: Vec<f64> = eig.eigenvalues.iter().map(|l| l.sqrt()).collect();
        w.sort_by(f64::total_cmp);
        let hz = |w: f64| w / (2.0 * std::f64::consts::PI);
        [hz(w[0]), hz(w[1])]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::CarConfig;

    #[test]
    fn default_natural_frequencies() {
        // Expected ≈ 0.87 Hz and 1.07 Hz. By hand: M^{-1/2}KM^{-1/2} =
        // [[30, −2.4495], [−2.4495, 45.2]], eigenvalues 29.617 and 45.583.
        let car = CarParameters::from_array(CarConfig::default().means());
        let f = car.natural_frequencies_hz();
        let expect =
            [29.6172f64.sqrt(), 45.5828f64.sqrt()].map(|w| w / (2.0 * std::f64::consts::PI));
        assert!(
            (f[0] - expect[0]).abs() < 1e-4 && (f[1] - expect[1]).abs() < 1e-4,
            "{f:?}"
        );
        assert!((f[0] - 0.87).abs() < 0.01 && (f[1] - 1.07).abs() < 0.01);
    }

    #[test]
    fn stiffness_is_the_paper_matrix() {
        let car = CarParameters::from_array(CarConfig::default().means());
        let k = car.stiffness();
        assert_eq!(k[(0, 0)], 30_000.0);
        assert!((k[(0, 1)] + 3_000.0).abs() < 1e-9);
        assert!((k[(1, 1)] - 67_800.0).abs() < 1e-9);
        assert_eq!(k[(0, 1)], k[(1, 0)]);
    }
}
