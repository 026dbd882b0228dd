//! Writes `samples/ride.csv`: the synthetic meter record that goes with
//! `samples/survey.csv` (docs/measured.md). Run from the repository root:
//!
//!     cargo run --release --example synthetic_ride
//!
//! The car is the default one with k = 8 400 N/m and c = 96 N·s/m (its
//! datasheet says 7 500 and 120), riding the survey's rail at 8 m/s; the
//! meter samples at 512 Hz, starts 3 s before the car reaches the first
//! surveyed height, and has 4 mm/s² of noise on every axis.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let text = elevib::measured::synthetic::sample_ride_csv(&std::fs::read_to_string(
        "samples/survey.csv",
    )?)?;
    std::fs::write("samples/ride.csv", text)?;
    println!("wrote samples/ride.csv");
    Ok(())
}
