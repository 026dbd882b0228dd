//! Vertical motion of the car: the centroid height S(t).
//!
//! Constant speed (the paper's case) or a trapezoidal speed profile that
//! accelerates from rest, cruises and stops at `duration`, optionally with a
//! jerk limit (S-curve ramps). Closed forms throughout, so S(t) costs the same
//! at any t and has no integration drift.

use crate::config::{MotionConfig, MotionProfileKind};

/// Position, velocity and acceleration at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    pub position: f64,
    pub velocity: f64,
    pub acceleration: f64,
}

pub use crate::kinematics::ramp_time;

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion {
    Constant {
        start: f64,
        speed: f64,
    },
    Trapezoid {
        start: f64,
        speed: f64,
        /// Peak acceleration actually reached (≤ the limit when jerk-limited).
        peak_acceleration: f64,
        jerk: Option<f64>,
        duration: f64,
    },
}

impl Motion {
    pub fn from_config(cfg: &MotionConfig) -> Self {
        match cfg.profile {
            MotionProfileKind::Constant => Motion::Constant {
                start: cfg.start,
                speed: cfg.speed,
            },
            MotionProfileKind::Trapezoid => Motion::Trapezoid {
                start: cfg.start,
                speed: cfg.speed,
                peak_acceleration: match cfg.jerk {
                    Some(j) => cfg.acceleration.min((cfg.speed * j).sqrt()),
                    None => cfg.acceleration,
                },
                jerk: cfg.jerk,
                duration: cfg.duration,
            },
        }
    }

    /// Centroid height S(t) and its derivatives.
    pub fn at(&self, t: f64) -> Kinematics {
        match *self {
            Motion::Constant { start, speed } => Kinematics {
                position: start + speed * t,
                velocity: speed,
                acceleration: 0.0,
            },
            Motion::Trapezoid {
                start,
                speed,
                peak_acceleration,
                jerk,
                duration,
            } => {
                let ramp = Ramp {
                    speed,
                    peak: peak_acceleration,
                    jerk_time: jerk.map_or(0.0, |j| peak_acceleration / j),
                };
                let tr = ramp.duration();
                let travel = speed * (duration - tr);
                let t = t.clamp(0.0, duration);
                let k = if t < tr {
                    ramp.at(t)
                } else if t <= duration - tr {
                    Kinematics {
                        position: speed * tr / 2.0 + speed * (t - tr),
                        velocity: speed,
                        acceleration: 0.0,
                    }
                } else {
                    let mirrored = ramp.at(duration - t);
                    Kinematics {
                        position: travel - mirrored.position,
                        velocity: mirrored.velocity,
                        acceleration: -mirrored.acceleration,
                    }
                };
                Kinematics {
                    position: start + k.position,
                    ..k
                }
            }
        }
    }

    /// Lowest and highest centroid heights over [0, duration].
    pub(crate) fn height_range(&self, duration: f64) -> (f64, f64) {
        // Both profiles move upward monotonically.
        (self.at(0.0).position, self.at(duration).position)
    }
}

/// The ramp from rest to `speed`: jerk phase, constant acceleration, jerk phase.
struct Ramp {
    speed: f64,
    peak: f64,
    /// Duration of each jerk phase (0 without a jerk limit).
    jerk_time: f64,
}

impl Ramp {
    fn duration(&self) -> f64 {
        self.speed / self.peak + self.jerk_time
    }

    fn at(&self, tau: f64) -> Kinematics {
        let t1 = self.jerk_time;
        let tr = self.duration();
        let j = if t1 > 0.0 { self.peak / t1 } else { 0.0 };
        if tau < t1 {
            Kinematics {
                position: j * tau.powi(3) / 6.0,
                velocity: j * tau * tau / 2.0,
                acceleration: j * tau,
            }
        } else if tau <= tr - t1 {
            let v1 = self.peak * t1 / 2.0;
            let s1 = j * t1.powi(3) / 6.0;
            let d = tau - t1;
            Kinematics {
                position: s1 + v1 * d + self.peak * d * d / 2.0,
                velocity: v1 + self.peak * d,
                acceleration: self.peak,
            }
        } else {
            // Mirror image of the first jerk phase: v(τ) + v(tr − τ) = speed.
            let u = tr - tau;
            Kinematics {
                position: self.speed * tr / 2.0 - (self.speed * u - j * u.powi(3) / 6.0),
                velocity: self.speed - j * u * u / 2.0,
                acceleration: j * u,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trapezoid(jerk: Option<f64>) -> (MotionConfig, Motion) {
        let cfg = MotionConfig {
            profile: MotionProfileKind::Trapezoid,
            speed: 8.0,
            start: 2.0,
            // two ramps plus 5 s of cruise
            duration: 2.0 * ramp_time(8.0, 1.2, jerk) + 5.0,
            acceleration: 1.2,
            jerk,
            travel: None,
        };
        let m = Motion::from_config(&cfg);
        (cfg, m)
    }

    #[test]
    fn constant_speed_covers_fifty_metres_in_the_default_run() {
        let m = Motion::from_config(&MotionConfig::default());
        assert_eq!(m.at(6.25).position, 50.0);
    }

    /// Checks a profile by finite differences: speed reached, limits respected,
    /// position the integral of velocity, right distance.
    fn check(jerk: Option<f64>) {
        let (cfg, m) = trapezoid(jerk);
        let dt = 1e-4;
        let n = (cfg.duration / dt) as usize;
        let mut max_v: f64 = 0.0;
        let mut max_a: f64 = 0.0;
        let mut max_j: f64 = 0.0;
        let mut integral = cfg.start;
        for i in 0..n {
            let (t0, t1) = (i as f64 * dt, (i + 1) as f64 * dt);
            let (k0, k1) = (m.at(t0), m.at(t1));
            integral += 0.5 * (k0.velocity + k1.velocity) * dt;
            max_v = max_v.max(k1.velocity);
            max_a = max_a.max(k1.acceleration.abs());
            max_j = max_j.max(((k1.acceleration - k0.acceleration) / dt).abs());
            // velocity is the derivative of position
            let fd = (k1.position - k0.position) / dt;
            // Trapezoid rule error on one step: ≤ dt·Δa/8 where the
            // acceleration jumps (no jerk limit), ≤ dt²·j/12 elsewhere.
            let err = (fd - 0.5 * (k0.velocity + k1.velocity)).abs();
            assert!(err < 2e-5, "t = {t0}: {err}");
            assert!(k1.velocity >= -1e-12);
        }
        assert!((max_v - cfg.speed).abs() < 1e-9, "speed {max_v}");
        assert!(max_a <= cfg.acceleration + 1e-9, "acceleration {max_a}");
        if let Some(j) = jerk {
            assert!(max_j <= j * (1.0 + 1e-6), "jerk {max_j}");
        }
        let tr = ramp_time(cfg.speed, cfg.acceleration, jerk);
        let travel = cfg.speed * (cfg.duration - tr);
        let end = m.at(cfg.duration);
        assert!((end.position - cfg.start - travel).abs() < 1e-9);
        assert!(end.velocity.abs() < 1e-9);
        assert!((integral - end.position).abs() < 1e-6, "{integral}");
    }

    #[test]
    fn trapezoid_without_jerk_limit() {
        check(None);
    }

    #[test]
    fn trapezoid_with_jerk_limit() {
        check(Some(1.0));
    }

    #[test]
    fn jerk_limit_below_the_acceleration_limit_caps_the_peak() {
        // v j = 8·0.1 = 0.8 < a² = 1.44: the acceleration limit is never reached.
        check(Some(0.1));
        assert!((ramp_time(8.0, 1.2, Some(0.1)) - 2.0 * (8.0f64 / 0.1).sqrt()).abs() < 1e-12);
    }
}
