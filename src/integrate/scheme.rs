//! The step schemes (Wilson-θ, Newmark) and their constants at one dt,
//! named by the role they play in the effective load and the update.

/// Integration scheme.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Scheme {
    /// Wilson-θ; unconditionally stable for θ ≥ (1+√3)/2.
    Wilson { theta: f64 },
    /// Newmark with parameters β, γ (average acceleration: ¼, ½).
    Newmark { beta: f64, gamma: f64 },
}

impl Scheme {
    pub const NEWMARK_AVERAGE: Scheme = Scheme::Newmark {
        beta: 0.25,
        gamma: 0.5,
    };

    /// The weights (β, γ) of the step's kinematic update from t to t + dt,
    /// `v₁ = v + dt((1 − γ)a + γ a₁)`, `u₁ = u + dt v + dt²((½ − β)a + β a₁)`:
    /// Newmark's own; Wilson-θ's is the linear-acceleration update (β = ⅙,
    /// γ = ½) once the acceleration at t + dt is known.
    pub(crate) fn kinematic_weights(self) -> (f64, f64) {
        match self {
            Scheme::Wilson { .. } => (1.0 / 6.0, 0.5),
            Scheme::Newmark { beta, gamma } => (beta, gamma),
        }
    }
}

/// A scheme's constants at one dt (docs/model.md §5). The effective load
/// is `M(mass · [u, v, a]) + C(damping · [u, v, a])` plus the scheme's load
/// term, and the effective stiffness `K + mass[0]·M + damping[0]·C`.
/// Wilson-θ (τ = θ dt, Bathe's a0…a8): mass = [a0, a2, 2], damping =
/// [a1, 2, a3]. Newmark: mass = [c0, c2, c3] (also the new acceleration's
/// factors), damping = [c1, c4, c5].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Coefficients {
    pub mass: [f64; 3],
    pub damping: [f64; 3],
    /// Wilson-θ's update from u_θ (zero for Newmark).
    pub wilson: WilsonUpdate,
}

/// Wilson-θ's update from `u_θ`: `a_new = lag·(u_θ − u) + on_v·v + on_a·a`,
/// `u += dt v + dt2_6 (a_new + 2a)`, `v += half_dt (a_new + a)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct WilsonUpdate {
    /// a4 = a0/θ.
    pub lag: f64,
    /// a5 = −2a1/θ.
    pub on_v: f64,
    /// a6 = 1 − 3/θ.
    pub on_a: f64,
    /// a7 = dt/2.
    pub half_dt: f64,
    /// a8 = dt²/6.
    pub dt2_6: f64,
}

impl Coefficients {
    pub fn of(scheme: Scheme, dt: f64) -> Self {
        match scheme {
            Scheme::Wilson { theta } => {
                let tau = theta * dt;
                let a0 = 6.0 / (tau * tau);
                let a1 = 3.0 / tau;
                Coefficients {
                    mass: [a0, 2.0 * a1, 2.0],
                    damping: [a1, 2.0, tau / 2.0],
                    wilson: WilsonUpdate {
                        lag: a0 / theta,
                        on_v: -2.0 * a1 / theta,
                        on_a: 1.0 - 3.0 / theta,
                        half_dt: dt / 2.0,
                        dt2_6: dt * dt / 6.0,
                    },
                }
            }
            Scheme::Newmark { beta, gamma } => Coefficients {
                mass: [
                    1.0 / (beta * dt * dt),
                    1.0 / (beta * dt),
                    1.0 / (2.0 * beta) - 1.0,
                ],
                damping: [
                    gamma / (beta * dt),
                    gamma / beta - 1.0,
                    dt / 2.0 * (gamma / beta - 2.0),
                ],
                wilson: WilsonUpdate::default(),
            },
        }
    }
}
