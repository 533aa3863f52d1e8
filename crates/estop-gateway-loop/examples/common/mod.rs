//! What the gateway-loop examples share: the tracking law and braking profile from the command
//! line (arguments 3 and 4), and the realistic campaign they run, with the INS's 1 cm position
//! noise on the paper's heading and yaw-rate noise.

use std::error::Error;
use std::sync::Arc;

use estop_core::Vehicle;
use estop_core::control::Law;
use estop_core::planning::Profile;
use estop_core::sim::{Draws, MonteCarlo, PlantParameters, Realistic, SensorNoise, StopLoop};
use estop_supervisor::supervisor::Settings;

/// `settings` with the law (`args[3]`) and the profile (`args[4]`) when given.
pub fn with_law_and_profile(
    mut settings: Settings,
    args: &[String],
) -> Result<Settings, Box<dyn Error>> {
    if let Some(law) = args.get(3) {
        settings.control.law = law.parse::<Law>()?;
    }
    if let Some(profile) = args.get(4) {
        settings.plan_options.profile = profile.parse::<Profile>()?;
    }
    Ok(settings)
}

/// The INS's noise: 1 cm of position on top of the paper's heading and yaw-rate noise.
pub fn ins_noise() -> SensorNoise {
    SensorNoise {
        position: 0.01,
        ..SensorNoise::PAPER
    }
}

/// The realistic campaign (seed 1) of `stop_loop`: the MKZ with the drive-by-wire actuators,
/// realistic draws, [`ins_noise`].
pub fn realistic_campaign(stop_loop: Arc<dyn StopLoop>) -> Result<MonteCarlo, Box<dyn Error>> {
    Ok(MonteCarlo::with_loop(
        stop_loop,
        PlantParameters::dbw(Vehicle::mkz()),
        ins_noise(),
        1,
    )?
    .with_draws(Draws::Realistic(Realistic::default()))?)
}
