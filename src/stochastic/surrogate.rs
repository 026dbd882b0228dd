//! The expansion as a sampler of ride figures (docs/model.md §12): each
//! kept coefficient trace filtered once, a block of samples' traces one
//! matrix product per time chunk, scanned for their half-cycle figures; the
//! per-step band's traces from the same samples.

use super::band::StepRanks;
use super::basis::{Basis, RandomVariable};
use super::ride::{RideContext, RideFigures, SurrogateInfo};
use super::solve::PceResponse;
use crate::random::Purpose;
use crate::signal::HalfCycleScan;
use nalgebra::DMatrix;
use rayon::prelude::*;

/// Surrogate samples evaluated together: matrixmultiply packs a time chunk
/// of the coefficient traces on every product, so 64 samples a product pack
/// it a quarter as often as 16 did (the packing was over a quarter of the
/// products' time).
const BLOCK: usize = 64;
/// Width of the blocks the last, partial `BLOCK` is split into: the width
/// the figures were always evaluated in (see `blocks`).
const TAIL_BLOCK: usize = 16;
/// Time steps per matrix product (a 64-sample chunk is 256 KiB: it stays
/// in the core's L2 while it is scanned).
const TIME_CHUNK: usize = 512;

/// The expansion as a sampler: its kept coefficient traces, unweighted and
/// weighted, in the window; and all steps for the band.
pub struct Surrogate<'a> {
    basis: &'a Basis,
    variables: &'a [RandomVariable],
    /// Basis positions sampled, the mean term first.
    kept: Vec<usize>,
    /// K × steps: column n holds the kept coefficients of step n.
    coefficients: DMatrix<f64>,
    /// Window steps × K, column k the coefficient trace k.
    raw: DMatrix<f64>,
    weighted: DMatrix<f64>,
    pub info: SurrogateInfo,
}

impl<'a> Surrogate<'a> {
    pub fn new(
        ctx: &RideContext,
        basis: &'a Basis,
        variables: &'a [RandomVariable],
        pce: &'a PceResponse,
    ) -> Self {
        let (available, traces) = pce.sampled();
        let steps = pce.steps();
        let window = ctx.first..=ctx.last;
        let variance: f64 = window.clone().map(|n| pce.accel.sd[n].powi(2)).sum();
        let rows = super::recorded::select_terms(traces, available, window.clone(), variance);
        let kept: Vec<usize> = rows.iter().map(|&j| available[j]).collect();
        let coefficients = if rows.len() == available.len() {
            DMatrix::from_column_slice(available.len(), steps, traces)
        } else {
            // the chosen rows only: every term's history can be 10⁸ numbers
            let width = available.len();
            DMatrix::from_fn(rows.len(), steps, |i, n| traces[n * width + rows[i]])
        };
        let k = kept.len();
        let width = ctx.last - ctx.first + 1;
        let raw = coefficients.columns(ctx.first, width).transpose();
        let mut weighted = DMatrix::zeros(width, k);
        for j in 0..k {
            let trace: Vec<f64> = coefficients.row(j).iter().copied().collect();
            let filtered = ctx.filter.apply(&trace);
            weighted
                .column_mut(j)
                .copy_from_slice(&filtered[ctx.first..=ctx.last]);
        }
        let held: f64 = (0..k)
            .filter(|&j| kept[j] != 0)
            .map(|j| {
                window
                    .clone()
                    .map(|n| coefficients[(j, n)].powi(2))
                    .sum::<f64>()
            })
            .sum();
        Self {
            basis,
            variables,
            kept,
            coefficients,
            raw,
            weighted,
            info: SurrogateInfo {
                terms: k,
                variance_share: if variance > 0.0 {
                    (held / variance).min(1.0)
                } else {
                    1.0
                },
            },
        }
    }

    /// The kept basis functions at ξ.
    fn psi(&self, xi: &[f64]) -> Vec<f64> {
        self.basis.evaluate_terms(xi, &self.kept)
    }

    /// Standard variables of sample `i` of `purpose`.
    pub fn draw(&self, purpose: Purpose, seed: u64, i: usize) -> Vec<f64> {
        let mut rng = crate::random::stream(purpose, seed, i as u64);
        self.variables
            .iter()
            .map(|v| v.family.sample(&mut rng))
            .collect()
    }

    /// The ride distribution's standard variables of samples `range`
    /// (`ride.seed`'s own streams, one a sample).
    pub(crate) fn ride_points(&self, seed: u64, range: std::ops::Range<usize>) -> Vec<Vec<f64>> {
        range
            .map(|i| self.draw(Purpose::RideParameters, seed, i))
            .collect()
    }

    /// K × n matrix of ψ at the given points.
    fn psi_matrix(&self, points: &[Vec<f64>]) -> DMatrix<f64> {
        let mut m = DMatrix::zeros(self.kept.len(), points.len());
        for (j, xi) in points.iter().enumerate() {
            m.column_mut(j).copy_from_slice(&self.psi(xi));
        }
        m
    }

    /// Figures of the surrogate at each point, in order. Blocks of a fixed
    /// size make the result independent of the thread count; each block is
    /// produced a time chunk at a time so its traces stay in cache while
    /// they are scanned.
    pub fn figures(&self, points: &[Vec<f64>]) -> Vec<Option<RideFigures>> {
        blocks(points)
            .flat_map_iter(|block| {
                let [raw, weighted] = self.scan(&[&self.raw, &self.weighted], block);
                let mut values = Vec::new();
                raw.iter()
                    .zip(&weighted)
                    .map(|(u, w)| RideFigures::of_peaks(&w.peaks, &u.peaks, &mut values))
                    .collect::<Vec<_>>()
            })
            .collect()
    }

    /// The half-cycle scans of each signal (window × K coefficient
    /// matrices) at the block's points.
    fn scan<const S: usize>(
        &self,
        signals: &[&DMatrix<f64>; S],
        block: &[Vec<f64>],
    ) -> [Vec<HalfCycleScan>; S] {
        let psi = self.psi_matrix(block);
        let rows = self.raw.nrows();
        let mut scans: [Vec<HalfCycleScan>; S] =
            std::array::from_fn(|_| vec![HalfCycleScan::default(); block.len()]);
        let mut y = DMatrix::zeros(TIME_CHUNK.min(rows), block.len());
        for c0 in (0..rows).step_by(TIME_CHUNK) {
            let len = TIME_CHUNK.min(rows - c0);
            if y.nrows() != len {
                y = DMatrix::zeros(len, block.len());
            }
            for (signal, scans) in signals.iter().zip(scans.iter_mut()) {
                y.gemm(1.0, &signal.rows(c0, len), &psi, 0.0);
                for (j, scan) in scans.iter_mut().enumerate() {
                    scan.feed(y.column(j).as_slice());
                }
            }
        }
        scans
    }

    /// Per-step nearest-rank P5 and P95 of the surrogate at `points`.
    pub fn band(&self, points: &[Vec<f64>]) -> (Vec<f64>, Vec<f64>) {
        let psi = self.psi_matrix(points).transpose();
        let steps = self.coefficients.ncols();
        let chunks: Vec<(Vec<f64>, Vec<f64>)> = (0..steps)
            .into_par_iter()
            .step_by(256)
            .map(|c0| {
                let len = 256.min(steps - c0);
                let y = &psi * self.coefficients.columns(c0, len);
                let mut ranks = StepRanks::default();
                (0..len)
                    .map(|j| {
                        let [a, b] = ranks.next(y.column(j).as_slice());
                        (a, b)
                    })
                    .unzip()
            })
            .collect();
        let (mut p5, mut p95) = (Vec::with_capacity(steps), Vec::with_capacity(steps));
        for (lo, hi) in chunks {
            p5.extend(lo);
            p95.extend(hi);
        }
        (p5, p95)
    }
}

/// The points in blocks of `BLOCK`, then what is left in blocks of
/// `TAIL_BLOCK`. nalgebra's product rounds a sample's trace the same way in
/// any block wider than five samples (matrixmultiply's fused kernel) and
/// another way in a narrower one (its own loop, unfused). Splitting the
/// rest 16 wide, as every block was before, leaves the narrow tail where it
/// was, so every trace keeps its bits.
fn blocks(points: &[Vec<f64>]) -> impl IndexedParallelIterator<Item = &[Vec<f64>]> {
    let full = points.len() / BLOCK * BLOCK;
    points[..full]
        .par_chunks(BLOCK)
        .chain(points[full..].par_chunks(TAIL_BLOCK))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Values of mixed sign spanning six decades, so that a product's
    /// terms round differently fused and unfused.
    fn values(len: usize, seed: u64) -> Vec<f64> {
        let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        (0..len)
            .map(|i| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                let unit = (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0;
                unit * 10f64.powi((i % 7) as i32 - 3)
            })
            .collect()
    }

    #[test]
    fn a_wide_block_rounds_each_sample_as_a_sixteen_wide_one() {
        let (rows, k) = (TIME_CHUNK, 16);
        let signal = DMatrix::from_vec(rows, k, values(rows * k, 1));
        let psi = DMatrix::from_vec(k, BLOCK, values(k * BLOCK, 2));
        let wide = &signal * &psi;
        for c0 in (0..BLOCK).step_by(TAIL_BLOCK) {
            let narrow = &signal * psi.columns(c0, TAIL_BLOCK);
            let bits = |m: &[f64]| m.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            let part = wide
                .columns(c0, TAIL_BLOCK)
                .iter()
                .copied()
                .collect::<Vec<_>>();
            assert_eq!(bits(narrow.as_slice()), bits(&part), "samples {c0}..");
        }
        // The guard that makes the equality above mean something: where
        // matrixmultiply fuses its multiply-adds (AVX-512, or FMA with
        // AVX2), a block of five samples or fewer is rounded another way.
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx512f")
            || (std::is_x86_feature_detected!("fma") && std::is_x86_feature_detected!("avx2"))
        {
            let five = &signal * psi.columns(0, 5);
            assert_ne!(five, wide.columns(0, 5));
        }
    }

    /// The width every run's figures were evaluated in before wide blocks:
    /// the narrow blocks must stay where it left them.
    const FORMER_BLOCK: usize = 16;

    #[test]
    fn only_the_last_partial_block_is_split_as_sixteen_wide_blocks() {
        for n in [0, 3, 16, 19, 64, 100, 147, 1666, 10_000] {
            let points: Vec<Vec<f64>> = (0..n).map(|i| vec![i as f64]).collect();
            let got: Vec<&[Vec<f64>]> = blocks(&points).collect();
            let flat: Vec<f64> = got.iter().flat_map(|b| b.iter().map(|p| p[0])).collect();
            assert_eq!(flat, (0..n).map(|i| i as f64).collect::<Vec<_>>(), "n {n}");
            let narrow = |blocks: Vec<&[Vec<f64>]>| -> Vec<(f64, usize)> {
                blocks
                    .into_iter()
                    .filter(|b| b.len() <= 5)
                    .map(|b| (b[0][0], b.len()))
                    .collect()
            };
            assert_eq!(
                narrow(got.clone()),
                narrow(points.chunks(FORMER_BLOCK).collect())
            );
            assert!(
                got.iter()
                    .all(|b| b.len() == BLOCK || b.len() <= TAIL_BLOCK)
            );
        }
    }
}
