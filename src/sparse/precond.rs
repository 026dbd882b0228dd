//! Preconditioners for conjugate gradients on block-CSR matrices.

use super::block::{BlockCsr, TensorFactors};
use super::tensor_modes::ModeOperator;
use nalgebra::{DMatrix, DVector, Matrix2};
use std::collections::BTreeMap;

/// A preconditioner for PCG on the extended system.
pub(super) enum Preconditioner {
    /// Inverses of the 2×2 diagonal blocks.
    BlockJacobi(Vec<Matrix2<f64>>),
    /// `scale·M⁻¹` exactly: the mass couples basis terms only within small
    /// groups (a random m couples the terms along its own variable), so its
    /// inverse is one small dense inverse per group, per DOF (x, θ), kept
    /// transposed so that each of its rows is contiguous.
    MassGroups {
        groups: [Vec<(Vec<usize>, DMatrix<f64>)>; 2],
        scale: f64,
    },
    /// The same inverse on a tensor basis whose mass varies along one
    /// variable per DOF (m along its own, J along its own): one univariate
    /// inverse along that variable, applied factor by factor.
    MassByTensorModes {
        inverse: Box<ModeOperator>,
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
            Preconditioner::MassByTensorModes { inverse, scale } => {
                z.as_mut_slice().fill(0.0);
                inverse.apply(*scale, r, z);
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

    /// `scale·M⁻¹` factor by factor, when the mass is diagonal in (x, θ)
    /// and each DOF's mass varies along at most one variable: then
    /// `M_d = ⊗ … (Σ_t B_t[d][d]·T_t along v_d) …` and its inverse is one
    /// (radix × radix) inverse along v_d.
    pub(super) fn mass_by_modes(
        factors: &TensorFactors,
        mass: &[(usize, Matrix2<f64>)],
        scale: f64,
    ) -> Option<Self> {
        let n = factors.radix;
        let mut tables = Vec::new();
        let mut patterns = vec![Vec::new()];
        let mut terms = vec![(0, Matrix2::zeros())];
        for d in 0..2 {
            let mut along: Option<usize> = None;
            let mut m_d = DMatrix::<f64>::zeros(n, n);
            for (pattern, block) in mass {
                if block[(0, 1)] != 0.0 || block[(1, 0)] != 0.0 {
                    return None;
                }
                let b = block[(d, d)];
                if b == 0.0 {
                    continue;
                }
                match factors.patterns[*pattern].as_slice() {
                    [] => m_d += DMatrix::identity(n, n) * b,
                    &[(v, t)] if along.is_none_or(|a| a == v) => {
                        along = Some(v);
                        m_d += DMatrix::from_row_slice(n, n, &factors.tables[t]) * b;
                    }
                    _ => return None,
                }
            }
            match along {
                // a DOF without mass is left to the block-Jacobi error path
                None if m_d[(0, 0)].partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) => {
                    return None;
                }
                None => terms[0].1[(d, d)] = 1.0 / m_d[(0, 0)],
                Some(v) => {
                    let inverse = m_d.cholesky()?.inverse();
                    tables.push(inverse.transpose().as_slice().to_vec());
                    patterns.push(vec![(v, tables.len() - 1)]);
                    let mut unit = Matrix2::zeros();
                    unit[(d, d)] = 1.0;
                    terms.push((patterns.len() - 1, unit));
                }
            }
        }
        if tables.is_empty() {
            return None; // a constant mass: block Jacobi is already exact
        }
        terms.retain(|(p, b)| *p != 0 || *b != Matrix2::zeros());
        let inverse = TensorFactors {
            radix: n,
            modes: factors.modes,
            tables,
            patterns,
        };
        Some(Preconditioner::MassByTensorModes {
            inverse: Box::new(ModeOperator::new(&inverse, &terms)),
            scale,
        })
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

#[cfg(test)]
mod tests {
    use super::super::block::KroneckerSystem;
    use super::*;

    /// A mass varying along mode 0 in x and along mode 1 in θ (radix 3,
    /// two modes): its inverse factor by factor equals the group-by-group
    /// dense inverse; a mass varying along two modes in one DOF is not
    /// taken, nor one without mass in a DOF.
    #[test]
    fn mass_inverse_by_modes_equals_the_group_inverse() {
        // symmetric tables, small next to the constant term
        let table = |s: f64| vec![0.0, s, 0.0, s, 0.0, 1.4 * s, 0.0, 1.4 * s, 0.0];
        let factors = TensorFactors {
            radix: 3,
            modes: 2,
            tables: vec![table(0.3), table(0.5)],
            patterns: vec![vec![], vec![(0, 0)], vec![(1, 1)]],
        };
        let mass = vec![
            (0, Matrix2::new(2.0, 0.0, 0.0, 3.0)),
            (1, Matrix2::new(0.4, 0.0, 0.0, 0.0)),
            (2, Matrix2::new(0.0, 0.0, 0.0, 0.7)),
        ];
        let system = KroneckerSystem {
            rows: 9,
            patterns: (0..3).map(|p| factors.expand(p)).collect(),
            mass: mass.clone(),
            damping: Vec::new(),
            stiffness: Vec::new(),
            factors: Some(factors.clone()),
        };
        let csr = BlockCsr::new(&system, &system.mass);
        let groups = Preconditioner::mass_groups(&csr, 0.5).expect("coupled groups");
        let modes = Preconditioner::mass_by_modes(&factors, &mass, 0.5).expect("one mode a DOF");
        assert!(matches!(modes, Preconditioner::MassByTensorModes { .. }));
        let r = DVector::from_fn(18, |i, _| ((i * 13) % 7) as f64 - 2.5);
        let (mut a, mut b) = (DVector::from_element(18, 9.0), DVector::zeros(18));
        groups.apply(&r, &mut a);
        modes.apply(&r, &mut b);
        assert!((&a - &b).amax() < 1e-14 * a.amax(), "{a} {b}");
        // and it is the inverse: z = scale·M⁻¹r, so M·z = scale·r
        let m = system.dense(&mass);
        assert!((&m * &b - &r * 0.5).amax() < 1e-13 * r.amax());
        // x varying along both modes: left to the groups
        let both = vec![mass[0], mass[1], (2, Matrix2::new(0.1, 0.0, 0.0, 0.7))];
        assert!(Preconditioner::mass_by_modes(&factors, &both, 0.5).is_none());
        // a DOF without mass: no inverse (not an infinite one)
        let massless = vec![(0, Matrix2::new(2.0, 0.0, 0.0, 0.0)), mass[1]];
        assert!(Preconditioner::mass_by_modes(&factors, &massless, 0.5).is_none());
    }
}
