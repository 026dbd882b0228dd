//! Pure kinematics shared by the scenario (resolving `motion.travel`, the
//! ride window) and the motion law, with no dependency on either.

/// Time to ramp from rest to `speed` under an acceleration limit and an
/// optional jerk limit (s).
pub fn ramp_time(speed: f64, acceleration: f64, jerk: Option<f64>) -> f64 {
    match jerk {
        None => speed / acceleration,
        Some(j) => {
            let peak = acceleration.min((speed * j).sqrt());
            speed / peak + peak / j
        }
    }
}
