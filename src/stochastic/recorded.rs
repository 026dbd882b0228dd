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
        let mut acc = vec![0.0; lanes];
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
