//! The rail noise of a process-mode run (docs/model.md §7): independent
//! N(0, σ²) values on the `rail.grid` grid, linearly interpolated between
//! grid points and added to the deterministic profile; the shoes' loads
//! under one draw of it.

use crate::model::rail::{grid_indices, noise_rng};
use crate::model::{GeneralizedLoad, Model};
use rand_distr::{Distribution, StandardNormal};

/// The rail-noise field of a process-mode run.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseGrid {
    pub grid: f64,
    /// Noise SD at a grid point (mm).
    pub sd_mm: f64,
    /// Index of the first grid point (its height is `first·grid`).
    pub first: i64,
    pub count: usize,
}

impl NoiseGrid {
    pub fn of(model: &Model) -> Self {
        let s = &model.scenario;
        let (lo, hi) = model.stations.reach(&model.motion, s.motion.duration);
        let range = grid_indices(s.rail.grid, lo, hi);
        Self {
            grid: s.rail.grid,
            sd_mm: s.rail.scale * s.rail.noise_sd_mm,
            first: *range.start(),
            count: (range.end() - range.start() + 1) as usize,
        }
    }

    /// Interval (index into the field) and weight λ of height y. The grid
    /// covers every height a shoe reaches (with a step of margin), so the
    /// clamp only guards against rounding at its ends. (Always inlined: the
    /// load kernel below needs it compiled with its SIMD level.)
    #[inline(always)]
    pub(crate) fn locate(&self, y: f64) -> (usize, f64) {
        let u = y / self.grid;
        let j = u.floor();
        // the clamp as an unsigned minimum, which the compiler can carry
        // into the bounds of `field[idx + 1]`
        let idx = ((j as i64 - self.first).max(0) as usize).min(self.count - 2);
        (idx, u - j)
    }

    /// One realization of the field (mm): stream `realization` of the rail seed.
    pub fn sample(&self, seed: u64, realization: u64) -> Vec<f64> {
        self.sample_from(&mut noise_rng(seed, realization))
    }

    /// One realization of the field (mm) drawn from `rng`.
    pub(crate) fn sample_from(&self, mut rng: &mut rand_chacha::ChaCha8Rng) -> Vec<f64> {
        (0..self.count)
            .map(|_| {
                let z: f64 = StandardNormal.sample(&mut rng);
                self.sd_mm * z
            })
            .collect()
    }

    /// Interpolated field value at y (mm).
    #[inline(always)]
    pub fn at(&self, field: &[f64], y: f64) -> f64 {
        let (j, l) = self.locate(y);
        interpolate(field, j, l)
    }

    /// The shoes' positions on the grid at every step of `model`'s run.
    pub fn positions(&self, model: &Model) -> GridPositions {
        let e = &model.excitation;
        let [(iu, wu), (il, wl)] =
            [&e.y_upper, &e.y_lower].map(|y| y.iter().map(|&y| self.locate(y)).unzip());
        GridPositions {
            interval: [iu, il],
            weight: [wu, wl],
            count: self.count,
        }
    }
}

/// The field between grid points `j` and `j + 1`, at weight `l` of the
/// second.
#[inline(always)]
fn interpolate(field: &[f64], j: usize, l: f64) -> f64 {
    (1.0 - l) * field[j] + l * field[j + 1]
}

/// Where each shoe is on the noise grid at each step of a run: the
/// interval and weight of `NoiseGrid::locate`. The same for every noise
/// realization, so a batch of loads locates the shoes once.
#[derive(Debug, Clone)]
pub struct GridPositions {
    /// Upper and lower shoe: interval index into the field, per step.
    interval: [Vec<usize>; 2],
    /// Upper and lower shoe: weight λ of the interval's upper point.
    weight: [Vec<f64>; 2],
    count: usize,
}

#[cfg(test)]
/// Generalized load of the deterministic profile plus one noise realization.
pub(crate) fn noisy_load(model: &Model, noise: &NoiseGrid, field: &[f64]) -> GeneralizedLoad {
    noisy_load_at(model, &noise.positions(model), field)
}

/// [`noisy_load`] with the shoes already located on the grid.
pub(crate) fn noisy_load_at(
    model: &Model,
    positions: &GridPositions,
    field: &[f64],
) -> GeneralizedLoad {
    let e = &model.excitation;
    let mut load = GeneralizedLoad::zeros(e.t.len());
    noisy_load_into(
        model,
        positions,
        field,
        [&e.d_upper_mm, &e.d_lower_mm],
        &mut load.force_x,
        &mut load.moment,
    );
    load
}

// Compiled per SIMD level: process mode builds 10⁴ such loads, and every
// step's square roots and divisions are independent of the others'. Vector
// division and square root are exact to the same bits as the scalar ones.
#[multiversion::multiversion(targets = "simd")]
fn noisy_load_into(
    model: &Model,
    positions: &GridPositions,
    field: &[f64],
    [d_upper_mm, d_lower_mm]: [&[f64]; 2],
    fx: &mut [f64],
    mt: &mut [f64],
) {
    // every index below in range, checked once: the loop has no branch in it
    let count = positions.count;
    assert!(count >= 2 && field.len() >= count);
    let steps = fx.len();
    let (mt, d_upper_mm, d_lower_mm) =
        (&mut mt[..steps], &d_upper_mm[..steps], &d_lower_mm[..steps]);
    let [iu, il] = positions.interval.each_ref().map(|v| &v[..steps]);
    let [wu, wl] = positions.weight.each_ref().map(|v| &v[..steps]);
    let field = &field[..count];
    // the index's unsigned minimum (a no-op: `locate` clamped it) carries
    // its bound to `field[j + 1]`
    let at = |j: usize, l: f64| interpolate(field, j.min(count - 2), l);
    for n in 0..steps {
        let du = d_upper_mm[n] + at(iu[n], wu[n]);
        let dl = d_lower_mm[n] + at(il[n], wl[n]);
        let [a, b] = model
            .stations
            .generalized(model.law.force(du * 1e-3), model.law.force(dl * 1e-3));
        fx[n] = a;
        mt[n] = b;
    }
}
