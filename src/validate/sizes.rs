//! How big an expansion is, without building it: the sizes validation and
//! the memory footprint check before anything runs (a leaf: it knows only
//! the kind of basis).

use crate::config::BasisKind;

/// Most deterministic runs a collocation (tensor Gauss rule) may take.
pub const MAX_COLLOCATION_NODES: usize = 4096;

/// Number of terms of a basis without building it (saturating).
pub fn basis_size(variables: usize, order: usize, kind: BasisKind) -> usize {
    match kind {
        BasisKind::Tensor => tensor_points(variables, order + 1),
        BasisKind::Total => {
            // C(variables + order, order)
            let mut c: u128 = 1;
            for i in 1..=order as u128 {
                c = c * (variables as u128 + i) / i;
            }
            usize::try_from(c).unwrap_or(usize::MAX)
        }
    }
}

/// Deterministic runs of a tensor collocation at `order` (saturating): a
/// tensor rule of order + 1 points per variable, as many as the tensor
/// basis has terms.
pub fn collocation_nodes(variables: usize, order: usize) -> usize {
    tensor_points(variables, order + 1)
}

/// `per_variable^variables`, saturating.
fn tensor_points(variables: usize, per_variable: usize) -> usize {
    (0..variables).fold(1usize, |n, _| n.saturating_mul(per_variable))
}
