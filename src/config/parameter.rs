//! The parameters that may be random, by name: what each is called in a
//! scenario, what it is part of, and what an inadmissible value breaks.
//!
//! This table is the one place a new random parameter is declared. The
//! physics reads parameters by name (`model::car::car_matrices` for the car's
//! M, C, K; `Model::load_at` for the shoe law) and the stochastic layer
//! projects whatever depends on them, so nothing there counts positions.

/// How many parameters may be random.
pub const PARAMETERS: usize = 8;

/// A parameter that may be random.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Parameter {
    /// Car mass m (kg).
    Mass,
    /// Car moment of inertia J (kg·m²).
    Inertia,
    /// Shoe stiffness k (N/m) in the car's matrices.
    Stiffness,
    /// Shoe damping c (N·s/m).
    Damping,
    /// Distance l1 from the centroid up to the upper shoes (m).
    UpperArm,
    /// Distance l2 from the centroid down to the lower shoes (m).
    LowerArm,
    /// Rubber modulus of the shoe's roller (Pa): enters the shoe law.
    ShoeModulus,
    /// Spring stiffness of the shoe (N/m): enters the shoe law.
    ShoeSpring,
}

/// Where a parameter acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Enters {
    /// The car's mass, damping or stiffness matrix.
    CarMatrices,
    /// The shoe force law, and so the excitation.
    ShoeLaw,
}

/// A parameter's row of the table.
struct Row {
    name: &'static str,
    paths: [&'static str; 2],
    enters: Enters,
    default_cv: f64,
    breaks: Option<(&'static str, bool)>,
}

macro_rules! row {
    ($name:literal, $enters:ident, $cv:expr, $breaks:expr) => {
        Row {
            name: $name,
            paths: [
                concat!("random.", $name, ".dist"),
                concat!("random.", $name, ".cv"),
            ],
            enters: Enters::$enters,
            default_cv: $cv,
            breaks: $breaks,
        }
    };
}

const NOT_DEFINITE: Option<(&str, bool)> = Some(("a mass that is not positive definite", false));

/// In [`Parameter::ALL`] order: the scenario name (`random.<name>`), where
/// it acts, its default CV (the paper's case: the lever arms at 0.05), and
/// what a non-positive value at a quadrature node breaks (and whether zero
/// is still admissible; none for the lever arms: K(l1, l2) is
/// semi-definite for any arms).
const TABLE: [Row; PARAMETERS] = [
    row!("m", CarMatrices, 0.0, NOT_DEFINITE),
    row!("J", CarMatrices, 0.0, NOT_DEFINITE),
    row!(
        "k",
        CarMatrices,
        0.0,
        Some(("a stiffness that is not positive definite", false))
    ),
    row!("c", CarMatrices, 0.0, Some(("a negative damping", true))),
    row!("l1", CarMatrices, 0.05, None),
    row!("l2", CarMatrices, 0.05, None),
    row!(
        "shoe_E",
        ShoeLaw,
        0.0,
        Some(("a non-positive rubber modulus at a quadrature node", false))
    ),
    row!(
        "shoe_k",
        ShoeLaw,
        0.0,
        Some(("a non-positive shoe stiffness at a quadrature node", false))
    ),
];

impl Parameter {
    /// Every parameter, in the order used everywhere (random-variable
    /// numbering, multi-index positions, `random.*` in the scenario).
    pub(crate) const ALL: [Parameter; PARAMETERS] = [
        Parameter::Mass,
        Parameter::Inertia,
        Parameter::Stiffness,
        Parameter::Damping,
        Parameter::UpperArm,
        Parameter::LowerArm,
        Parameter::ShoeModulus,
        Parameter::ShoeSpring,
    ];

    /// Its name in the scenario (`random.<name>.cv`) and in outputs.
    pub const fn name(self) -> &'static str {
        TABLE[self as usize].name
    }

    /// The scenario paths of its distribution and CV.
    pub const fn paths(self) -> [&'static str; 2] {
        TABLE[self as usize].paths
    }

    /// Its position in `Parameter::ALL` and in value arrays.
    pub const fn index(self) -> usize {
        self as usize
    }

    pub(crate) const fn enters(self) -> Enters {
        TABLE[self as usize].enters
    }

    /// The CV of the paper's case.
    pub(crate) const fn default_cv(self) -> f64 {
        TABLE[self as usize].default_cv
    }

    /// What a non-positive value at a quadrature node breaks, and whether
    /// zero is still admissible; `None` when any value is.
    pub(crate) const fn admissibility(self) -> Option<(&'static str, bool)> {
        TABLE[self as usize].breaks
    }

    /// The parameter of a scenario name.
    pub fn named(name: &str) -> Option<Parameter> {
        Parameter::ALL.into_iter().find(|p| p.name() == name)
    }
}

/// The names of `Parameter::ALL`, in order.
pub const PARAMETER_NAMES: [&str; PARAMETERS] = {
    let mut names = [""; PARAMETERS];
    let mut i = 0;
    while i < PARAMETERS {
        names[i] = TABLE[i].name;
        i += 1;
    }
    names
};

/// One value per parameter, indexed by [`Parameter::index`].
pub type ParameterValues = [f64; PARAMETERS];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_is_in_order_and_names_are_unique() {
        for (i, p) in Parameter::ALL.iter().enumerate() {
            assert_eq!(p.index(), i);
        }
        let mut names = PARAMETER_NAMES.to_vec();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), PARAMETERS);
        assert_eq!(Parameter::ShoeModulus.name(), "shoe_E");
    }
}
