//! Which expansion coefficients a run keeps and how each response quantity's
//! history is accumulated step by step: mean, SD, the kept coefficients,
//! and the energies behind the truncation estimate and the Sobol shares.

use super::basis::Basis;
use crate::config::BasisKind;

/// Most coefficients kept per step and quantity; larger bases keep the
/// terms of lowest total degree and the energy of the rest (so the SD can
/// still be rebuilt from a recording).
pub(crate) const MAX_RECORDED_TERMS: usize = 64;

/// Basis positions kept: all when there are few, else the lowest total degrees.
pub(crate) fn recorded_terms(basis: &Basis) -> Vec<usize> {
    let mut order: Vec<usize> = (0..basis.len()).collect();
    order.sort_by_key(|&i| (basis.indices[i].iter().sum::<usize>(), i));
    order.truncate(MAX_RECORDED_TERMS);
    order.sort_unstable();
    order
}

/// Memory the ride surrogate may take for the acceleration coefficients
/// of every term (bytes): 4 096 terms of 6 251 steps are 205 MB.
pub(crate) const SAMPLED_BUDGET_BYTES: usize = 256 << 20;

/// Basis positions whose acceleration coefficients the ride surrogate may
/// sample: every term while their histories fit `SAMPLED_BUDGET_BYTES`,
/// else the recorded ones.
pub(crate) fn sampled_terms(basis: &Basis, steps: usize) -> Vec<usize> {
    if basis.len().saturating_mul(steps).saturating_mul(8) <= SAMPLED_BUDGET_BYTES {
        (0..basis.len()).collect()
    } else {
        recorded_terms(basis)
    }
}

/// Terms sampled when the expansion has at most this many: every one.
pub(crate) const SAMPLE_EVERY_TERM_UP_TO: usize = 256;

/// Share of the window's variance the sampled terms hold at least when a
/// larger expansion is cut to its largest terms.
pub(crate) const SAMPLED_VARIANCE_SHARE: f64 = 0.999;

/// Positions in `terms` the surrogate samples, given their coefficients
/// `traces[step · terms.len() + k]`: all of them up to
/// `SAMPLE_EVERY_TERM_UP_TO`; beyond, the mean term and the terms of
/// largest energy in the window until they hold `SAMPLED_VARIANCE_SHARE`
/// of `variance` (Σ_n SD² over the window), in basis order.
pub(crate) fn select_terms(
    traces: &[f64],
    terms: &[usize],
    window: std::ops::RangeInclusive<usize>,
    variance: f64,
) -> Vec<usize> {
    let all: Vec<usize> = (0..terms.len()).collect();
    if terms.len() <= SAMPLE_EVERY_TERM_UP_TO || variance <= 0.0 {
        return all;
    }
    let k = terms.len();
    let energy = |j: usize| -> f64 { window.clone().map(|n| traces[n * k + j].powi(2)).sum() };
    let mut ranked: Vec<(usize, f64)> = all
        .iter()
        .filter(|&&j| terms[j] != 0)
        .map(|&j| (j, energy(j)))
        .collect();
    ranked.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let mut chosen: Vec<usize> = all.iter().copied().filter(|&j| terms[j] == 0).collect();
    let mut held = 0.0;
    for (j, e) in ranked {
        if held >= SAMPLED_VARIANCE_SHARE * variance {
            break;
        }
        held += e;
        chosen.push(j);
    }
    chosen.sort_unstable();
    chosen
}

/// Which basis terms are kept on the recording and which are of the
/// highest degree.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct TermMasks {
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

    /// Add one step of each of the three quantities `histories`,
    /// `coefficients[q][α]` quantity q's coefficient of term α.
    pub(crate) fn push_step(
        histories: [&mut CoefficientHistory; 3],
        masks: &TermMasks,
        recorded: &[usize],
        coefficients: [&[f64]; 3],
    ) {
        let sums = energy_sums(&masks.weights, masks.lanes, coefficients);
        let v = masks.variables;
        for ((h, c), acc) in histories.into_iter().zip(coefficients).zip(&sums) {
            h.mean.push(c[0]);
            h.sd.push(acc[0].sqrt());
            h.rest_energy.push(acc[1]);
            h.top_energy.push(acc[2]);
            h.first_energy
                .extend_from_slice(&acc[FIXED_SUMS..FIXED_SUMS + v]);
            h.total_energy
                .extend_from_slice(&acc[FIXED_SUMS + v..FIXED_SUMS + 2 * v]);
            h.recorded.extend(recorded.iter().map(|&a| c[a]));
        }
    }

    /// The kept coefficients of step n.
    pub fn at(&self, n: usize, kept: usize) -> &[f64] {
        &self.recorded[n * kept..(n + 1) * kept]
    }
}

/// Every energy sum of the three quantities at once: lane j of quantity
/// q is Σ_{α≥1} w_α,j · c_q,α² over α ascending, the order a scalar loop
/// takes (a weight of 1 adds c² exactly, 0 adds +0). The lane count is a
/// constant of each kernel, so the lanes are whole vectors, and the three
/// quantities' chains of additions overlap instead of running one after
/// another.
#[multiversion::multiversion(targets = "simd")]
fn energy_sums(weights: &[f64], lanes: usize, coefficients: [&[f64]; 3]) -> [[f64; MAX_LANES]; 3] {
    match lanes {
        8 => lane_sums::<8>(weights, coefficients),
        16 => lane_sums::<16>(weights, coefficients),
        24 => lane_sums::<24>(weights, coefficients),
        _ => lane_sums::<MAX_LANES>(weights, coefficients),
    }
}

#[inline(always)]
fn lane_sums<const L: usize>(weights: &[f64], coefficients: [&[f64]; 3]) -> [[f64; MAX_LANES]; 3] {
    let mut acc = [[0.0f64; L]; 3];
    let terms = weights.len() / L;
    let c = coefficients.map(|c| &c[..terms]);
    for (a, w) in weights.chunks_exact(L).enumerate().skip(1) {
        let w: &[f64; L] = w.try_into().expect("chunks of L");
        for (acc, c) in acc.iter_mut().zip(&c) {
            let c2 = c[a] * c[a];
            for (s, w) in acc.iter_mut().zip(w) {
                *s += w * c2;
            }
        }
    }
    acc.map(|lanes| {
        let mut all = [0.0; MAX_LANES];
        all[..L].copy_from_slice(&lanes);
        all
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stochastic::basis::Family;

    /// The lane sums equal, bit for bit, the sums a scalar loop over α
    /// ascending takes, on bases with 2, 3, 6 and 8 variables (7, 9, 15 and
    /// 19 sums: one, two, two and three lanes of eight) and coefficients
    /// spanning twelve orders of magnitude, some kept and some not.
    #[test]
    fn lane_sums_equal_the_scalar_sums_bit_for_bit() {
        for (dims, order, kind) in [
            (2, 3, BasisKind::Tensor),
            (3, 4, BasisKind::Total),
            (6, 2, BasisKind::Tensor),
            (8, 1, BasisKind::Tensor),
        ] {
            let basis = Basis::new(vec![Family::Hermite; dims], order, kind);
            let recorded: Vec<usize> = (0..basis.len()).step_by(3).collect();
            let masks = TermMasks::new(&basis, &recorded);
            // three quantities with different coefficients: each one's sums
            // are its own
            let coefficients: Vec<Vec<f64>> = (0..3)
                .map(|q| {
                    (0..basis.len())
                        .map(|a| {
                            ((a * 7919 + q * 311) % 1013) as f64 / 1013.0
                                * 10f64.powi(-(((a + q) % 13) as i32))
                        })
                        .collect()
                })
                .collect();
            let mut histories: [CoefficientHistory; 3] = Default::default();
            let [h0, h1, h2] = &mut histories;
            CoefficientHistory::push_step(
                [h0, h1, h2],
                &masks,
                &recorded,
                [&coefficients[0], &coefficients[1], &coefficients[2]],
            );
            for (history, c) in histories.iter().zip(&coefficients) {
                let (mut energy, mut rest, mut top) = (0.0f64, 0.0f64, 0.0f64);
                let mut first = vec![0.0f64; dims];
                let mut total = vec![0.0f64; dims];
                for (a, &ca) in c.iter().enumerate().skip(1) {
                    let c2 = ca * ca;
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
                assert_eq!(history.mean, vec![c[0]]);
                let kept: Vec<f64> = recorded.iter().map(|&a| c[a]).collect();
                assert_eq!(history.recorded, kept);
            }
        }
    }
}
