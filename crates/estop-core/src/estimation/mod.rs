//! State estimation: the Kalman filter for the lateral velocity the path controller needs
//! (section 4: "Knowledge of the vehicle's lateral velocity state was generated using a linear
//! Kalman filter").
//!
//! * [`matrix_exponential`]: a fixed-size matrix exponential (scaling and squaring with a
//!   [6/6] Padé approximant) and the exact zero-order-hold / Van Loan discretisation built on it;
//! * [`lateral_velocity`]: the filter itself;
//! * [`friction`]: an online interval on the road's friction coefficient from the forces the
//!   accelerometer and the yaw rate show and Fiala's tyre;
//! * [`dead_reckoning`]: a pose carried forward along a constant-turn-rate arc (a pose sampled
//!   slower than the control loop, brought to the control time).

pub mod dead_reckoning;
pub mod friction;
pub mod lateral_velocity;
pub mod matrix_exponential;

pub use friction::{FrictionEstimate, FrictionEstimator, FrictionEstimatorConfig, FrictionReading};
pub use lateral_velocity::{
    Discretization, FilterFault, Innovation, KalmanConfig, LateralVelocityFilter,
};
pub use matrix_exponential::{ExpmError, expm};
