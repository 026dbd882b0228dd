//! The generalized load on the car (docs/model.md §4): the lateral force
//! on x and the moment on θ at every time step, the one shape every
//! integrator, expansion and Monte Carlo path takes its load in.

/// Generalized force on x (N) and moment on θ (N·m), one of each per step.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GeneralizedLoad {
    pub force_x: Vec<f64>,
    pub moment: Vec<f64>,
}

impl GeneralizedLoad {
    /// An empty load with room for `steps` steps.
    pub fn with_capacity(steps: usize) -> Self {
        GeneralizedLoad {
            force_x: Vec::with_capacity(steps),
            moment: Vec::with_capacity(steps),
        }
    }

    /// No load over `steps` steps.
    pub fn zeros(steps: usize) -> Self {
        GeneralizedLoad {
            force_x: vec![0.0; steps],
            moment: vec![0.0; steps],
        }
    }

    /// Appends one step's `[force_x, moment]`.
    pub fn push(&mut self, [force_x, moment]: [f64; 2]) {
        self.force_x.push(force_x);
        self.moment.push(moment);
    }

    /// `[force_x, moment]` at step n.
    pub fn at(&self, n: usize) -> [f64; 2] {
        [self.force_x[n], self.moment[n]]
    }

    /// Steps the load covers.
    pub fn steps(&self) -> usize {
        self.force_x.len()
    }

    #[cfg(test)]
    /// The load scaled by `factor` (a linear law's force at another stiffness).
    pub(crate) fn scaled(&self, factor: f64) -> Self {
        GeneralizedLoad {
            force_x: self.force_x.iter().map(|f| f * factor).collect(),
            moment: self.moment.iter().map(|m| m * factor).collect(),
        }
    }

    /// Adds `weight ×` another load of the same length, step by step.
    pub fn add_scaled(&mut self, weight: f64, other: &GeneralizedLoad) {
        for (out, f) in self.force_x.iter_mut().zip(&other.force_x) {
            *out += weight * f;
        }
        for (out, m) in self.moment.iter_mut().zip(&other.moment) {
            *out += weight * m;
        }
    }

    #[cfg(test)]
    /// The first `steps` steps.
    pub(crate) fn prefix(&self, steps: usize) -> Self {
        GeneralizedLoad {
            force_x: self.force_x[..steps].to_vec(),
            moment: self.moment[..steps].to_vec(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_load_keeps_its_steps_in_order_and_adds_linearly() {
        let mut a = GeneralizedLoad::with_capacity(2);
        a.push([1.0, -2.0]);
        a.push([3.0, 4.0]);
        assert_eq!((a.steps(), a.at(1)), (2, [3.0, 4.0]));
        let mut b = GeneralizedLoad::zeros(2);
        b.add_scaled(0.5, &a);
        b.add_scaled(0.5, &a);
        assert_eq!(b, a);
        assert_eq!(a.scaled(-1.0).at(0), [-1.0, 2.0]);
        assert_eq!(a.prefix(1).at(0), [1.0, -2.0]);
    }
}
