//! Many cars stepped together: the hot loop of Monte Carlo.
//!
//! Each car's scheme step is its exact linear map on the stacked state
//! `z = [u; v; a]`, `z ← T z + L0 r_n + L1 r_{n+1}` (see
//! [`super::observation_accel`]), taken in two parts: the new accelerations
//! from the map's two acceleration rows (ten terms each), then the scheme's
//! kinematic update of u and v from them (docs/model.md §6), which is what
//! the map's other four rows are. That is 30 fused multiply-adds a step
//! instead of the full map's 60 multiplies and 54 adds.
//!
//! `LANES` cars advance side by side in fixed-size arrays indexed by car
//! last, so every operation of one car is the same operation on all of them
//! and the compiler turns the lanes into SIMD vectors. A car's history does
//! not depend on its lane, its group or the thread count; fused
//! multiply-adds round as `f64::mul_add` does on every machine.

// Lanes are indexed by position on purpose: the same index across arrays
// is what the compiler vectorises.
#![allow(clippy::needless_range_loop)]

use super::GeneralizedLoad;
use super::ModelError;
use super::car::CarParameters;
use crate::integrate::Scheme;
use crate::signal::Biquad;
use nalgebra::DMatrix;

/// Cars stepped together (two AVX2 vectors, one AVX-512 vector); the lane
/// width of the signal module's lane-wise filter and scan.
pub(crate) const LANES: usize = crate::signal::FILTER_LANES;

/// The generalized load of each car: one shared by all, or one per car.
#[derive(Debug, Clone, Copy)]
pub enum Loads<'a> {
    Shared(&'a GeneralizedLoad),
    PerCar(&'a [GeneralizedLoad]),
}

impl Loads<'_> {
    fn of(&self, car: usize) -> &GeneralizedLoad {
        match self {
            Loads::Shared(load) => load,
            Loads::PerCar(all) => &all[car],
        }
    }
}

/// One value per lane.
pub(crate) type Lane = [f64; LANES];

/// The histories of up to `LANES` cars in lane layout: step n's values of
/// all of them side by side (what the lane-wise statistics and scans read
/// without a transposition).
#[derive(Debug, Clone, Default)]
pub struct LaneGroup {
    /// Cars in the group; lanes beyond hold copies of the last one.
    pub cars: usize,
    /// Observation acceleration, one entry per step.
    pub accel: Vec<Lane>,
    /// That acceleration filtered from rest (empty when no filter was given).
    pub filtered: Vec<Lane>,
}

impl LaneGroup {
    /// Car `s`'s acceleration history as one vector.
    pub(crate) fn accel_of(&self, s: usize) -> Vec<f64> {
        self.accel.iter().map(|a| a[s]).collect()
    }

    /// Every car's acceleration history of `groups`, in car order.
    pub fn accels(groups: &[LaneGroup]) -> Vec<Vec<f64>> {
        groups
            .iter()
            .flat_map(|g| (0..g.cars).map(|s| g.accel_of(s)))
            .collect()
    }

    #[cfg(test)]
    /// Car `s`'s filtered history as one vector.
    pub(crate) fn filtered_of(&self, s: usize) -> Vec<f64> {
        self.filtered.iter().map(|a| a[s]).collect()
    }
}

#[cfg(test)]
/// Acceleration of the observation point of every car under its load, one
/// history per car; the error names the position of the car that failed.
pub(crate) fn observation_accels(
    cars: &[CarParameters],
    loads: Loads,
    h_obs: f64,
    scheme: Scheme,
    dt: f64,
) -> Result<Vec<Vec<f64>>, (usize, ModelError)> {
    let groups = observation_groups(cars, loads, h_obs, scheme, dt, &[])?;
    Ok(LaneGroup::accels(&groups))
}

/// `observation_accels` (the one-car reference) in lane layout, `LANES` cars a group, with each
/// acceleration also run through the cascade `sections` in the same pass
/// when there are any: each car's filtered history is bit-identical to
/// [`crate::signal::Filter::apply`] of its acceleration.
pub fn observation_groups(
    cars: &[CarParameters],
    loads: Loads,
    h_obs: f64,
    scheme: Scheme,
    dt: f64,
    sections: &[Biquad],
) -> Result<Vec<LaneGroup>, (usize, ModelError)> {
    let mut out = Vec::with_capacity(cars.len().div_ceil(LANES));
    for (g, group) in cars.chunks(LANES).enumerate() {
        let first = g * LANES;
        let maps = group
            .iter()
            .enumerate()
            .map(|(k, car)| {
                let mut it = car
                    .integrator(dt, scheme)
                    .map_err(|e| (first + k, e.into()))?;
                Ok(it.transition())
            })
            .collect::<Result<Vec<_>, (usize, ModelError)>>()?;
        let loads: Vec<&GeneralizedLoad> = (0..group.len()).map(|k| loads.of(first + k)).collect();
        out.push(group_histories(
            group,
            &maps,
            &loads,
            (h_obs, scheme, dt),
            sections,
        ));
    }
    Ok(out)
}

type Map = (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>);

/// Where the step loop reads the lanes' load of step n.
trait LaneLoad {
    fn at(&self, n: usize) -> [Lane; 2];
}

/// One load for every lane: read once, broadcast.
struct Broadcast<'a>(&'a [f64], &'a [f64]);

impl LaneLoad for Broadcast<'_> {
    #[inline(always)]
    fn at(&self, n: usize) -> [Lane; 2] {
        [[self.0[n]; LANES], [self.1[n]; LANES]]
    }
}

/// A load per lane.
struct Gather<'a>([&'a [f64]; LANES], [&'a [f64]; LANES]);

impl LaneLoad for Gather<'_> {
    #[inline(always)]
    fn at(&self, n: usize) -> [Lane; 2] {
        [
            std::array::from_fn(|s| self.0[s][n]),
            std::array::from_fn(|s| self.1[s][n]),
        ]
    }
}

/// The lanes' step: the two acceleration rows of each car's map (its six
/// state columns, then the four load columns `r_n`, `r_{n+1}`) and the
/// kinematic update's weights, shared by all cars.
struct LaneStep {
    accel_rows: [[Lane; 10]; 2],
    kinematics: Kinematics,
}

/// `u₁ = u + dt·v + uₐ·a + u₁ₐ·a₁`, `v₁ = v + vₐ·a + v₁ₐ·a₁`
/// ([`Scheme::kinematic_weights`]).
#[derive(Debug, Clone, Copy)]
struct Kinematics {
    dt: f64,
    u_a: f64,
    u_a1: f64,
    v_a: f64,
    v_a1: f64,
}

impl Kinematics {
    fn of(scheme: Scheme, dt: f64) -> Self {
        let (beta, gamma) = scheme.kinematic_weights();
        Self {
            dt,
            u_a: dt * dt * (0.5 - beta),
            u_a1: dt * dt * beta,
            v_a: dt * (1.0 - gamma),
            v_a1: dt * gamma,
        }
    }
}

/// Up to [`LANES`] cars with their maps and loads (a short group repeats its
/// last car in the spare lanes). The step loop is compiled once per kind of
/// load, so a shared load is a broadcast and nothing in it is a call.
#[multiversion::multiversion(targets = "simd")]
fn group_histories(
    group: &[CarParameters],
    maps: &[Map],
    loads: &[&GeneralizedLoad],
    (h_obs, scheme, dt): (f64, Scheme, f64),
    sections: &[Biquad],
) -> LaneGroup {
    let mut step = LaneStep {
        accel_rows: [[[0.0; LANES]; 10]; 2],
        kinematics: Kinematics::of(scheme, dt),
    };
    let mut z: [Lane; 6] = [[0.0; LANES]; 6];
    let steps = loads[0].steps();
    let mut force: [&[f64]; LANES] = [&[]; LANES];
    let mut moment: [&[f64]; LANES] = [&[]; LANES];
    for s in 0..LANES {
        let k = s.min(group.len() - 1);
        let (tm, l0, l1) = &maps[k];
        for (i, row) in step.accel_rows.iter_mut().enumerate() {
            for j in 0..6 {
                row[j][s] = tm[(4 + i, j)];
            }
            row[6][s] = l0[(4 + i, 0)];
            row[7][s] = l0[(4 + i, 1)];
            row[8][s] = l1[(4 + i, 0)];
            row[9][s] = l1[(4 + i, 1)];
        }
        // every lane's load is as long as the first: indexing below is in range
        force[s] = &loads[k].force_x[..steps];
        moment[s] = &loads[k].moment[..steps];
        // at rest, acceleration M⁻¹ r_0 (M is diagonal)
        z[4][s] = force[s][0] / group[k].m;
        z[5][s] = moment[s][0] / group[k].j;
    }
    let shared = (1..group.len()).all(|k| std::ptr::eq(loads[k], loads[0]));
    let mut out = LaneGroup {
        cars: group.len(),
        accel: spare_buffer(steps),
        // other cascades than the Wd filter's get a buffer of their own below
        filtered: if sections.len() == 3 {
            spare_buffer(steps)
        } else {
            Vec::new()
        },
    };
    let map = (&step, h_obs, steps);
    // the cascade's state in registers when its length is known here (the
    // Wd filter has three sections), else filtered in a second pass
    match (shared, <&[Biquad; 3]>::try_from(sections)) {
        (true, Ok(wd)) => step_loop(map, &Broadcast(force[0], moment[0]), z, wd, &mut out),
        (false, Ok(wd)) => step_loop(map, &Gather(force, moment), z, wd, &mut out),
        (true, Err(_)) => step_loop(map, &Broadcast(force[0], moment[0]), z, &[], &mut out),
        (false, Err(_)) => step_loop(map, &Gather(force, moment), z, &[], &mut out),
    }
    if !sections.is_empty() && sections.len() != 3 {
        let mut cascade = Cascade::any(sections);
        out.filtered = out.accel.iter().map(|&a| cascade.next(a)).collect();
    }
    out
}

/// The lanes' step, observation height and step count.
type LaneMap<'a> = (&'a LaneStep, f64, usize);

/// Every step of the lanes: advance, observe, filter through `sections`
/// (none: no filtered history), append to the group's histories.
#[inline(always)]
fn step_loop<const S: usize>(
    map: LaneMap,
    load: &impl LaneLoad,
    mut z: [Lane; 6],
    sections: &[Biquad; S],
    out: &mut LaneGroup,
) {
    let (step, h_obs, steps) = map;
    // written by index into sized buffers: a push would put a (cold) call
    // to grow the vector inside the loop, and the lanes' state on the stack
    out.accel.resize(steps, [0.0; LANES]);
    out.filtered
        .resize(if S > 0 { steps } else { 0 }, [0.0; LANES]);
    let accel = &mut out.accel[..steps];
    let filtered = &mut out.filtered[..];
    let mut cascade = Cascade::fixed(sections);
    let mut r_now = load.at(0);
    for n in 0..steps {
        if n > 0 {
            let r_next = load.at(n);
            z = advance(step, &z, &[r_now[0], r_now[1], r_next[0], r_next[1]]);
            r_now = r_next;
        }
        let mut a: Lane = [0.0; LANES];
        for s in 0..LANES {
            a[s] = z[4][s] - h_obs * z[5][s];
        }
        accel[n] = a;
        if S > 0 {
            filtered[n] = cascade.next(a);
        }
    }
}

/// The lanes' cascade (transposed direct form II, the operations of
/// [`crate::signal::Filter::apply`] in its order), its state in arrays the
/// length of the cascade so the compiler can keep them in registers.
struct Cascade<Q, Z> {
    sections: Q,
    z1: Z,
    z2: Z,
}

impl<'a, const S: usize> Cascade<&'a [Biquad; S], [Lane; S]> {
    fn fixed(sections: &'a [Biquad; S]) -> Self {
        Self {
            sections,
            z1: [[0.0; LANES]; S],
            z2: [[0.0; LANES]; S],
        }
    }

    #[inline(always)]
    fn next(&mut self, v: Lane) -> Lane {
        section_pass(self.sections, &mut self.z1, &mut self.z2, v)
    }
}

impl<'a> Cascade<&'a [Biquad], Vec<Lane>> {
    fn any(sections: &'a [Biquad]) -> Self {
        Self {
            sections,
            z1: vec![[0.0; LANES]; sections.len()],
            z2: vec![[0.0; LANES]; sections.len()],
        }
    }

    fn next(&mut self, v: Lane) -> Lane {
        section_pass(self.sections, &mut self.z1, &mut self.z2, v)
    }
}

/// One step of every section on every lane.
#[inline(always)]
fn section_pass(sections: &[Biquad], z1: &mut [Lane], z2: &mut [Lane], mut v: Lane) -> Lane {
    for ((q, p), r) in sections.iter().zip(z1).zip(z2) {
        for s in 0..LANES {
            let o = q.b[0] * v[s] + p[s];
            p[s] = q.b[1] * v[s] - q.a[0] * o + r[s];
            r[s] = q.b[2] * v[s] - q.a[1] * o;
            v[s] = o;
        }
    }
    v
}

// A group's histories are 64 bytes a step each (400 kB for the default
// run): large enough that a fresh allocation is mapped and faulted in page
// by page. Buffers of dropped groups are kept per thread for the next one.
thread_local! {
    static SPARE: std::cell::RefCell<Vec<Vec<Lane>>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Buffers a thread keeps for reuse.
const SPARE_BUFFERS: usize = 16;

/// An empty buffer of at least `steps` entries, reused when one is spare.
fn spare_buffer(steps: usize) -> Vec<Lane> {
    let reused = SPARE.with(|spare| spare.borrow_mut().pop());
    match reused {
        Some(mut b) => {
            b.clear();
            b.reserve_exact(steps);
            b
        }
        None => Vec::with_capacity(steps),
    }
}

impl Drop for LaneGroup {
    fn drop(&mut self) {
        SPARE.with(|spare| {
            let mut spare = spare.borrow_mut();
            for b in [&mut self.accel, &mut self.filtered] {
                if b.capacity() > 0 && spare.len() < SPARE_BUFFERS {
                    spare.push(std::mem::take(b));
                }
            }
        });
    }
}

/// One step of every lane: the new accelerations from the map's
/// acceleration rows, then u and v by the kinematic update. The terms that
/// do not depend on the new acceleration come first, off the step's
/// critical path.
#[inline(always)]
fn advance(step: &LaneStep, z: &[Lane; 6], r: &[Lane; 4]) -> [Lane; 6] {
    let w = step.kinematics;
    let a1 = [
        accel_row(&step.accel_rows[0], z, r),
        accel_row(&step.accel_rows[1], z, r),
    ];
    let mut next = [[0.0; LANES]; 6];
    for i in 0..2 {
        for s in 0..LANES {
            let (u, v, a) = (z[i][s], z[2 + i][s], z[4 + i][s]);
            let u1 = w.u_a.mul_add(a, w.dt.mul_add(v, u));
            next[i][s] = w.u_a1.mul_add(a1[i][s], u1);
            next[2 + i][s] = w.v_a1.mul_add(a1[i][s], w.v_a.mul_add(a, v));
            next[4 + i][s] = a1[i][s];
        }
    }
    next
}

/// One acceleration row on every lane: the load terms, then the state's.
/// Plain loops over the lanes, inlined: a closure here would be compiled
/// without its caller's SIMD level and call the library's `fma`.
#[inline(always)]
fn accel_row(row: &[Lane; 10], z: &[Lane; 6], r: &[Lane; 4]) -> Lane {
    let mut acc = [0.0; LANES];
    for s in 0..LANES {
        acc[s] = row[6][s] * r[0][s];
    }
    for k in 1..4 {
        fma_lanes(&row[6 + k], &r[k], &mut acc);
    }
    for k in 0..6 {
        fma_lanes(&row[k], &z[k], &mut acc);
    }
    acc
}

/// `acc += x·y` on every lane, each rounded once.
#[inline(always)]
fn fma_lanes(x: &Lane, y: &Lane, acc: &mut Lane) {
    for s in 0..LANES {
        acc[s] = x[s].mul_add(y[s], acc[s]);
    }
}

#[cfg(test)]
mod tests;
