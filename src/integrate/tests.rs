//! Integrators against closed forms.

use super::*;
use nalgebra::{Matrix1, Vector1};

const WILSON: Scheme = Scheme::Wilson { theta: 1.4 };

fn sdof(omega: f64, zeta: f64, dt: f64, scheme: Scheme) -> Integrator<nalgebra::U1> {
    Integrator::new(
        Matrix1::new(1.0),
        Matrix1::new(2.0 * zeta * omega),
        Matrix1::new(omega * omega),
        dt,
        scheme,
    )
    .unwrap()
}

/// Largest |u_num − u_exact| over [0, t_end] for a load f(t).
#[allow(clippy::too_many_arguments)] // a closed-form test case spelled out
fn max_error(
    scheme: Scheme,
    omega: f64,
    zeta: f64,
    dt: f64,
    t_end: f64,
    u0: f64,
    f: impl Fn(f64) -> f64,
    exact: impl Fn(f64) -> f64,
) -> f64 {
    let mut it = sdof(omega, zeta, dt, scheme);
    let mut s = it.initial_state(Vector1::new(u0), Vector1::new(0.0), &Vector1::new(f(0.0)));
    let steps = (t_end / dt).round() as usize;
    let mut err: f64 = 0.0;
    for n in 0..steps {
        let (t0, t1) = (n as f64 * dt, (n + 1) as f64 * dt);
        it.step(&mut s, &Vector1::new(f(t0)), &Vector1::new(f(t1)));
        err = err.max((s.u[0] - exact(t1)).abs());
    }
    err
}

fn free_damped(omega: f64, zeta: f64) -> impl Fn(f64) -> f64 {
    let wd = omega * (1.0 - zeta * zeta).sqrt();
    move |t| (-zeta * omega * t).exp() * ((wd * t).cos() + zeta * omega / wd * (wd * t).sin())
}

/// Exact response from rest to F0 sin(Ωt) (particular + homogeneous).
fn forced(omega: f64, zeta: f64, big_omega: f64) -> (f64, f64, impl Fn(f64) -> f64) {
    let k = omega * omega;
    let c = 2.0 * zeta * omega;
    let amp = 1.0 / ((k - big_omega.powi(2)).powi(2) + (c * big_omega).powi(2)).sqrt();
    let phase = (c * big_omega).atan2(k - big_omega.powi(2));
    let wd = omega * (1.0 - zeta * zeta).sqrt();
    let a = amp * phase.sin();
    let b = (zeta * omega * a - amp * big_omega * phase.cos()) / wd;
    let exact = move |t: f64| {
        amp * (big_omega * t - phase).sin()
            + (-zeta * omega * t).exp() * (a * (wd * t).cos() + b * (wd * t).sin())
    };
    (amp, phase, exact)
}

#[test]
fn free_damped_vibration_converges_at_second_order() {
    let (omega, zeta) = (2.0 * std::f64::consts::PI, 0.05);
    for scheme in [WILSON, Scheme::NEWMARK_AVERAGE] {
        let errs: Vec<f64> = [0.01, 0.005, 0.0025]
            .iter()
            .map(|&dt| {
                max_error(
                    scheme,
                    omega,
                    zeta,
                    dt,
                    5.0,
                    1.0,
                    |_| 0.0,
                    free_damped(omega, zeta),
                )
            })
            .collect();
        for w in errs.windows(2) {
            let ratio = w[0] / w[1];
            // Second order: halving dt divides the error by 4 (3.6–4.4 allowed
            // for the pre-asymptotic regime).
            assert!((3.6..4.4).contains(&ratio), "{scheme:?}: {errs:?}");
        }
        assert!(errs[2] < 2e-3, "{scheme:?}: {errs:?}");
    }
}

#[test]
fn harmonic_forcing_converges_and_matches_steady_amplitude_and_phase() {
    let (omega, zeta, big) = (
        2.0 * std::f64::consts::PI,
        0.1,
        1.3 * 2.0 * std::f64::consts::PI,
    );
    let (amp, phase, exact) = forced(omega, zeta, big);
    for scheme in [WILSON, Scheme::NEWMARK_AVERAGE] {
        let errs: Vec<f64> = [0.01, 0.005, 0.0025]
            .iter()
            .map(|&dt| {
                max_error(
                    scheme,
                    omega,
                    zeta,
                    dt,
                    8.0,
                    0.0,
                    |t| (big * t).sin(),
                    &exact,
                )
            })
            .collect();
        for w in errs.windows(2) {
            let ratio = w[0] / w[1];
            assert!((3.5..4.5).contains(&ratio), "{scheme:?}: {errs:?}");
        }
        // Steady state: least-squares fit of s sin Ωt + c cos Ωt over the last
        // 10 s of a 40 s run (transient e^{-ζωt} < 1e-10 by then).
        let dt = 1e-3;
        let mut it = sdof(omega, zeta, dt, scheme);
        let mut s = it.rest(&Vector1::new(0.0));
        let (mut ss, mut sc, mut cc, mut ys, mut yc) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for n in 0..40_000 {
            let (t0, t1) = (n as f64 * dt, (n + 1) as f64 * dt);
            it.step(
                &mut s,
                &Vector1::new((big * t0).sin()),
                &Vector1::new((big * t1).sin()),
            );
            if t1 > 30.0 {
                let (sn, cs) = ((big * t1).sin(), (big * t1).cos());
                ss += sn * sn;
                sc += sn * cs;
                cc += cs * cs;
                ys += s.u[0] * sn;
                yc += s.u[0] * cs;
            }
        }
        let det = ss * cc - sc * sc;
        let p = (ys * cc - yc * sc) / det; // coefficient of sin
        let q = (yc * ss - ys * sc) / det; // coefficient of cos
        let num_amp = (p * p + q * q).sqrt();
        let num_phase = (-q).atan2(p);
        // dt·Ω = 0.008: the schemes' amplitude/phase error is O((Ωdt)²) ≈ 1e-4.
        assert!(
            (num_amp / amp - 1.0).abs() < 5e-4,
            "{scheme:?} amp {num_amp} vs {amp}"
        );
        assert!(
            (num_phase - phase).abs() < 5e-4,
            "{scheme:?} phase {num_phase} vs {phase}"
        );
    }
}

/// Spectral radius of a 3×3 amplification matrix.
fn spectral_radius(t: &nalgebra::DMatrix<f64>) -> f64 {
    t.complex_eigenvalues()
        .iter()
        .map(|l| l.norm())
        .fold(0.0, f64::max)
}

#[test]
fn wilson_stays_bounded_at_ten_periods_per_step() {
    let omega = 2.0 * std::f64::consts::PI; // T = 1 s
    let mut it = sdof(omega, 0.0, 10.0, WILSON);
    // Unconditional stability: spectral radius below 1 at dt/T = 10, close
    // to the high-frequency limit 0.778 of θ = 1.4 (docs/model.md §6).
    let (t, _, _) = it.transition();
    let rho = spectral_radius(&t);
    assert!(rho < 0.8 && rho > 0.75, "spectral radius {rho}");
    let zero = Vector1::new(0.0);
    let mut s = it.initial_state(Vector1::new(1.0), zero, &zero);
    // Wilson-θ overshoots on the first steps at large dt/T (Hilber & Hughes
    // 1978), then decays geometrically: bounded, never growing.
    let mut history = Vec::new();
    for _ in 0..1000 {
        it.step(&mut s, &zero, &zero);
        history.push(s.u[0].abs());
    }
    let early = history[..10].iter().cloned().fold(0.0, f64::max);
    assert!(history[10..].iter().all(|&u| u <= early));
    assert!(history[999] < 1e-50 * early.max(1.0), "{}", history[999]);
    // and the same scheme is unstable below its threshold θ < 1.366
    let mut unstable = sdof(omega, 0.0, 10.0, Scheme::Wilson { theta: 1.2 });
    let (t, _, _) = unstable.transition();
    assert!(spectral_radius(&t) > 1.0);
}

#[test]
fn newmark_average_acceleration_conserves_energy() {
    let omega = 3.0;
    let mut it = sdof(omega, 0.0, 0.05, Scheme::NEWMARK_AVERAGE);
    let zero = Vector1::new(0.0);
    let mut s = it.initial_state(Vector1::new(1.0), Vector1::new(0.5), &zero);
    let energy =
        |s: &State<nalgebra::U1>| 0.5 * s.v[0].powi(2) + 0.5 * omega * omega * s.u[0].powi(2);
    let e0 = energy(&s);
    for _ in 0..10_000 {
        it.step(&mut s, &zero, &zero);
        assert!((energy(&s) / e0 - 1.0).abs() < 1e-12);
    }
}

/// Period elongation and amplitude decay per cycle at dt/T = 0.1 — the
/// schemes' published fingerprints (Bathe, Fig. 9.3): Wilson θ = 1.4 ≈ 6 %
/// and ≈ 8 %; Newmark average acceleration 2·atan(ωdt/2) ⇒ 3.1 %, no decay.
#[test]
fn scheme_fingerprints_at_a_tenth_of_a_period() {
    let omega = 2.0 * std::f64::consts::PI;
    for (scheme, elong, decay) in [
        (WILSON, (0.04, 0.08), (0.05, 0.11)),
        (Scheme::NEWMARK_AVERAGE, (0.029, 0.033), (0.0, 1e-9)),
    ] {
        let mut it = sdof(omega, 0.0, 0.1, scheme);
        let zero = Vector1::new(0.0);
        let mut s = it.initial_state(Vector1::new(1.0), zero, &zero);
        let mut crossings = Vec::new();
        let mut peaks = vec![1.0];
        let mut t = 0.0;
        let mut last_peak_sign = 1.0;
        for _ in 0..200 {
            let before = s.u[0];
            it.step(&mut s, &zero, &zero);
            t += 0.1;
            if before > 0.0 && s.u[0] <= 0.0 {
                // linear interpolation of the downward zero crossing
                crossings.push(t - 0.1 * s.u[0] / (s.u[0] - before));
            }
            if s.u[0] > 0.0 && last_peak_sign < 0.0 {
                peaks.push(0.0);
            }
            if s.u[0] > 0.0 {
                let p = peaks.last_mut().unwrap();
                *p = f64::max(*p, s.u[0]);
            }
            last_peak_sign = s.u[0].signum();
        }
        let periods = (crossings.last().unwrap() - crossings[0]) / (crossings.len() - 1) as f64;
        let e = periods - 1.0;
        assert!(
            (elong.0..elong.1).contains(&e),
            "{scheme:?}: elongation {e}"
        );
        // amplitude ratio between the 1st and 2nd sampled peaks (sampling at
        // 10 points a cycle underestimates peaks alike, so the ratio is fair)
        let d = 1.0 - peaks[2] / peaks[1];
        assert!(
            d >= decay.0 - 0.01 && d <= decay.1 + 0.01,
            "{scheme:?}: decay {d} {peaks:?}"
        );
    }
}

#[test]
fn transition_map_reproduces_the_step() {
    use nalgebra::{Matrix2, Vector2, Vector6};
    let m = Matrix2::new(2.0, 0.0, 0.0, 3.0);
    let c = Matrix2::new(0.4, -0.1, -0.1, 0.5);
    let k = Matrix2::new(50.0, -10.0, -10.0, 80.0);
    let mut it = Integrator::new(m, c, k, 0.01, WILSON).unwrap();
    let (t, l0, l1) = it.transition();
    let r0 = Vector2::new(1.0, -2.0);
    let r1 = Vector2::new(0.5, 0.25);
    let mut s = it.initial_state(Vector2::new(0.1, -0.2), Vector2::new(0.3, 0.05), &r0);
    let z0 = Vector6::new(s.u[0], s.u[1], s.v[0], s.v[1], s.a[0], s.a[1]);
    it.step(&mut s, &r0, &r1);
    let z1 = &t * nalgebra::DVector::from_column_slice(z0.as_slice())
        + &l0 * nalgebra::DVector::from_column_slice(r0.as_slice())
        + &l1 * nalgebra::DVector::from_column_slice(r1.as_slice());
    let direct = [s.u[0], s.u[1], s.v[0], s.v[1], s.a[0], s.a[1]];
    for i in 0..6 {
        assert!(
            (z1[i] - direct[i]).abs() < 1e-12,
            "{i}: {} vs {}",
            z1[i],
            direct[i]
        );
    }
}

/// The transition's displacement and velocity rows are the kinematic update
/// of its acceleration rows with the scheme's (β, γ), for any θ of
/// Wilson-θ: what lets Monte Carlo step a car through the two acceleration
/// rows alone (`model::batch`).
#[test]
fn displacement_and_velocity_rows_are_the_kinematic_update() {
    use nalgebra::Matrix2;
    let m = Matrix2::new(2.0, 0.0, 0.0, 3.0);
    let c = Matrix2::new(0.4, -0.1, -0.1, 0.5);
    let k = Matrix2::new(50.0, -10.0, -10.0, 80.0);
    let dt = 0.01;
    let schemes = [
        WILSON,
        Scheme::Wilson { theta: 2.0 },
        Scheme::NEWMARK_AVERAGE,
        Scheme::Newmark {
            beta: 0.3,
            gamma: 0.6,
        },
    ];
    for scheme in schemes {
        let mut it = Integrator::new(m, c, k, dt, scheme).unwrap();
        let (t, l0, l1) = it.transition();
        // largest gap between the rows and the update with weights (β, γ)
        let worst = |beta: f64, gamma: f64| {
            let mut gap = 0.0f64;
            for i in 0..2 {
                for j in 0..6 {
                    let unit = |r: usize| f64::from(u8::from(j == r));
                    let a1 = t[(4 + i, j)];
                    let u1 = unit(i)
                        + dt * unit(2 + i)
                        + dt * dt * ((0.5 - beta) * unit(4 + i) + beta * a1);
                    let v1 = unit(2 + i) + dt * ((1.0 - gamma) * unit(4 + i) + gamma * a1);
                    gap = gap
                        .max((t[(i, j)] - u1).abs())
                        .max((t[(2 + i, j)] - v1).abs());
                }
                for l in [&l0, &l1] {
                    for j in 0..2 {
                        let a1 = l[(4 + i, j)];
                        gap = gap
                            .max((l[(i, j)] - dt * dt * beta * a1).abs())
                            .max((l[(2 + i, j)] - dt * gamma * a1).abs());
                    }
                }
            }
            gap
        };
        let (beta, gamma) = scheme.kinematic_weights();
        // entries of order 1 built by stepping unit vectors: rounding only
        assert!(
            worst(beta, gamma) < 1e-13,
            "{scheme:?}: {}",
            worst(beta, gamma)
        );
        // and weights off by 1 % are seen
        assert!(worst(1.01 * beta, gamma) > 1e-8, "{scheme:?}");
        assert!(worst(beta, 1.01 * gamma) > 1e-6, "{scheme:?}");
    }
}

/// The step as a sequence of nalgebra calls, as it was written before its
/// vector phases were fused (vector.rs).
fn step_by_nalgebra(
    it: &mut Integrator<nalgebra::Dyn>,
    s: &mut State<nalgebra::Dyn>,
    r_now: &nalgebra::DVector<f64>,
    r_next: &nalgebra::DVector<f64>,
) {
    let c = it.coef;
    let theta = match it.scheme {
        Scheme::Wilson { theta } => theta,
        Scheme::Newmark { gamma, .. } => return newmark_by_nalgebra(it, s, r_next, gamma),
    };
    it.rhs.copy_from(r_now);
    it.rhs.axpy(theta, r_next, 1.0 - theta);
    it.work.copy_from(&s.u);
    it.work.axpy(c.mass[1], &s.v, c.mass[0]);
    it.work.axpy(2.0, &s.a, 1.0);
    it.system.mul_m(1.0, &it.work, &mut it.rhs);
    it.work.copy_from(&s.u);
    it.work.axpy(2.0, &s.v, c.damping[0]);
    it.work.axpy(c.damping[2], &s.a, 1.0);
    it.system.mul_c(1.0, &it.work, &mut it.rhs);
    it.system.solve_effective(&mut it.rhs);
    it.rhs.axpy(-1.0, &s.u, 1.0);
    it.work.copy_from(&s.a);
    it.work.axpy(c.wilson.lag, &it.rhs, c.wilson.on_a);
    it.work.axpy(c.wilson.on_v, &s.v, 1.0);
    s.u.axpy(it.dt, &s.v, 1.0);
    s.u.axpy(c.wilson.dt2_6, &it.work, 1.0);
    s.u.axpy(2.0 * c.wilson.dt2_6, &s.a, 1.0);
    s.v.axpy(c.wilson.half_dt, &it.work, 1.0);
    s.v.axpy(c.wilson.half_dt, &s.a, 1.0);
    s.a.copy_from(&it.work);
}

fn newmark_by_nalgebra(
    it: &mut Integrator<nalgebra::Dyn>,
    s: &mut State<nalgebra::Dyn>,
    r_next: &nalgebra::DVector<f64>,
    gamma: f64,
) {
    let c = it.coef;
    it.rhs.copy_from(r_next);
    it.work.copy_from(&s.u);
    it.work.axpy(c.mass[1], &s.v, c.mass[0]);
    it.work.axpy(c.mass[2], &s.a, 1.0);
    it.system.mul_m(1.0, &it.work, &mut it.rhs);
    it.work.copy_from(&s.u);
    it.work.axpy(c.damping[1], &s.v, c.damping[0]);
    it.work.axpy(c.damping[2], &s.a, 1.0);
    it.system.mul_c(1.0, &it.work, &mut it.rhs);
    it.system.solve_effective(&mut it.rhs);
    it.work.copy_from(&it.rhs);
    it.work.axpy(-1.0, &s.u, 1.0);
    it.work.scale_mut(c.mass[0]);
    it.work.axpy(-c.mass[1], &s.v, 1.0);
    it.work.axpy(-c.mass[2], &s.a, 1.0);
    s.v.axpy(it.dt * (1.0 - gamma), &s.a, 1.0);
    s.v.axpy(it.dt * gamma, &it.work, 1.0);
    s.u.copy_from(&it.rhs);
    s.a.copy_from(&it.work);
}

/// The fused steps are the nalgebra sequences bit for bit: 11 DOF (a
/// remainder past the vector width), 200 steps of a changing load, Wilson-θ
/// at θ = 1.4 and at θ = 3 (where a6 = 1 − 3/θ is zero and axpy takes its
/// `b = 0` branch), Newmark's average and linear acceleration.
#[test]
fn fused_steps_equal_the_nalgebra_sequences_bit_for_bit() {
    use nalgebra::{DMatrix, DVector};
    let n = 11;
    let m = DMatrix::from_fn(n, n, |i, j| if i == j { 2.0 + i as f64 } else { 0.0 });
    let k = DMatrix::from_fn(n, n, |i, j| match i.abs_diff(j) {
        0 => 400.0 + 10.0 * i as f64,
        1 => -150.0,
        _ => 0.0,
    });
    let c = 0.01 * &k + 0.3 * &m;
    let linear = Scheme::Newmark {
        beta: 1.0 / 6.0,
        gamma: 0.5,
    };
    let schemes = [1.4, 3.0].map(|theta| Scheme::Wilson { theta });
    for scheme in schemes.into_iter().chain([Scheme::NEWMARK_AVERAGE, linear]) {
        let mut fused = Integrator::new(m.clone(), c.clone(), k.clone(), 1e-3, scheme).unwrap();
        let mut reference = Integrator::new(m.clone(), c.clone(), k.clone(), 1e-3, scheme).unwrap();
        let load = |t: usize| DVector::from_fn(n, |i, _| ((t * 7 + i * 3) as f64 * 0.37).sin());
        let mut s1 = fused.rest(&load(0));
        let mut s2 = reference.rest(&load(0));
        for t in 1..200 {
            fused.step(&mut s1, &load(t - 1), &load(t));
            step_by_nalgebra(&mut reference, &mut s2, &load(t - 1), &load(t));
            assert_eq!(
                (&s1.u, &s1.v, &s1.a),
                (&s2.u, &s2.v, &s2.a),
                "{scheme:?}, step {t}"
            );
        }
        assert!(s1.u.amax() > 0.0);
    }
}
