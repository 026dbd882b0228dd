//! Many cars stepped together: the hot loop of Monte Carlo.
//!
//! Each car's scheme step is its exact linear map on the stacked state,
//! `z ← T z + L0 r_n + L1 r_{n+1}` (6×6 and 6×2 each, see
//! [`super::observation_accel`]). [`LANES`] cars advance side by side in
//! fixed-size arrays indexed by car last, so every multiply-add of one car
//! is the same operation on all of them and the compiler turns the lanes
//! into SIMD vectors. Each car's sums are taken in exactly the order of the
//! one-car loop, so its history is bit-identical to it.

// Lanes are indexed by position on purpose: the same index across arrays
// is what the compiler vectorises.
#![allow(clippy::needless_range_loop)]

use super::ModelError;
use super::car::CarParameters;
use crate::integrate::Scheme;

/// Cars stepped together (two AVX2 vectors, one AVX-512 vector).
pub const LANES: usize = 8;

/// The generalized load of each car: one shared by all, or one per car.
#[derive(Debug, Clone, Copy)]
pub enum Loads<'a> {
    Shared {
        force_x: &'a [f64],
        moment: &'a [f64],
    },
    PerCar(&'a [[Vec<f64>; 2]]),
}

impl Loads<'_> {
    fn of(&self, car: usize) -> (&[f64], &[f64]) {
        match self {
            Loads::Shared { force_x, moment } => (force_x, moment),
            Loads::PerCar(all) => (&all[car][0], &all[car][1]),
        }
    }
}

type Lane = [f64; LANES];

/// Acceleration of the observation point of every car under its load; the
/// error names the position of the car that failed.
pub fn observation_accels(
    cars: &[CarParameters],
    loads: Loads,
    h_obs: f64,
    scheme: Scheme,
    dt: f64,
) -> Result<Vec<Vec<f64>>, (usize, ModelError)> {
    let mut out = Vec::with_capacity(cars.len());
    for (g, group) in cars.chunks(LANES).enumerate() {
        let first = g * LANES;
        out.extend(group_accels(group, first, &loads, h_obs, scheme, dt)?);
    }
    Ok(out)
}

/// Up to [`LANES`] cars (a short group repeats its last car in the spare lanes).
#[multiversion::multiversion(targets = "simd")]
fn group_accels(
    group: &[CarParameters],
    first: usize,
    loads: &Loads,
    h_obs: f64,
    scheme: Scheme,
    dt: f64,
) -> Result<Vec<Vec<f64>>, (usize, ModelError)> {
    let mut t = [[[0.0; LANES]; 6]; 6];
    let mut l = [[[0.0; LANES]; 4]; 6];
    let mut z: [Lane; 6] = [[0.0; LANES]; 6];
    let lane_car = |s: usize| s.min(group.len() - 1);
    // each car's map once; spare lanes copy the last car's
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
    for s in 0..LANES {
        let k = lane_car(s);
        let car = &group[k];
        let (tm, l0, l1) = &maps[k];
        for i in 0..6 {
            for j in 0..6 {
                t[i][j][s] = tm[(i, j)];
            }
            l[i][0][s] = l0[(i, 0)];
            l[i][1][s] = l0[(i, 1)];
            l[i][2][s] = l1[(i, 0)];
            l[i][3][s] = l1[(i, 1)];
        }
        // at rest, acceleration M⁻¹ r_0 (M is diagonal)
        let (fx, mt) = loads.of(first + k);
        z[4][s] = fx[0] / car.m;
        z[5][s] = mt[0] / car.j;
    }
    // each lane's load, resolved once
    let lane_loads: [(&[f64], &[f64]); LANES] =
        std::array::from_fn(|s| loads.of(first + lane_car(s)));
    let steps = lane_loads[0].0.len();
    let load = |n: usize| -> [Lane; 2] {
        let mut r = [[0.0; LANES]; 2];
        for s in 0..LANES {
            r[0][s] = lane_loads[s].0[n];
            r[1][s] = lane_loads[s].1[n];
        }
        r
    };
    // the lanes' accelerations step by step, split into histories at the end
    let mut by_step: Vec<Lane> = Vec::with_capacity(steps);
    let observe = |z: &[Lane; 6]| -> Lane { std::array::from_fn(|s| z[4][s] - h_obs * z[5][s]) };
    by_step.push(observe(&z));
    let mut r_now = load(0);
    for n in 1..steps {
        let r_next = load(n);
        let r = [r_now[0], r_now[1], r_next[0], r_next[1]];
        z = advance(&t, &l, &z, &r);
        by_step.push(observe(&z));
        r_now = r_next;
    }
    let accel = (0..group.len())
        .map(|s| by_step.iter().map(|a| a[s]).collect())
        .collect();
    Ok(accel)
}

/// One step of every lane: `T z + L r`, each row summed left to right as in
/// the one-car loop.
#[inline(always)]
fn advance(t: &[[Lane; 6]; 6], l: &[[Lane; 4]; 6], z: &[Lane; 6], r: &[Lane; 4]) -> [Lane; 6] {
    let mut next = [[0.0; LANES]; 6];
    for i in 0..6 {
        let (row, lr) = (&t[i], &l[i]);
        let out = &mut next[i];
        for s in 0..LANES {
            out[s] = row[0][s] * z[0][s]
                + row[1][s] * z[1][s]
                + row[2][s] * z[2][s]
                + row[3][s] * z[3][s]
                + row[4][s] * z[4][s]
                + row[5][s] * z[5][s]
                + lr[0][s] * r[0][s]
                + lr[1][s] * r[1][s]
                + lr[2][s] * r[2][s]
                + lr[3][s] * r[3][s];
        }
    }
    next
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Parameter, Scenario};
    use crate::model::{Model, observation_accel};

    #[test]
    fn every_lane_is_bit_identical_to_the_one_car_loop() {
        let s = Scenario::default();
        let model = Model::build(&s.validate().unwrap(), None).unwrap();
        let e = &model.excitation;
        // 11 cars: one full group and a short one
        let cars: Vec<CarParameters> = (0..11)
            .map(|i| {
                let mut p = s.parameter_means();
                p[Parameter::UpperArm.index()] *= 1.0 + 0.01 * i as f64;
                p[Parameter::Mass.index()] *= 1.0 - 0.02 * i as f64;
                CarParameters::from_values(&p)
            })
            .collect();
        let shared = Loads::Shared {
            force_x: &e.force_x,
            moment: &e.moment,
        };
        let got = observation_accels(&cars, shared, -1.2, model.scheme, 1e-3).unwrap();
        assert_eq!(got.len(), cars.len());
        for (car, history) in cars.iter().zip(&got) {
            let one =
                observation_accel(car, &e.force_x, &e.moment, -1.2, model.scheme, 1e-3).unwrap();
            assert_eq!(history, &one);
        }
        // a load per car
        let per: Vec<[Vec<f64>; 2]> = (0..cars.len())
            .map(|i| {
                let k = 1.0 + 0.1 * i as f64;
                [
                    e.force_x.iter().map(|f| f * k).collect(),
                    e.moment.iter().map(|m| m * k).collect(),
                ]
            })
            .collect();
        let got = observation_accels(&cars, Loads::PerCar(&per), -1.2, model.scheme, 1e-3).unwrap();
        for ((car, history), [fx, mt]) in cars.iter().zip(&got).zip(&per) {
            let one = observation_accel(car, fx, mt, -1.2, model.scheme, 1e-3).unwrap();
            assert_eq!(history, &one);
        }
    }
}
