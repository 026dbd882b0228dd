//! Vector kernels of the time step on slices, compiled per SIMD level: each
//! computes what the sequence of nalgebra calls it replaces computes,
//! element by element in the same order, so results are bit for bit those
//! calls' — in one pass over memory instead of several, and at the
//! machine's vector width instead of the baseline's two lanes. (The
//! conjugate-gradient kernels are in `sparse::vector`, the calibration's in
//! `calibrate::kernels`.)

/// `b·y + a·x` as nalgebra's `axpy` forms it: `a·x` alone when `b` is zero
/// (`y` is then not read).
#[inline(always)]
pub(crate) fn axpy(a: f64, x: f64, b: f64, y: f64) -> f64 {
    if b == 0.0 { a * x } else { a * x + b * y }
}

/// Wilson-θ's step before the mass product: `rhs = θ·r_next + (1 − θ)·r_now`
/// and the mass product's operand `work = ca·a + (cv·v + cu·u)` (Wilson-θ's
/// mass factors: `2a + (a2·v + a0·u)`).
#[multiversion::multiversion(targets = "simd")]
pub(crate) fn wilson_load(
    rhs: &mut [f64],
    work: &mut [f64],
    [r_now, r_next, u, v, a]: [&[f64]; 5],
    theta: f64,
    [cu, cv, ca]: [f64; 3],
) {
    for i in 0..rhs.len().min(work.len()) {
        rhs[i] = axpy(theta, r_next[i], 1.0 - theta, r_now[i]);
        work[i] = axpy(ca, a[i], 1.0, axpy(cv, v[i], cu, u[i]));
    }
}

/// The operand of a mass or damping product, `work = ca·a + (cv·v + cu·u)`
/// (Wilson-θ's damping: `c3·a + (2v + c1·u)`; Newmark's mass and damping:
/// `c3·a + (c2·v + c0·u)` and `c5·a + (c4·v + c1·u)`).
#[multiversion::multiversion(targets = "simd")]
pub(crate) fn operand(work: &mut [f64], [u, v, a]: [&[f64]; 3], [cu, cv, ca]: [f64; 3]) {
    for i in 0..work.len() {
        work[i] = axpy(ca, a[i], 1.0, axpy(cv, v[i], cu, u[i]));
    }
}

/// Wilson-θ's update from `u_θ` (in `rhs`, left as `u_θ − u`): the new
/// acceleration `a4(u_θ − u) + a5·v + a6·a` (into `work` and `a`), then
/// `u += dt·v + a8(a_new + 2a)` and `v += a7(a_new + a)`, each term added
/// in the order the scheme writes it.
#[multiversion::multiversion(targets = "simd")]
pub(crate) fn wilson_update(
    rhs: &mut [f64],
    work: &mut [f64],
    [u, v, a]: [&mut [f64]; 3],
    dt: f64,
    c: &super::scheme::WilsonUpdate,
) {
    let twice_dt2_6 = 2.0 * c.dt2_6;
    for i in 0..rhs.len() {
        rhs[i] = axpy(-1.0, u[i], 1.0, rhs[i]);
        let a_new = axpy(c.on_v, v[i], 1.0, axpy(c.lag, rhs[i], c.on_a, a[i]));
        work[i] = a_new;
        let mut ui = axpy(dt, v[i], 1.0, u[i]);
        ui = axpy(c.dt2_6, a_new, 1.0, ui);
        u[i] = axpy(twice_dt2_6, a[i], 1.0, ui);
        v[i] = axpy(c.half_dt, a[i], 1.0, axpy(c.half_dt, a_new, 1.0, v[i]));
        a[i] = a_new;
    }
}

/// Newmark's update from `u_new` (in `rhs`): `a_new = c0(u_new − u) − c2·v
/// − c3·a` (into `work` and `a`), `v += dt(1 − γ)·a + dtγ·a_new`, `u = u_new`.
#[multiversion::multiversion(targets = "simd")]
pub(crate) fn newmark_update(
    rhs: &[f64],
    work: &mut [f64],
    [u, v, a]: [&mut [f64]; 3],
    [c0, c2, c3]: [f64; 3],
    dt: f64,
    gamma: f64,
) {
    let (before, after) = (dt * (1.0 - gamma), dt * gamma);
    for i in 0..rhs.len() {
        let mut a_new = axpy(-1.0, u[i], 1.0, rhs[i]) * c0;
        a_new = axpy(-c2, v[i], 1.0, a_new);
        a_new = axpy(-c3, a[i], 1.0, a_new);
        work[i] = a_new;
        v[i] = axpy(after, a_new, 1.0, axpy(before, a[i], 1.0, v[i]));
        u[i] = rhs[i];
        a[i] = a_new;
    }
}
