//! Which expansion coefficients a run keeps and how each response quantity's
//! history is accumulated step by step: mean, SD, the kept coefficients,
//! and the energies behind the truncation estimate and the Sobol shares.

use super::basis::Basis;
use crate::config::BasisKind;

/// Most coefficients kept per step and quantity; larger bases keep the
/// terms of lowest total degree and the energy of the rest (so the SD can
/// still be rebuilt from a recording).
pub const MAX_RECORDED_TERMS: usize = 64;

/// Basis positions kept: all when there are few, else the lowest total degrees.
pub fn recorded_terms(basis: &Basis) -> Vec<usize> {
    let mut order: Vec<usize> = (0..basis.len()).collect();
    order.sort_by_key(|&i| (basis.indices[i].iter().sum::<usize>(), i));
    order.truncate(MAX_RECORDED_TERMS);
    order.sort_unstable();
    order
}

/// Which basis terms are kept on the recording and which are of the
/// highest degree.
#[derive(Debug, Clone, PartialEq)]
pub struct TermMasks {
    pub keep: Vec<bool>,
    pub top: Vec<bool>,
    /// The one variable a term depends on (first-order Sobol share), if one.
    pub only: Vec<Option<usize>>,
    /// The variables a term depends on (total Sobol share).
    pub involves: Vec<Vec<usize>>,
    /// Number of random variables.
    pub variables: usize,
    /// Per term, the 0/1 weight of its energy in each sum `push` keeps:
    /// total, rest, top, first-order share of each variable, total share of
    /// each variable (padded to `lanes`), `[α][lane]` flattened.
    weights: Vec<f64>,
    lanes: usize,
}

/// The sums `CoefficientHistory::push` keeps besides the per-variable ones.
const FIXED_SUMS: usize = 3;

/// Room for the sums of up to 14 random variables (8 are accepted).
const MAX_LANES: usize = 32;

impl TermMasks {
    pub fn new(basis: &Basis, recorded: &[usize]) -> Self {
        let mut keep = vec![false; basis.len()];
        for &a in recorded {
            keep[a] = true;
        }
        let top: Vec<bool> = basis
            .indices
            .iter()
            .map(|alpha| match basis.kind {
                BasisKind::Tensor => alpha.iter().copied().max().unwrap_or(0) == basis.order,
                BasisKind::Total => alpha.iter().sum::<usize>() == basis.order,
            })
            .collect();
        let involves: Vec<Vec<usize>> = basis
            .indices
            .iter()
            .map(|alpha| (0..alpha.len()).filter(|&i| alpha[i] > 0).collect())
            .collect();
        let only: Vec<Option<usize>> = involves
            .iter()
            .map(|v| if v.len() == 1 { Some(v[0]) } else { None })
            .collect();
        let variables = basis.dims();
        let lanes = (FIXED_SUMS + 2 * variables).next_multiple_of(8);
        assert!(lanes <= MAX_LANES, "{variables} random variables");
        let mut weights = vec![0.0; lanes * basis.len()];
        for (a, w) in weights.chunks_exact_mut(lanes).enumerate().skip(1) {
            w[0] = 1.0;
            w[1] = f64::from(u8::from(!keep[a]));
            w[2] = f64::from(u8::from(top[a]));
            if let Some(i) = only[a] {
                w[FIXED_SUMS + i] = 1.0;
            }
            for &i in &involves[a] {
                w[FIXED_SUMS + variables + i] = 1.0;
            }
        }
        Self {
            keep,
            top,
            only,
            involves,
            variables,
            weights,
            lanes,
        }
    }
}

/// Statistics and kept coefficients of one response quantity, every step.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CoefficientHistory {
    /// Kept coefficients, `[step][k]` flattened (k over `PceResponse::recorded`).
    pub recorded: Vec<f64>,
    /// Σ a_α² over the non-mean terms not kept (0 when all are kept).
    pub rest_energy: Vec<f64>,
    /// Σ a_α² over the terms of the highest degree (max_i α_i = p for a
    /// tensor basis, |α| = p for total degree): the truncation indicator
    /// of bases too large to solve at one more order.
    pub top_energy: Vec<f64>,
    /// a_0.
    pub mean: Vec<f64>,
    /// √(Σ_{α≠0} a_α²).
    pub sd: Vec<f64>,
    /// Σ a_α² over the terms of variable i alone, `[step][i]` flattened
    /// (the numerator of the first-order Sobol index, docs/model.md §13).
    pub first_energy: Vec<f64>,
    /// Σ a_α² over the terms that involve variable i (total index).
    pub total_energy: Vec<f64>,
}

impl CoefficientHistory {
    pub(crate) fn with_capacity(steps: usize, kept: usize) -> Self {
        Self {
            recorded: Vec::with_capacity(steps * kept),
            rest_energy: Vec::with_capacity(steps),
            top_energy: Vec::with_capacity(steps),
            mean: Vec::with_capacity(steps),
            sd: Vec::with_capacity(steps),
            first_energy: Vec::new(),
            total_energy: Vec::new(),
        }
    }

    /// Add one step: `coefficient(α)` for every α.
    pub(crate) fn push(
        &mut self,
        masks: &TermMasks,
        recorded: &[usize],
        coefficient: impl Fn(usize) -> f64,
    ) {
        // Every sum over α ascending, as one lane of `acc`: a weight of 1
        // adds a_α² exactly, 0 adds +0, so each lane is the sum term by
        // term in the order a scalar loop takes — and the lanes vectorise.
        let lanes = masks.lanes;
        // on the stack: this runs three times a step
        let mut acc = [0.0f64; MAX_LANES];
        let acc = &mut acc[..lanes];
        for (a, w) in masks.weights.chunks_exact(lanes).enumerate().skip(1) {
            let c = coefficient(a);
            let c2 = c * c;
            for (s, w) in acc.iter_mut().zip(w) {
                *s += w * c2;
            }
        }
        let v = masks.variables;
        self.mean.push(coefficient(0));
        self.sd.push(acc[0].sqrt());
        self.rest_energy.push(acc[1]);
        self.top_energy.push(acc[2]);
        self.first_energy
            .extend_from_slice(&acc[FIXED_SUMS..FIXED_SUMS + v]);
        self.total_energy
            .extend_from_slice(&acc[FIXED_SUMS + v..FIXED_SUMS + 2 * v]);
        self.recorded
            .extend(recorded.iter().map(|&a| coefficient(a)));
    }

    /// The kept coefficients of step n.
    pub fn at(&self, n: usize, kept: usize) -> &[f64] {
        &self.recorded[n * kept..(n + 1) * kept]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stochastic::basis::Family;

    /// The lane sums equal, bit for bit, the sums a scalar loop over α
    /// ascending takes, on bases with 2, 3 and 6 variables (7, 9 and 15
    /// sums: one, two and two lanes of eight) and coefficients spanning
    /// twelve orders of magnitude, some kept and some not.
    #[test]
    fn lane_sums_equal_the_scalar_sums_bit_for_bit() {
        for (dims, order, kind) in [
            (2, 3, BasisKind::Tensor),
            (3, 4, BasisKind::Total),
            (6, 2, BasisKind::Tensor),
        ] {
            let basis = Basis::new(vec![Family::Hermite; dims], order, kind);
            let recorded: Vec<usize> = (0..basis.len()).step_by(3).collect();
            let masks = TermMasks::new(&basis, &recorded);
            let coefficient =
                |a: usize| ((a * 7919) % 1013) as f64 / 1013.0 * 10f64.powi(-((a % 13) as i32));
            let mut history = CoefficientHistory::default();
            history.push(&masks, &recorded, coefficient);
            let (mut energy, mut rest, mut top) = (0.0f64, 0.0f64, 0.0f64);
            let mut first = vec![0.0f64; dims];
            let mut total = vec![0.0f64; dims];
            for a in 1..basis.len() {
                let c2 = coefficient(a) * coefficient(a);
                energy += c2;
                if !masks.keep[a] {
                    rest += c2;
                }
                if masks.top[a] {
                    top += c2;
                }
                if let Some(i) = masks.only[a] {
                    first[i] += c2;
                }
                for &i in &masks.involves[a] {
                    total[i] += c2;
                }
            }
            assert_eq!(history.sd[0].to_bits(), energy.sqrt().to_bits());
            assert_eq!(history.rest_energy[0].to_bits(), rest.to_bits());
            assert_eq!(history.top_energy[0].to_bits(), top.to_bits());
            assert!(rest > 0.0 && top > 0.0);
            assert_eq!(history.first_energy, first);
            assert_eq!(history.total_energy, total);
            assert_eq!(history.mean, vec![coefficient(0)]);
        }
    }
}
