//! Proofs, before a run, that the expansion's systems are solvable: the
//! Galerkin mass positive definite, damping and stiffness semi-definite,
//! and the shoe law physical at every quadrature node it is evaluated at.
//!
//! For a parameter that enters M, C or K affinely, the Galerkin matrix of
//! ξ_i in an orthonormal basis of degree ≤ p in ξ_i is the Jacobi matrix
//! of the family, whose eigenvalues are the nodes of its (p + 1)-point Gauss
//! rule (and a total-degree basis is a subspace of the tensor one, so its
//! eigenvalues lie between the same nodes). The Galerkin mass is therefore
//! positive definite exactly when the parameter is positive at the extreme
//! node; collocation and the projected shoe load use the same nodes.
//! l1 and l2 need no check: K(l1, l2) is semi-definite for any lever arms
//! (det K = 4k²(l1 + l2)²).

use crate::config::{ConfigError, Scenario, value_name};
use crate::stochastic::basis::random_variables;
use crate::text::num;

/// Error unless every random parameter stays admissible at the extreme
/// node of the (order + 1)-point rule of its family.
pub(crate) fn definite_at(scenario: &Scenario, order: usize) -> Result<(), ConfigError> {
    for v in random_variables(scenario) {
        let Some((what, zero_ok)) = v.parameter.admissibility() else {
            continue;
        };
        let rule = v.family.gauss(order + 1);
        let lowest = rule.nodes.iter().copied().fold(f64::INFINITY, f64::min);
        let value = v.value(lowest);
        if value > 0.0 || (zero_ok && value == 0.0) {
            continue;
        }
        let name = v.parameter.name();
        let cv = v.sd / v.mean;
        let dist = value_name(&scenario.random.of(v.parameter).dist);
        // p = p̄·(1 + cv·s·(x − E[ξ])), s = 1 (normal, exponential) or √3 (uniform)
        let spread = v.scale / v.sd;
        let reach = (lowest - v.family.mean()).abs() * spread;
        let order_path = match scenario.pce.order {
            crate::config::PceOrder::Fixed(_) => format!("pce.order = {order}"),
            crate::config::PceOrder::Auto => format!("pce.order = auto (starting at {order})"),
        };
        return Err(ConfigError::Range {
            path: format!("random.{name}.cv"),
            value: num(cv),
            requirement: format!(
                "with {order_path} this {dist} parameter gives {what}: the extreme {} node \
                 {}·{} ≥ 1; lower the CV or the order, or use a uniform distribution",
                v.family.name(),
                num((reach * 100.0).round() / 100.0),
                num(cv)
            ),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stochastic::basis::Family;

    fn check(sets: &[String]) -> Result<(), String> {
        let s = Scenario::default()
            .with_overrides(sets)
            .map_err(|e| e.to_string())?;
        s.validate().map(drop).map_err(|e| e.to_string())
    }

    /// At the boundary of each family: just inside passes, just outside is
    /// refused, naming the CV path and the order.
    #[test]
    fn the_mass_check_sits_exactly_at_the_extreme_node() {
        for (dist, order) in [
            ("normal", 10usize),
            ("normal", 3),
            ("uniform", 4),
            ("exponential", 4),
        ] {
            let family = Family::of(match dist {
                "normal" => crate::config::Distribution::Normal,
                "uniform" => crate::config::Distribution::Uniform,
                _ => crate::config::Distribution::Exponential,
            });
            let rule = family.gauss(order + 1);
            let lowest = rule.nodes.iter().copied().fold(f64::INFINITY, f64::min);
            // p̄(1 + cv·s·(x − E ξ)) = 0 at the boundary
            let spread = if dist == "uniform" { 3f64.sqrt() } else { 1.0 };
            let boundary = 1.0 / ((lowest - family.mean()).abs() * spread);
            let max_cv = crate::config::Distribution::Normal.max_cv();
            let sets = |cv: f64| {
                vec![
                    format!("random.m.dist={dist}"),
                    format!("random.m.cv={cv}"),
                    format!("pce.order={order}"),
                ]
            };
            let limit = match dist {
                "normal" => max_cv,
                "uniform" => 1.0 / 3f64.sqrt(),
                _ => 1.0,
            };
            if boundary < limit {
                check(&sets(boundary * 0.999)).unwrap();
                let e = check(&sets(boundary * 1.001)).unwrap_err();
                assert!(
                    e.contains("random.m.cv") && e.contains("not positive definite"),
                    "{dist} {order}: {e}"
                );
                assert!(e.contains(&format!("pce.order = {order}")), "{e}");
            } else {
                // the family's own CV limit is stricter: the mass is always definite
                check(&sets(limit * 0.999)).unwrap();
            }
        }
        let e = check(&["random.m.cv=0.24".into(), "pce.order=10".into()]).unwrap_err();
        assert!(e.contains("5.19·0.24 ≥ 1"), "{e}");
    }
}
