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
use super::noise::NoiseGrid;
use crate::model::car::CarParameters;
use crate::model::{GeneralizedLoad, Model, ModelError};
use crate::quadrature::Rule;
use rayon::prelude::*;
use std::collections::HashMap;

/// Gauss–Hermite nodes used for the 1-D chaos coefficients of the shoe force.
const FORCE_QUADRATURE_NODES: usize = 96;

/// The chaos of the generalized load: its mean and, per step, the load of
/// every feature active then.
#[derive(Debug, Clone)]
pub struct ChaosLoads {
    pub mean: GeneralizedLoad,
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

/// The chaos of both stations' forces in one pass over the steps
/// (docs/model.md §7): per station the 1-D chaos of F(d + σ_δ Z), split
/// over the two grid points the shoe sits between.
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
        mean: GeneralizedLoad::with_capacity(e.t.len()),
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
            let (g, second) = force_chaos(force, d, sigma, &rule, &psi);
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
            for (r, &gr) in g.iter().enumerate().skip(1) {
                for a in 0..=r {
                    let b = r - a;
                    let c = gr * binom(r, a).sqrt() * r1.powi(a as i32) * r2.powi(b as i32);
                    if c == 0.0 {
                        continue;
                    }
                    let key = match (a, b) {
                        (a, 0) => (j, a as u8, 0, false),
                        (0, b) => (j + 1, b as u8, 0, false),
                        (a, b) => (j, a as u8, b as u8, true),
                    };
                    let f = feature_at(&mut keys, &mut last, key, n);
                    add_load(&mut active, f, [dir[0] * c, dir[1] * c]);
                }
            }
        }
        out.mean.push(mean);
        out.steps.push(active);
    }
    out.last = last;
    out
}

/// The 1-D chaos coefficients g_r of F(d + σ Z) by Gauss–Hermite
/// quadrature (`psi[q]` the orthonormal polynomials at node q), and its
/// second moment E[F²]; without spread only the mean remains.
fn force_chaos(
    force: impl Fn(f64) -> f64,
    d: f64,
    sigma: f64,
    rule: &Rule,
    psi: &[Vec<f64>],
) -> (Vec<f64>, f64) {
    let mut g = vec![0.0; psi.first().map_or(1, Vec::len)];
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
    (g, second)
}

/// The feature of `key`, numbered in order of first use, its last step
/// with load moved to `n`.
fn feature_at(
    keys: &mut HashMap<FeatureKey, usize>,
    last: &mut Vec<usize>,
    key: FeatureKey,
    n: usize,
) -> usize {
    let next = keys.len();
    let f = *keys.entry(key).or_insert(next);
    if f == last.len() {
        last.push(n);
    }
    last[f] = n;
    f
}

/// Feature f's load at this step, added to what the other station gave it.
fn add_load(active: &mut Vec<(usize, [f64; 2])>, f: usize, load: [f64; 2]) {
    match active.iter_mut().find(|(g, _)| *g == f) {
        Some((_, l)) => {
            l[0] += load[0];
            l[1] += load[1];
        }
        None => active.push((f, load)),
    }
}

/// Var_noise(a(t) | car) for one car, by feature tracking (see module docs,
/// docs/model.md §7): each live feature's state integrated, retired
/// features folded into the covariance P, which the step map carries on.
pub(crate) fn conditional_variance(
    car: &CarParameters,
    loads: &ChaosLoads,
    model: &Model,
) -> Result<Vec<f64>, ModelError> {
    let h_obs = model.observation_height();
    let mut it = car.integrator(model.scenario.solver.dt, model.scheme)?;
    let (t, l0, l1) = it.transition();
    let map = ColumnMap {
        rows: std::array::from_fn(|i| std::array::from_fn(|j| t[(i, j)])),
        t: std::array::from_fn(|k| std::array::from_fn(|i| t[(i, k)])),
        l0: std::array::from_fn(|k| std::array::from_fn(|i| l0[(i, k)])),
        l1: std::array::from_fn(|k| std::array::from_fn(|i| l1[(i, k)])),
    };
    let c = [0.0, 0.0, 0.0, 0.0, 1.0, -h_obs];
    Ok(track_features(&map, &c, loads, [car.m, car.j]))
}

/// [`conditional_variance`]'s feature tracking under the step map
/// `(T, L0, L1)` and the output row `c`, compiled per SIMD level (the
/// features' updates are most of process mode's time; the same operations
/// in the same order at every level, so the same bits).
#[multiversion::multiversion(targets = "simd")]
fn track_features(
    columns: &ColumnMap,
    c: &[f64; 6],
    loads: &ChaosLoads,
    [mass, inertia]: [f64; 2],
) -> Vec<f64> {
    // plain loops, not iterator sums: at a SIMD level the adapters are not
    // inlined and each sum became a call (a sum starts at −0.0, as `Sum`)
    let dot = |z: &[f64; 6]| {
        let mut s = -0.0;
        for k in 0..6 {
            s += c[k] * z[k];
        }
        s
    };
    let live_sum = |live: &[(usize, [f64; 6])]| {
        let mut s = -0.0;
        for (_, z) in live {
            s += dot(z).powi(2);
        }
        s
    };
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
        live.push((f, [0.0, 0.0, 0.0, 0.0, q[0] / mass, q[1] / inertia]));
    }
    var.push(live_sum(&live));
    for n in 0..steps - 1 {
        for &(f, q) in &loads.steps[n + 1] {
            load_next[f] = q;
            if slot[f] == usize::MAX {
                slot[f] = live.len();
                live.push((f, [0.0; 6]));
            }
        }
        for (f, z) in live.iter_mut() {
            *z = columns.step(z, load_now[*f], load_next[*f]);
        }
        p = congruence(&columns.rows, &p);
        for &(f, _) in &loads.steps[n] {
            load_now[f] = [0.0; 2];
        }
        std::mem::swap(&mut load_now, &mut load_next);
        // Retire features with no load to come: their last load (at step
        // `last`) still enters the step last → last + 1 through L0.
        retire(&mut live, &mut slot, &mut p, |f| loads.last[f] <= n);
        let mut retired = -0.0;
        for i in 0..6 {
            let mut row = -0.0;
            for j in 0..6 {
                row += c[i] * p[i][j] * c[j];
            }
            retired += row;
        }
        var.push(retired + live_sum(&live));
    }
    var
}

/// The step map by columns: `Tᵀ`, `L0ᵀ`, `L1ᵀ`, so a state's six rows are
/// updated side by side in vector lanes (and T by rows, for P's congruence).
struct ColumnMap {
    rows: [[f64; 6]; 6],
    t: [[f64; 6]; 6],
    l0: [[f64; 6]; 2],
    l1: [[f64; 6]; 2],
}

impl ColumnMap {
    /// One step of a feature's state: z ← T z + L0 q_n + L1 q_{n+1}, each
    /// row's sum in the order L0, L1, then T's columns one by one.
    #[inline(always)]
    fn step(&self, z: &[f64; 6], qa: [f64; 2], qb: [f64; 2]) -> [f64; 6] {
        let mut next = [0.0; 6];
        for (i, s) in next.iter_mut().enumerate() {
            *s = self.l0[0][i] * qa[0]
                + self.l0[1][i] * qa[1]
                + self.l1[0][i] * qb[0]
                + self.l1[1][i] * qb[1];
        }
        for (column, &zk) in self.t.iter().zip(z) {
            for (s, &t) in next.iter_mut().zip(column) {
                *s += t * zk;
            }
        }
        next
    }
}

/// T P Tᵀ.
#[inline(always)]
fn congruence(tm: &[[f64; 6]; 6], p: &[[f64; 6]; 6]) -> [[f64; 6]; 6] {
    // each sum from −0.0, as `Sum` starts
    let mut tp = [[-0.0; 6]; 6];
    for i in 0..6 {
        for j in 0..6 {
            for k in 0..6 {
                tp[i][j] += tm[i][k] * p[k][j];
            }
        }
    }
    let mut out = [[-0.0; 6]; 6];
    for i in 0..6 {
        for j in 0..6 {
            for k in 0..6 {
                out[i][j] += tp[i][k] * tm[j][k];
            }
        }
    }
    out
}

/// Fold the live features that are `done` into P (z zᵀ each) and drop
/// them, keeping `slot` (feature → place in `live`) right.
fn retire(
    live: &mut Vec<(usize, [f64; 6])>,
    slot: &mut [usize],
    p: &mut [[f64; 6]; 6],
    done: impl Fn(usize) -> bool,
) {
    let mut k = 0;
    while k < live.len() {
        let (f, z) = live[k];
        if done(f) {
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
    use crate::stochastic::noise::noisy_load;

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
            let load = noisy_load(&m, &grid, &field);
            let (fx, mt) = (&load.force_x, &load.moment);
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
            let mut feature = GeneralizedLoad::zeros(steps);
            for (n, active) in loads.steps.iter().enumerate() {
                for &(g, q) in active {
                    if g == f {
                        [feature.force_x[n], feature.moment[n]] = q;
                    }
                }
            }
            let a = observation_accel(&m.car, &feature, h, m.scheme, m.scenario.solver.dt).unwrap();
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
        for (n, fx) in loads.mean.force_x.iter().enumerate() {
            assert!((fx - m.excitation.load.force_x[n]).abs() < 1e-9 * (1.0 + fx.abs()));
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
