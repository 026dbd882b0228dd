//! Polynomials in the centred standard variables η = ξ − E[ξ], and 2×2
//! matrices of them: the algebra in which the car's matrices are expanded
//! before Galerkin projection (docs/model.md §5).

use nalgebra::Matrix2;
use std::collections::BTreeMap;

/// A polynomial in the centred variables η: exponent vector → coefficient.
#[derive(Debug, Clone, PartialEq, Default)]
pub(crate) struct Poly(pub BTreeMap<Vec<u8>, f64>);

impl Poly {
    pub fn constant(c: f64, dims: usize) -> Self {
        Poly(BTreeMap::from([(vec![0; dims], c)]))
    }

    /// `c + s·η_i`.
    pub(crate) fn affine(c: f64, s: f64, i: usize, dims: usize) -> Self {
        let mut p = Self::constant(c, dims);
        let mut e = vec![0; dims];
        e[i] = 1;
        p.0.insert(e, s);
        p
    }

    pub fn add(&self, other: &Poly) -> Poly {
        let mut out = self.clone();
        for (e, c) in &other.0 {
            *out.0.entry(e.clone()).or_insert(0.0) += c;
        }
        out
    }

    pub fn scale(&self, s: f64) -> Poly {
        Poly(self.0.iter().map(|(e, c)| (e.clone(), c * s)).collect())
    }

    pub(crate) fn mul(&self, other: &Poly) -> Poly {
        let mut out = BTreeMap::new();
        for (ea, ca) in &self.0 {
            for (eb, cb) in &other.0 {
                let e: Vec<u8> = ea.iter().zip(eb).map(|(a, b)| a + b).collect();
                *out.entry(e).or_insert(0.0) += ca * cb;
            }
        }
        Poly(out)
    }

    /// Keep the terms of total degree ≤ `degree` (the Taylor polynomial at η = 0).
    pub fn truncate(&self, degree: u8) -> Poly {
        Poly(
            self.0
                .iter()
                .filter(|(e, _)| e.iter().sum::<u8>() <= degree)
                .map(|(e, c)| (e.clone(), *c))
                .collect(),
        )
    }
}

/// A symmetric 2×2 matrix whose entries are polynomials in η.
#[derive(Debug, Clone)]
pub(crate) struct PolyMatrix(pub [[Poly; 2]; 2]);

impl PolyMatrix {
    /// Separable terms: monomial exponent → constant 2×2 block.
    pub fn terms(&self) -> BTreeMap<Vec<u8>, Matrix2<f64>> {
        let mut out: BTreeMap<Vec<u8>, Matrix2<f64>> = BTreeMap::new();
        for (i, row) in self.0.iter().enumerate() {
            for (j, p) in row.iter().enumerate() {
                for (e, c) in &p.0 {
                    if *c != 0.0 {
                        out.entry(e.clone()).or_insert_with(Matrix2::zeros)[(i, j)] += c;
                    }
                }
            }
        }
        out
    }

    pub fn truncate(&self, degree: u8) -> Self {
        PolyMatrix(self.0.clone().map(|row| row.map(|p| p.truncate(degree))))
    }
}

/// Polynomials are a ring for the car's matrices (`model::car::car_matrices`).
impl crate::model::car::Ring for Poly {
    fn zero() -> Self {
        Poly::default()
    }
    fn add(&self, other: &Self) -> Self {
        Poly::add(self, other)
    }
    fn mul(&self, other: &Self) -> Self {
        Poly::mul(self, other)
    }
    fn scale(&self, s: f64) -> Self {
        Poly::scale(self, s)
    }
}
