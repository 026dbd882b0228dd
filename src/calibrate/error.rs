//! What can stop a calibration.

use crate::stochastic::StochasticError;

#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error(
        "the scenario has no random parameter to calibrate: give one or more a spread, e.g. \
         --set random.k.cv=0.1"
    )]
    NothingRandom,
    #[error(
        "the measured ride has no {0} axis (measured.axis): set measured.axis to the meter's \
         lateral axis"
    )]
    NoAxis(&'static str),
    #[error(
        "the ride window holds {0} measured samples after the lag's margin and \
         calibration.stride; a calibration needs 20 or more: lower calibration.stride or widen \
         ride.window"
    )]
    TooFewSamples(usize),
    #[error(transparent)]
    Stochastic(#[from] StochasticError),
    #[error("the re-centred scenario is refused: {0}")]
    Recentred(String),
}
