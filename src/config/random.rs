//! `random.*`: each parameter's distribution and CV, keyed by the names of
//! `config::parameter`'s table.

use super::parameter::{Enters, PARAMETER_NAMES, PARAMETERS, Parameter};
use serde::{Deserialize, Serialize};
use std::fmt;

/// Probability distribution of a random car parameter (docs/model.md §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Distribution {
    /// `p = p̄ + σ·ξ`, ξ ~ N(0,1), Hermite basis.
    #[default]
    Normal,
    /// `p = p̄ + √3·σ·ξ`, ξ ~ U(−1,1), Legendre basis.
    Uniform,
    /// `p = p̄ − σ + σ·ξ`, ξ ~ Exp(1), Laguerre basis.
    Exponential,
}

impl Distribution {
    /// Largest coefficient of variation for which every draw stays physical
    /// (normal: p ≤ 0 lies more than 4 SD below the mean).
    pub(crate) fn max_cv(self) -> f64 {
        match self {
            Distribution::Normal => 0.25,
            Distribution::Uniform => 1.0 / 3f64.sqrt(),
            Distribution::Exponential => 1.0,
        }
    }
}

/// One parameter's randomness; `cv = 0` means deterministic.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct RandomParam {
    pub dist: Distribution,
    /// Coefficient of variation σ/p̄.
    pub cv: f64,
}

/// `random.*`: every parameter's randomness, written in the scenario as an
/// object keyed by the parameter names of `config::parameter`.
#[derive(Debug, Clone, PartialEq)]
pub struct RandomConfig(pub [RandomParam; PARAMETERS]);

impl Default for RandomConfig {
    fn default() -> Self {
        RandomConfig(Parameter::ALL.map(|p| RandomParam {
            dist: Distribution::Normal,
            cv: p.default_cv(),
        }))
    }
}

impl Serialize for RandomConfig {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut map = s.serialize_map(Some(PARAMETERS))?;
        for p in Parameter::ALL {
            map.serialize_entry(p.name(), &self.0[p.index()])?;
        }
        map.end()
    }
}

/// A key of `random.*`: a parameter's name (an unknown one is refused
/// while the key is read, so the error's path names it).
struct ParameterKey(Parameter);

impl<'de> Deserialize<'de> for ParameterKey {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        Parameter::named(&name)
            .map(ParameterKey)
            .ok_or_else(|| serde::de::Error::unknown_field(&name, &PARAMETER_NAMES))
    }
}

impl<'de> Deserialize<'de> for RandomConfig {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl<'de> serde::de::Visitor<'de> for Visitor {
            type Value = RandomConfig;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("an object of random parameters")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                mut map: A,
            ) -> Result<RandomConfig, A::Error> {
                let mut out = RandomConfig::default();
                let mut seen = [false; PARAMETERS];
                while let Some(ParameterKey(p)) = map.next_key()? {
                    if std::mem::replace(&mut seen[p.index()], true) {
                        return Err(serde::de::Error::duplicate_field(p.name()));
                    }
                    out.0[p.index()] = map.next_value()?;
                }
                Ok(out)
            }
        }
        d.deserialize_map(Visitor)
    }
}

impl RandomConfig {
    /// One parameter's randomness.
    pub fn of(&self, p: Parameter) -> &RandomParam {
        &self.0[p.index()]
    }

    /// One parameter's randomness, to change.
    pub(crate) fn of_mut(&mut self, p: Parameter) -> &mut RandomParam {
        &mut self.0[p.index()]
    }

    /// Whether a parameter of the shoe law is random (the excitation depends on ξ).
    pub fn shoe_is_random(&self) -> bool {
        Parameter::ALL
            .iter()
            .any(|&p| p.enters() == Enters::ShoeLaw && self.of(p).cv > 0.0)
    }
}
