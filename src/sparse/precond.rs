//! Preconditioners for conjugate gradients on block-CSR matrices.

use super::block::BlockCsr;
use nalgebra::{DMatrix, DVector, Matrix2};
use std::collections::BTreeMap;

/// A preconditioner for PCG on the extended system.
pub(super) enum Preconditioner {
    /// Inverses of the 2×2 diagonal blocks.
    BlockJacobi(Vec<Matrix2<f64>>),
    /// `(M/scale)⁻¹` exactly: the mass couples basis terms only within small
    /// groups (a random m couples the terms along its own variable), so its
    /// inverse is one small dense inverse per group, per DOF (x, θ), kept
    /// transposed so that each of its rows is contiguous.
    MassGroups {
        groups: [Vec<(Vec<usize>, DMatrix<f64>)>; 2],
        scale: f64,
    },
}

/// Largest group of mass-coupled basis terms inverted densely.
const MAX_MASS_GROUP: usize = 64;

impl Preconditioner {
    pub(super) fn apply(&self, r: &DVector<f64>, z: &mut DVector<f64>) {
        match self {
            Preconditioner::BlockJacobi(blocks) => {
                for (i, m) in blocks.iter().enumerate() {
                    let (a, b) = (r[2 * i], r[2 * i + 1]);
                    z[2 * i] = m[(0, 0)] * a + m[(0, 1)] * b;
                    z[2 * i + 1] = m[(1, 0)] * a + m[(1, 1)] * b;
                }
            }
            Preconditioner::MassGroups { groups, scale } => {
                let mut gathered = [0.0; MAX_MASS_GROUP];
                for (dof, list) in groups.iter().enumerate() {
                    for (members, by_rows) in list {
                        let g = &mut gathered[..members.len()];
                        for (g, &b) in g.iter_mut().zip(members) {
                            *g = r[2 * b + dof];
                        }
                        // row i of the inverse is column i of its transpose
                        let rows = by_rows.as_slice().chunks_exact(members.len());
                        for (row, &a) in rows.zip(members) {
                            let mut sum = 0.0;
                            for (m, g) in row.iter().zip(g.iter()) {
                                sum += m * g;
                            }
                            z[2 * a + dof] = scale * sum;
                        }
                    }
                }
            }
        }
    }

    /// The mass groups of a (block-diagonal in x, θ) mass operator, if the
    /// mass couples any terms at all and every group is small.
    pub(super) fn mass_groups(mass: &BlockCsr, scale: f64) -> Option<Self> {
        let rows = mass.row_start.len() - 1;
        let mut groups: [Vec<(Vec<usize>, DMatrix<f64>)>; 2] = [Vec::new(), Vec::new()];
        let mut coupled = false;
        for (dof, out) in groups.iter_mut().enumerate() {
            // connected components of the scalar mass matrix of this DOF
            let mut component: Vec<usize> = (0..rows).collect();
            fn root(c: &mut [usize], mut i: usize) -> usize {
                while c[i] != i {
                    c[i] = c[c[i]];
                    i = c[i];
                }
                i
            }
            for r in 0..rows {
                for i in mass.row_start[r]..mass.row_start[r + 1] {
                    let b = mass.blocks[i];
                    if b[1] != 0.0 || b[2] != 0.0 {
                        return None; // not block-diagonal in (x, θ)
                    }
                    if b[3 * dof] != 0.0 {
                        let (a, c) = (
                            root(&mut component, r),
                            root(&mut component, mass.cols[i] as usize),
                        );
                        component[a.max(c)] = a.min(c);
                    }
                }
            }
            let mut members: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
            for r in 0..rows {
                let c = root(&mut component, r);
                members.entry(c).or_default().push(r);
            }
            for list in members.into_values() {
                if list.len() > MAX_MASS_GROUP {
                    return None;
                }
                coupled |= list.len() > 1;
                let mut dense = DMatrix::zeros(list.len(), list.len());
                for (i, &r) in list.iter().enumerate() {
                    for k in mass.row_start[r]..mass.row_start[r + 1] {
                        if let Ok(j) = list.binary_search(&(mass.cols[k] as usize)) {
                            dense[(i, j)] = mass.blocks[k][3 * dof];
                        }
                    }
                }
                out.push((list, dense.cholesky()?.inverse().transpose()));
            }
        }
        coupled.then_some(Preconditioner::MassGroups { groups, scale })
    }
}
