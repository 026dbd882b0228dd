//! The response SD under the random rail excitation (docs/model.md §7, process mode).
//!
//! The rail noise is a Gaussian field: independent N(0, σ²) values n_j on the
//! `rail.grid` grid, linearly interpolated and added to the deterministic
//! profile. A shoe between grid points j and j+1 feels
//! `F(d(y) + (1−λ) n_j + λ n_{j+1})`, a nonlinear function of two Gaussians
//! — with F′(0) = 0, so a Taylor linearisation would miss the noise between
//! joints. Instead the force is expanded exactly (to a chosen degree D) in
//! the orthonormal Hermite chaos of the grid variables: since it depends on
//! one combination δ = σ_δ(ρ₁ζ_j + ρ₂ζ_{j+1}), its 1-D Hermite coefficients
//! g_r (by Gauss–Hermite quadrature) give every 2-D coefficient through
//! `He_r(ρ₁ζ₁+ρ₂ζ₂) = Σ C(r,a) ρ₁^a ρ₂^b He_a(ζ₁) He_b(ζ₂)`.
//!
//! Each chaos term ("feature") is an uncorrelated unit-variance input with a
//! short, known load history (both stations read the same rail, the lower
//! one (l1+l2)/v later). For a car with fixed parameters the response is
//! linear in the load, so Var(a(t)) = Σ_f r_f(t)², r_f the response to
//! feature f alone. Features are integrated while they still have load to
//! come and then folded into one 6×6 covariance that evolves as T P Tᵀ: the
//! cost per step is set by the ~200 features between the two stations, not
//! by the length of the run. `E_ξ[Var_noise(a | ξ)]` is then a Gauss rule over
//! the random parameters.

use super::basis::RandomVariable;
use crate::model::car::CarParameters;
use crate::model::rail::{grid_indices, noise_rng};
use crate::model::{Model, ModelError};
use crate::quadrature::Rule;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use std::collections::HashMap;

/// Gauss–Hermite nodes used for the 1-D chaos coefficients of the shoe force.
const FORCE_QUADRATURE_NODES: usize = 96;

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
    pub fn locate(&self, y: f64) -> (usize, f64) {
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
    pub fn sample_from(&self, mut rng: &mut rand_chacha::ChaCha8Rng) -> Vec<f64> {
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
/// interval and weight of [`NoiseGrid::locate`]. The same for every noise
/// realization, so a batch of loads locates the shoes once.
#[derive(Debug, Clone)]
pub struct GridPositions {
    /// Upper and lower shoe: interval index into the field, per step.
    interval: [Vec<usize>; 2],
    /// Upper and lower shoe: weight λ of the interval's upper point.
    weight: [Vec<f64>; 2],
    count: usize,
}

/// Generalized load of the deterministic profile plus one noise realization.
pub fn noisy_load(model: &Model, noise: &NoiseGrid, field: &[f64]) -> (Vec<f64>, Vec<f64>) {
    noisy_load_at(model, &noise.positions(model), field)
}

/// [`noisy_load`] with the shoes already located on the grid.
pub fn noisy_load_at(
    model: &Model,
    positions: &GridPositions,
    field: &[f64],
) -> (Vec<f64>, Vec<f64>) {
    let e = &model.excitation;
    let steps = e.t.len();
    let mut fx = vec![0.0; steps];
    let mut mt = vec![0.0; steps];
    noisy_load_into(
        model,
        positions,
        field,
        [&e.d_upper_mm, &e.d_lower_mm],
        &mut fx,
        &mut mt,
    );
    (fx, mt)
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

/// The chaos of the generalized load: its mean and, per step, the load of
/// every feature active then.
#[derive(Debug, Clone)]
pub struct ChaosLoads {
    pub mean_force_x: Vec<f64>,
    pub mean_moment: Vec<f64>,
    /// `steps[n]`: (feature, generalized load) for features active at step n.
    pub steps: Vec<Vec<(usize, [f64; 2])>>,
    /// Last step at which each feature has load.
    pub last: Vec<usize>,
    /// Variance of the generalized force x-component captured by the chaos
    /// and the exact one, summed over steps (a truncation check).
    pub captured_variance: f64,
    pub total_variance: f64,
}

/// Feature key: a pure term (grid point, degree, 0) or a mixed term
/// (interval start, a, b) with a, b ≥ 1.
type FeatureKey = (usize, u8, u8, bool);

/// Length: the chaos of both stations' forces in one pass over the steps, kept whole so it reads as docs/model.md §7 derives it.
pub fn chaos_loads(model: &Model, noise: &NoiseGrid, degree: usize) -> ChaosLoads {
    let rule = crate::stochastic::basis::Family::Hermite.gauss(FORCE_QUADRATURE_NODES);
    let psi: Vec<Vec<f64>> = rule
        .nodes
        .iter()
        .map(|&x| crate::stochastic::basis::Family::Hermite.orthonormal(degree, x))
        .collect();
    let binom =
        |r: usize, a: usize| -> f64 { (1..=a).map(|i| (r + 1 - i) as f64 / i as f64).product() };
    let e = &model.excitation;
    let mut keys: HashMap<FeatureKey, usize> = HashMap::new();
    let mut last: Vec<usize> = Vec::new();
    let mut out = ChaosLoads {
        mean_force_x: Vec::with_capacity(e.t.len()),
        mean_moment: Vec::with_capacity(e.t.len()),
        steps: Vec::with_capacity(e.t.len()),
        last: Vec::new(),
        captured_variance: 0.0,
        total_variance: 0.0,
    };
    let [upper, lower] = model.stations.directions();
    for n in 0..e.t.len() {
        let mut active: Vec<(usize, [f64; 2])> = Vec::new();
        let mut mean = [0.0; 2];
        for (y, d, dir) in [
            (e.y_upper[n], e.d_upper_mm[n], upper),
            (e.y_lower[n], e.d_lower_mm[n], lower),
        ] {
            let (j, lam) = noise.locate(y);
            let spread = ((1.0 - lam).powi(2) + lam * lam).sqrt();
            let sigma = noise.sd_mm * spread;
            let force = |dev_mm: f64| model.law.force(dev_mm * 1e-3);
            // 1-D chaos coefficients g_r of F(d + σ_δ Z).
            let mut g = vec![0.0; degree + 1];
            let mut second = 0.0;
            for (q, (&x, &w)) in rule.nodes.iter().zip(&rule.weights).enumerate() {
                let f = force(d + sigma * x);
                second += w * f * f;
                for (r, gr) in g.iter_mut().enumerate() {
                    *gr += w * f * psi[q][r];
                }
            }
            if sigma == 0.0 {
                g.iter_mut().skip(1).for_each(|v| *v = 0.0);
            }
            mean[0] += dir[0] * g[0];
            mean[1] += dir[1] * g[0];
            let var_exact = (second - g[0] * g[0]).max(0.0);
            let var_kept: f64 = g[1..].iter().map(|v| v * v).sum();
            out.total_variance += dir[0] * dir[0] * var_exact;
            out.captured_variance += dir[0] * dir[0] * var_kept;
            let (r1, r2) = if spread > 0.0 {
                ((1.0 - lam) / spread, lam / spread)
            } else {
                (1.0, 0.0)
            };
            for r in 1..=degree {
                for a in 0..=r {
                    let b = r - a;
                    let c = g[r] * binom(r, a).sqrt() * r1.powi(a as i32) * r2.powi(b as i32);
                    if c == 0.0 {
                        continue;
                    }
                    let key = match (a, b) {
                        (a, 0) => (j, a as u8, 0, false),
                        (0, b) => (j + 1, b as u8, 0, false),
                        (a, b) => (j, a as u8, b as u8, true),
                    };
                    let next = keys.len();
                    let f = *keys.entry(key).or_insert(next);
                    if f == last.len() {
                        last.push(n);
                    }
                    last[f] = n;
                    let load = [dir[0] * c, dir[1] * c];
                    match active.iter_mut().find(|(g, _)| *g == f) {
                        Some((_, l)) => {
                            l[0] += load[0];
                            l[1] += load[1];
                        }
                        None => active.push((f, load)),
                    }
                }
            }
        }
        out.mean_force_x.push(mean[0]);
        out.mean_moment.push(mean[1]);
        out.steps.push(active);
    }
    out.last = last;
    out
}

/// Var_noise(a(t) | car) for one car, by feature tracking (see module docs).
/// Length: the feature integration and the folded covariance in one loop over steps, as docs/model.md §7 derives them.
pub fn conditional_variance(
    car: &CarParameters,
    loads: &ChaosLoads,
    model: &Model,
) -> Result<Vec<f64>, ModelError> {
    let h_obs = model.observation_height();
    let mut it = car.integrator(model.scenario.solver.dt, model.scheme)?;
    let (t, l0, l1) = it.transition();
    let tm: [[f64; 6]; 6] = std::array::from_fn(|i| std::array::from_fn(|j| t[(i, j)]));
    let l0m: [[f64; 2]; 6] = std::array::from_fn(|i| [l0[(i, 0)], l0[(i, 1)]]);
    let l1m: [[f64; 2]; 6] = std::array::from_fn(|i| [l1[(i, 0)], l1[(i, 1)]]);
    let c = [0.0, 0.0, 0.0, 0.0, 1.0, -h_obs];
    let dot = |z: &[f64; 6]| c.iter().zip(z).map(|(a, b)| a * b).sum::<f64>();
    let features = loads.last.len();
    let mut load_now = vec![[0.0; 2]; features];
    let mut load_next = vec![[0.0; 2]; features];
    let mut slot = vec![usize::MAX; features];
    let mut live: Vec<(usize, [f64; 6])> = Vec::new();
    let mut p = [[0.0f64; 6]; 6];
    let steps = loads.steps.len();
    let mut var = Vec::with_capacity(steps);
    // Step 0: at rest, acceleration M⁻¹ r_0.
    for &(f, q) in &loads.steps[0] {
        load_now[f] = q;
        slot[f] = live.len();
        live.push((f, [0.0, 0.0, 0.0, 0.0, q[0] / car.m, q[1] / car.j]));
    }
    var.push(live.iter().map(|(_, z)| dot(z).powi(2)).sum());
    for n in 0..steps - 1 {
        for &(f, q) in &loads.steps[n + 1] {
            load_next[f] = q;
            if slot[f] == usize::MAX {
                slot[f] = live.len();
                live.push((f, [0.0; 6]));
            }
        }
        for (f, z) in live.iter_mut() {
            let (qa, qb) = (load_now[*f], load_next[*f]);
            let mut next = [0.0; 6];
            for i in 0..6 {
                let mut s =
                    l0m[i][0] * qa[0] + l0m[i][1] * qa[1] + l1m[i][0] * qb[0] + l1m[i][1] * qb[1];
                for k in 0..6 {
                    s += tm[i][k] * z[k];
                }
                next[i] = s;
            }
            *z = next;
        }
        // P ← T P Tᵀ
        let mut tp = [[0.0; 6]; 6];
        for i in 0..6 {
            for j in 0..6 {
                tp[i][j] = (0..6).map(|k| tm[i][k] * p[k][j]).sum();
            }
        }
        for i in 0..6 {
            for j in 0..6 {
                p[i][j] = (0..6).map(|k| tp[i][k] * tm[j][k]).sum();
            }
        }
        for &(f, _) in &loads.steps[n] {
            load_now[f] = [0.0; 2];
        }
        std::mem::swap(&mut load_now, &mut load_next);
        // Retire features with no load to come: their last load (at step
        // `last`) still enters the step last → last + 1 through L0.
        let mut k = 0;
        while k < live.len() {
            let (f, z) = live[k];
            if loads.last[f] <= n {
                for i in 0..6 {
                    for j in 0..6 {
                        p[i][j] += z[i] * z[j];
                    }
                }
                slot[f] = usize::MAX;
                live.swap_remove(k);
                if k < live.len() {
                    slot[live[k].0] = k;
                }
            } else {
                k += 1;
            }
        }
        let retired: f64 = (0..6)
            .map(|i| (0..6).map(|j| c[i] * p[i][j] * c[j]).sum::<f64>())
            .sum();
        var.push(retired + live.iter().map(|(_, z)| dot(z).powi(2)).sum::<f64>());
    }
    Ok(var)
}

/// Tensor Gauss rule over the random variables, `points` per variable.
pub fn parameter_rule(vars: &[RandomVariable], points: usize) -> Vec<(Vec<f64>, f64)> {
    let rules: Vec<Rule> = vars.iter().map(|v| v.family.gauss(points)).collect();
    let mut out = vec![(Vec::new(), 1.0)];
    for rule in &rules {
        out = out
            .into_iter()
            .flat_map(|(xi, w)| {
                rule.nodes.iter().zip(&rule.weights).map(move |(&x, &wx)| {
                    let mut xi = xi.clone();
                    xi.push(x);
                    (xi, w * wx)
                })
            })
            .collect();
    }
    out
}

/// Points per variable of the parameter rule: enough for the smooth
/// dependence of the conditional variance on ξ, fewer as R grows.
pub fn points_per_variable(variables: usize, order: usize) -> usize {
    match variables {
        0 => 1,
        1 | 2 => (order + 1).clamp(2, 5),
        3 => 3,
        _ => 2,
    }
}

/// `E_ξ[Var_noise(a | ξ)]` at every step.
pub fn excitation_variance(
    model: &Model,
    vars: &[RandomVariable],
    loads: &ChaosLoads,
    order: usize,
) -> Result<Vec<f64>, ModelError> {
    let rule = parameter_rule(vars, points_per_variable(vars.len(), order));
    let means = model.scenario.parameter_means();
    let parts: Vec<Vec<f64>> = rule
        .par_iter()
        .map(|(xi, w)| {
            let mut p = means;
            for (v, &x) in vars.iter().zip(xi) {
                p[v.parameter.index()] = v.value(x);
            }
            let var = conditional_variance(&CarParameters::from_values(&p), loads, model)?;
            Ok(var.into_iter().map(|v| w * v).collect())
        })
        .collect::<Result<_, ModelError>>()?;
    let mut total = vec![0.0; loads.steps.len()];
    for part in parts {
        for (t, v) in total.iter_mut().zip(part) {
            *t += v;
        }
    }
    Ok(total)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Scenario;
    use crate::model::observation_accel;

    fn model(overrides: &[&str]) -> Model {
        let s = Scenario::default().with_overrides(overrides).unwrap();
        s.validate().unwrap();
        Model::build(&s.validate().unwrap(), None).unwrap()
    }

    /// The load kernel (vectorised per SIMD level) gives, bit for bit, the
    /// load of each step evaluated one at a time in plain code, and the
    /// field interpolates to its own values at the grid points.
    #[test]
    fn noisy_load_equals_the_load_step_by_step() {
        for law in ["nonlinear", "linear"] {
            let m = model(&[&format!("shoe.model={law}")]);
            let grid = NoiseGrid::of(&m);
            let field = grid.sample(7, 3);
            let (fx, mt) = noisy_load(&m, &grid, &field);
            let e = &m.excitation;
            assert_eq!((fx.len(), mt.len()), (e.t.len(), e.t.len()));
            for n in 0..e.t.len() {
                let du = e.d_upper_mm[n] + grid.at(&field, e.y_upper[n]);
                let dl = e.d_lower_mm[n] + grid.at(&field, e.y_lower[n]);
                let [a, b] = m
                    .stations
                    .generalized(m.law.force(du * 1e-3), m.law.force(dl * 1e-3));
                assert_eq!(
                    (fx[n].to_bits(), mt[n].to_bits()),
                    (a.to_bits(), b.to_bits())
                );
            }
            for k in 1..grid.count - 1 {
                let y = (grid.first + k as i64) as f64 * grid.grid;
                assert!((grid.at(&field, y) - field[k]).abs() <= 1e-12 * field[k].abs().max(1.0));
            }
        }
    }

    /// Feature tracking with folding into one covariance equals the sum of
    /// the squared responses to every feature integrated on its own.
    #[test]
    fn feature_tracking_equals_brute_force_superposition() {
        let m = model(&["stats.mode=process", "motion.duration=0.8"]);
        let noise = NoiseGrid::of(&m);
        let loads = chaos_loads(&m, &noise, 2);
        let steps = loads.steps.len();
        let h = m.observation_height();
        let tracked = conditional_variance(&m.car, &loads, &m).unwrap();
        let mut brute = vec![0.0; steps];
        for f in 0..loads.last.len() {
            let (mut fx, mut mt) = (vec![0.0; steps], vec![0.0; steps]);
            for (n, active) in loads.steps.iter().enumerate() {
                for &(g, q) in active {
                    if g == f {
                        fx[n] = q[0];
                        mt[n] = q[1];
                    }
                }
            }
            let a = observation_accel(&m.car, &fx, &mt, h, m.scheme, m.scenario.solver.dt).unwrap();
            for (b, x) in brute.iter_mut().zip(a) {
                *b += x * x;
            }
        }
        let peak = brute.iter().cloned().fold(0.0, f64::max);
        assert!(peak > 0.0);
        for (n, (t, b)) in tracked.iter().zip(&brute).enumerate() {
            assert!((t - b).abs() <= 1e-9 * peak, "step {n}: {t} vs {b}");
        }
    }

    /// The chaos keeps the force variance: per step, Σ c² over the features
    /// equals the 1-D coefficients' Σ g_r² (ρ₁² + ρ₂² = 1), and for a linear
    /// shoe law degree 1 is exact (all the variance is linear in the noise).
    #[test]
    fn chaos_of_a_linear_law_is_exact_at_degree_one() {
        let m = model(&[
            "stats.mode=process",
            "shoe.model=linear",
            "motion.duration=0.5",
        ]);
        let noise = NoiseGrid::of(&m);
        let loads = chaos_loads(&m, &noise, 1);
        assert!((loads.captured_variance / loads.total_variance - 1.0).abs() < 1e-10);
        // and the mean load is the load of the deterministic profile
        for (n, fx) in loads.mean_force_x.iter().enumerate() {
            assert!((fx - m.excitation.force_x[n]).abs() < 1e-9 * (1.0 + fx.abs()));
        }
        let nonlinear = chaos_loads(
            &model(&["stats.mode=process", "motion.duration=0.5"]),
            &noise,
            1,
        );
        let kept = nonlinear.captured_variance / nonlinear.total_variance;
        // F ≈ A z|z| between joints: the linear term keeps 8/(3π) ≈ 85 % there
        assert!(kept > 0.8 && kept < 0.99, "{kept}");
    }
}
