//! The rolling guide shoe: Hertz line contact of the rubber tyre in series
//! with the shoe spring (paper Eqs. 7–8), and its least-squares linear fit.

use crate::config::{ShoeConfig, ShoeModel};
use crate::quadrature::integrate_interval;

/// The nonlinear shoe law `F(z)`, z in metres, F in newtons.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HertzShoe {
    /// Rubber coefficient `A = π·L·R·(1 − μ²)·E / d²` (N/m²): `F = A·z1²`.
    pub a: f64,
    /// Series spring stiffness (N/m).
    pub ks: f64,
}

impl HertzShoe {
    pub fn from_config(shoe: &ShoeConfig) -> Self {
        let a = std::f64::consts::PI
            * shoe.width
            * shoe.radius
            * (1.0 - shoe.mu * shoe.mu)
            * shoe.modulus
            / (shoe.d * shoe.d);
        Self { a, ks: shoe.k }
    }

    /// Rubber deformation `z1` for a total deformation `z ≥ 0`: the positive
    /// root of `A z1² + ks z1 − ks z = 0`, in the form without cancellation.
    fn rubber_deformation(&self, z: f64) -> f64 {
        2.0 * self.ks * z / (self.ks + (self.ks * self.ks + 4.0 * self.a * self.ks * z).sqrt())
    }

    /// Eq. 8 extended oddly (`F(−z) = −F(z)`: the pretension keeps both
    /// rollers in contact). Algebraically identical to Eq. 8 but evaluated
    /// as `A·z1²`, which keeps full precision near z = 0 where Eq. 8 as
    /// printed subtracts two numbers of ~3.8 kN to get a few newtons.
    pub fn force(&self, z: f64) -> f64 {
        let z1 = self.rubber_deformation(z.abs());
        (self.a * z1 * z1).copysign(z)
    }

    /// dF/dz; zero at z = 0 (the law is quadratic there, not linear).
    pub fn stiffness(&self, z: f64) -> f64 {
        let z1 = self.rubber_deformation(z.abs());
        2.0 * self.a * z1 * self.ks / (2.0 * self.a * z1 + self.ks)
    }

    /// Least-squares slope through the origin over `[0, z_fit]`:
    /// `k_lin = 3/z_fit³ ∫₀^z_fit z F(z) dz` (N/m). The integrand is analytic
    /// on the closed interval, so a 32-point Gauss rule is exact to rounding.
    pub(crate) fn linear_fit(&self, z_fit: f64) -> f64 {
        3.0 / z_fit.powi(3) * integrate_interval(32, 0.0, z_fit, |z| z * self.force(z))
    }
}

/// The force law a run uses, with the other law kept for side-by-side output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShoeLaw {
    pub model: ShoeModel,
    pub hertz: HertzShoe,
    /// Slope of the fitted linear law (N/m).
    pub k_lin: f64,
    /// Upper end of the fit (m).
    pub z_fit: f64,
}

impl ShoeLaw {
    /// `z_fit_m`: the fit range, from `shoe.linear_fit_max_mm` or the rail's
    /// largest |deviation|.
    pub fn new(shoe: &ShoeConfig, z_fit_m: f64) -> Self {
        let hertz = HertzShoe::from_config(shoe);
        Self {
            model: shoe.model,
            hertz,
            k_lin: hertz.linear_fit(z_fit_m),
            z_fit: z_fit_m,
        }
    }

    /// Force of the chosen law at deviation z (m).
    pub fn force(&self, z: f64) -> f64 {
        self.force_with(self.model, z)
    }

    /// Force of the law not chosen (for comparison channels).
    pub(crate) fn other_force(&self, z: f64) -> f64 {
        let other = match self.model {
            ShoeModel::Nonlinear => ShoeModel::Linear,
            ShoeModel::Linear => ShoeModel::Nonlinear,
        };
        self.force_with(other, z)
    }

    pub(crate) fn force_with(&self, model: ShoeModel, z: f64) -> f64 {
        match model {
            ShoeModel::Nonlinear => self.hertz.force(z),
            ShoeModel::Linear => self.k_lin * z,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_shoe() -> HertzShoe {
        HertzShoe::from_config(&ShoeConfig::default())
    }

    /// Eq. 8 exactly as printed, for comparison with the stable form.
    fn eq8(s: &HertzShoe, z: f64) -> f64 {
        let k = s.ks;
        k * z - (k.powi(3) * z / s.a + k.powi(4) / (4.0 * s.a * s.a)).sqrt() + k * k / (2.0 * s.a)
    }

    #[test]
    fn rubber_coefficient_matches_the_model_contract() {
        // docs/model.md §2: A = 1.9119e8 N/m².
        let s = paper_shoe();
        assert!((s.a / 1.912e8 - 1.0).abs() < 5e-4, "A = {}", s.a);
    }

    #[test]
    fn force_at_one_millimetre() {
        // docs/model.md §2: F(1 mm) = 147.188 N (± 0.001).
        let f = paper_shoe().force(1e-3);
        assert!((f - 147.188).abs() < 1e-3, "F(1 mm) = {f}");
    }

    #[test]
    fn stable_form_equals_eq8_where_eq8_is_well_conditioned() {
        let s = paper_shoe();
        for i in 1..=50 {
            let z = i as f64 * 1e-4;
            let rel = (s.force(z) - eq8(&s, z)).abs() / s.force(z);
            assert!(rel < 1e-9, "z = {z}: {rel}");
        }
    }

    #[test]
    fn inversion_eq7_recovers_the_deformation() {
        // Eq. 8 was derived from z = z1 + F/ks with F = A z1²: invert and compare.
        let s = paper_shoe();
        for i in 1..=500 {
            let z = i as f64 * 1e-5; // 0.01 … 5 mm
            let f = s.force(z);
            let back = (f / s.a).sqrt() + f / s.ks;
            assert!(((back - z) / z).abs() < 1e-12, "z = {z}: back {back}");
        }
    }

    #[test]
    fn force_is_odd_and_flat_at_zero() {
        let s = paper_shoe();
        for z in [1e-6, 3e-4, 2e-3] {
            assert_eq!(s.force(-z), -s.force(z));
        }
        assert_eq!(s.force(0.0), 0.0);
        assert_eq!(s.stiffness(0.0), 0.0);
        // Quadratic start: F(z) ≈ A z² for z ≪ ks/A.
        let z = 1e-7;
        assert!((s.force(z) / (s.a * z * z) - 1.0).abs() < 1e-3);
        // Analytic stiffness against a central difference.
        let z = 8e-4;
        let h = 1e-9;
        let fd = (s.force(z + h) - s.force(z - h)) / (2.0 * h);
        assert!((s.stiffness(z) / fd - 1.0).abs() < 1e-6);
    }

    #[test]
    fn linear_fit_over_one_millimetre() {
        // docs/model.md §2: k_lin ≈ 115 696 N/m for z_fit = 1 mm (±1).
        let k = paper_shoe().linear_fit(1e-3);
        assert!((k - 115_696.0).abs() < 1.0, "k_lin = {k}");
        // Independent check by a 20 000-panel midpoint sum of the same integral.
        let n = 20_000;
        let h = 1e-3 / n as f64;
        let s = paper_shoe();
        let mid: f64 = (0..n)
            .map(|i| {
                let z = (i as f64 + 0.5) * h;
                z * s.force(z) * h
            })
            .sum();
        let k_mid = 3.0 / 1e-9 * mid;
        assert!((k - k_mid).abs() < 0.01, "{k} vs {k_mid}");
    }
}
