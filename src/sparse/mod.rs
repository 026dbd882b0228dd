//! Sparse linear algebra for second-order systems whose matrices are sums
//! of Kronecker products `Σ_e G_e ⊗ B_e` (sparse scalar patterns G_e, 2×2
//! blocks B_e): block-CSR storage, preconditioners, and an implementation
//! of `integrate::Operators` solved by PCG. Knows nothing of elevators or
//! polynomial chaos; the Galerkin projection (`stochastic::galerkin`)
//! produces such systems.

mod block;
mod precond;
mod structured;
mod tensor_modes;
pub(crate) mod vector;

pub use block::{BlockCsr, KroneckerSystem, TensorFactors};
pub use structured::{DENSE_MAX_DOFS, Structured};
pub use tensor_modes::ModeOperator;
