//! The lowest friction utilisation any speed profile can reach along a path while stopping by
//! its end, and the highest entry speed from which a stop stays inside the friction circle.
//!
//! For a utilisation u, braking as hard as the circles (and the brakes) allow at every point is
//! the profile that sheds speed fastest: with b = v², the circles bound the deceleration A at
//! (s, b) to an interval whose top A⁺(s, b) falls as b rises (more lateral demand leaves less
//! for braking), so any profile meeting the circles stays above the one that brakes at A⁺
//! (comparison of b′ = −2A). Hence u is reachable exactly when that forward pass comes to rest
//! within the path, and the bound is the smallest such u, found by bisection. Each axle is
//! [`AxleCircle`] (brake share, static lateral split, longitudinal load transfer), the point
//! mass the circle |a| ≤ u μ g; both passes stop at the brake limit
//! ([`Vehicle::max_deceleration`]) and never accelerate.
//!
//! The computation shares nothing with the optimal profile's programs, so that it can check
//! them. Its path is the geometry of a trajectory through the waypoints: by default the
//! constant plan's (eq. 11, 13, 14 from the trigger with zero acceleration), which does not
//! depend on the speed (its knot times scale as 1/v₀). Trajectories with other knot times pass
//! the same waypoints on slightly different curves, and a plan may come in a little below this
//! bound when its own curve is gentler; [`utilization_bound_on`] gives the bound on any given
//! trajectory's own path.
//!
//! Resolution: the path is sampled at 64 points per trajectory segment and the pass runs on a
//! uniform arc-length grid of [`BOUND_SPACING`] (explicit Euler in b, the lateral demand of each
//! interval taken at the larger curvature of its ends); the bisection stops at a relative width
//! of [`BOUND_TOLERANCE`].

use super::MAX_SPEED;
use super::friction::{AxleCircle, check_mu};
use super::optimal::path::PathGrid;
use super::stop::{Profile, StopOptions, plan_stop};
use super::trajectory::Trajectory;
use super::waypoints::Waypoints;
use crate::GRAVITY;
use crate::error::{Domain, Error, Result};
use crate::vehicle::Vehicle;

/// Grid spacing of the forward pass, m.
pub const BOUND_SPACING: f64 = 0.05;
/// Relative width at which the bisection on the utilisation stops.
pub const BOUND_TOLERANCE: f64 = 1e-6;
/// Samples per trajectory segment of the bound's path.
const PATH_SAMPLES: usize = 64;
/// Most grid intervals of the forward pass (a 1 km path at 0.05 m).
const MAX_INTERVALS: usize = 20_000;
/// Largest utilisation the bisection looks at: beyond it the path is hopeless anyway.
const MAX_UTILIZATION: f64 = 100.0;
/// Lowest entry speed [`max_entry_speed`] considers, m/s.
pub const MIN_ENTRY_SPEED: f64 = 0.5;
/// Resolution of [`max_entry_speed`], m/s.
pub const ENTRY_SPEED_TOLERANCE: f64 = 1e-3;

/// The utilisation bound of a stop along a path.
#[derive(Debug, Clone, PartialEq)]
pub struct UtilizationBound {
    /// Lowest peak utilisation of the worse axle (loaded, brake split) any profile reaches;
    /// infinite if the brakes cannot stop the vehicle within the path at all.
    pub axle: f64,
    /// The same for the point mass, |a| / (μ g).
    pub point_mass: f64,
    /// Grid spacing of the pass, m.
    pub spacing: f64,
    /// Signed path curvature at the grid nodes, 1/m (the path the bound is for).
    pub curvature: Vec<f64>,
}

impl UtilizationBound {
    /// Path length, m.
    pub fn length(&self) -> f64 {
        self.spacing * self.curvature.len().saturating_sub(1) as f64
    }
}

/// Which circle a pass uses.
#[derive(Debug, Clone, Copy)]
enum Model<'a> {
    Axles(&'a [AxleCircle; 2]),
    PointMass,
}

/// The interval of decelerations A ≥ 0 (m/s²) that keep `circle` at or below utilisation u
/// with lateral acceleration `lateral`: the solutions of
/// (σA)² + (β a_y)² ≤ (u μ (g β − τ A))² with g β − τ A ≥ 0, an interval because the circle's
/// constraint is convex in A.
fn axle_interval(circle: &AxleCircle, u: f64, mu: f64, lateral: f64) -> Option<(f64, f64)> {
    let c = u * mu;
    let (sigma, beta, tau) = (circle.brake_share, circle.load_share, circle.transfer);
    let g_beta = GRAVITY * beta;
    let q2 = sigma * sigma - c * c * tau * tau;
    let q1 = 2.0 * c * c * g_beta * tau;
    let q0 = beta * beta * lateral * lateral - c * c * g_beta * g_beta;
    // The normal load must stay positive: A ≤ gβ/τ when braking unloads the axle.
    let load_limit = if tau > 0.0 {
        g_beta / tau
    } else {
        f64::INFINITY
    };
    let (lo, hi) = if q2.abs() < 1e-12 {
        if q1 > 0.0 {
            (0.0, -q0 / q1)
        } else if q1 < 0.0 {
            (-q0 / q1, f64::INFINITY)
        } else if q0 <= 0.0 {
            (0.0, f64::INFINITY)
        } else {
            return None;
        }
    } else {
        let disc = q1 * q1 - 4.0 * q2 * q0;
        if q2 > 0.0 {
            if disc < 0.0 {
                return None;
            }
            let root = disc.sqrt();
            // Cancellation-free roots of q2 A² + q1 A + q0.
            let q = -0.5 * (q1 + q1.signum() * root);
            let (r1, r2) = if q == 0.0 {
                (0.0, 0.0)
            } else {
                let (a, b) = (q / q2, q0 / q);
                (a.min(b), a.max(b))
            };
            (r1, r2)
        } else {
            // q2 < 0: f ≤ 0 outside the roots; with the load condition only the branch at
            // small A is the circle's (the other has a negative normal load).
            if disc < 0.0 {
                (0.0, f64::INFINITY)
            } else {
                let root = disc.sqrt();
                let r1 = (-q1 + root) / (2.0 * q2);
                let r2 = (-q1 - root) / (2.0 * q2);
                let (small, large) = (r1.min(r2), r1.max(r2));
                if small >= 0.0 {
                    (0.0, small)
                } else {
                    (large.max(0.0), f64::INFINITY)
                }
            }
        }
    };
    let lo = lo.max(0.0);
    let hi = hi.min(load_limit);
    (lo <= hi).then_some((lo, hi))
}

/// The largest deceleration within the circles at utilisation u, the brakes' `a_max` and
/// no throttle; None if none is.
fn max_braking(model: Model<'_>, u: f64, mu: f64, lateral: f64, a_max: f64) -> Option<f64> {
    match model {
        Model::PointMass => {
            let r = u * mu * GRAVITY;
            let room = r * r - lateral * lateral;
            (room >= 0.0).then(|| room.sqrt().min(a_max))
        }
        Model::Axles(circles) => {
            let (mut lo, mut hi) = (0.0f64, a_max);
            for circle in circles {
                let (l, h) = axle_interval(circle, u, mu, lateral)?;
                lo = lo.max(l);
                hi = hi.min(h);
            }
            (lo <= hi).then_some(hi)
        }
    }
}

/// True if braking as hard as the circles allow at utilisation u from `speed` comes to rest
/// within the path.
fn comes_to_rest(
    curvature: &[f64],
    spacing: f64,
    speed: f64,
    model: Model<'_>,
    u: f64,
    mu: f64,
    a_max: f64,
) -> bool {
    let mut b = speed * speed;
    for pair in curvature.windows(2) {
        let kappa = match pair {
            [k0, k1] => k0.abs().max(k1.abs()),
            _ => 0.0,
        };
        let Some(a) = max_braking(model, u, mu, b * kappa, a_max) else {
            return false;
        };
        b -= 2.0 * a * spacing;
        if b <= 0.0 {
            return true;
        }
    }
    false
}

/// The smallest u at which the forward pass comes to rest within the path (infinite if none
/// up to [`MAX_UTILIZATION`] does).
fn lowest_peak(
    curvature: &[f64],
    spacing: f64,
    speed: f64,
    model: Model<'_>,
    mu: f64,
    a_max: f64,
) -> f64 {
    let rests = |u: f64| comes_to_rest(curvature, spacing, speed, model, u, mu, a_max);
    let mut hi = 1.0;
    while !rests(hi) {
        hi *= 2.0;
        if hi > MAX_UTILIZATION {
            return f64::INFINITY;
        }
    }
    let mut lo = 0.0;
    while hi - lo > BOUND_TOLERANCE * hi {
        let mid = 0.5 * (lo + hi);
        if rests(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}

/// The path of a trajectory on the forward pass's grid.
fn path_of(trajectory: &Trajectory) -> (Vec<f64>, f64) {
    let length = trajectory.length();
    let intervals = ((length / BOUND_SPACING).ceil() as usize).clamp(200, MAX_INTERVALS);
    let grid = PathGrid::sampled(trajectory, intervals, PATH_SAMPLES);
    (grid.curvature, grid.spacing)
}

fn check_speed(speed: f64) -> Result<f64> {
    crate::error::positive(Domain::Planning, "speed", speed)?;
    if speed > MAX_SPEED {
        return Err(Error::invalid(
            Domain::Planning,
            "speed",
            format!("{speed} m/s is above the {MAX_SPEED} m/s limit"),
        ));
    }
    Ok(speed)
}

/// The bound along the path of `trajectory` from `speed`.
pub fn utilization_bound_on(
    trajectory: &Trajectory,
    speed: f64,
    mu: f64,
    vehicle: &Vehicle,
) -> Result<UtilizationBound> {
    vehicle.validate()?;
    let mu = check_mu(mu)?;
    let speed = check_speed(speed)?;
    let (curvature, spacing) = path_of(trajectory);
    let circles = AxleCircle::of(vehicle);
    let a_max = vehicle.max_deceleration();
    Ok(UtilizationBound {
        axle: lowest_peak(
            &curvature,
            spacing,
            speed,
            Model::Axles(&circles),
            mu,
            a_max,
        ),
        point_mass: lowest_peak(&curvature, spacing, speed, Model::PointMass, mu, a_max),
        spacing,
        curvature,
    })
}

/// The constant plan's trajectory through `waypoints` (the bound's default path).
fn reference_path(waypoints: &Waypoints, mu: f64, vehicle: &Vehicle) -> Result<Trajectory> {
    // Its geometry does not depend on the speed (any speed gives the same curve).
    let speed = 10.0;
    let options = StopOptions {
        mu,
        vehicle: *vehicle,
        ..StopOptions::default()
    };
    Ok(plan_stop(waypoints, speed, &options)?.trajectory)
}

/// The lowest peak utilisation (worse axle, loaded, and point mass) that any speed profile
/// reaches along the constant plan's path through `waypoints` while stopping by its end, from
/// `speed` on a road of friction `mu` (see the module documentation).
pub fn utilization_bound(
    waypoints: &Waypoints,
    speed: f64,
    mu: f64,
    vehicle: &Vehicle,
) -> Result<UtilizationBound> {
    vehicle.validate()?;
    let mu = check_mu(mu)?;
    let speed = check_speed(speed)?;
    let path = reference_path(waypoints, mu, vehicle)?;
    utilization_bound_on(&path, speed, mu, vehicle)
}

/// The highest entry speed, m/s, from which a stop along `waypoints` stays inside the friction
/// circle: with `profile` None, of any profile (the worse axle's [`utilization_bound`] ≤ 1);
/// with a profile, of that profile's plan (its worse axle's loaded peak ≤ 1).
///
/// Found by bisection to [`ENTRY_SPEED_TOLERANCE`] between [`MIN_ENTRY_SPEED`] (0 is returned
/// if even that is outside) and [`MAX_SPEED`] (returned if that is inside). The bound's peak
/// rises with the speed, so its answer is exact; a profile's peak need not rise monotonically
/// (the friction-aware search can switch between splits), and its answer is the speed where the
/// bisection found the crossing.
pub fn max_entry_speed(
    waypoints: &Waypoints,
    mu: f64,
    vehicle: &Vehicle,
    profile: Option<Profile>,
) -> Result<f64> {
    vehicle.validate()?;
    let mu = check_mu(mu)?;
    let inside: Box<dyn Fn(f64) -> Result<bool>> = match profile {
        None => {
            let (curvature, spacing) = path_of(&reference_path(waypoints, mu, vehicle)?);
            let circles = AxleCircle::of(vehicle);
            let a_max = vehicle.max_deceleration();
            Box::new(move |v| {
                Ok(comes_to_rest(
                    &curvature,
                    spacing,
                    v,
                    Model::Axles(&circles),
                    1.0,
                    mu,
                    a_max,
                ))
            })
        }
        Some(profile) => {
            let options = StopOptions {
                profile,
                mu,
                vehicle: *vehicle,
                ..StopOptions::default()
            };
            let waypoints = waypoints.clone();
            Box::new(move |v| {
                let plan = plan_stop(&waypoints, v, &options)?;
                Ok(plan.friction.worse_axle_loaded() <= 1.0)
            })
        }
    };
    if !inside(MIN_ENTRY_SPEED)? {
        return Ok(0.0);
    }
    if inside(MAX_SPEED)? {
        return Ok(MAX_SPEED);
    }
    let (mut lo, mut hi) = (MIN_ENTRY_SPEED, MAX_SPEED);
    while hi - lo > ENTRY_SPEED_TOLERANCE {
        let mid = 0.5 * (lo + hi);
        if inside(mid)? {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(lo)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force: the largest A on a fine grid whose utilisation is at most u.
    fn brute(circle: &AxleCircle, u: f64, mu: f64, lateral: f64) -> Option<(f64, f64)> {
        let ok: Vec<f64> = (0..=200_000)
            .map(|k| k as f64 * 1e-4)
            .filter(|&a| circle.utilization(-a, lateral, mu) <= u)
            .collect();
        Some((*ok.first()?, *ok.last()?))
    }

    #[test]
    fn the_deceleration_interval_matches_brute_force() {
        for vehicle in [
            Vehicle::mkz(),
            Vehicle {
                front_brake_share: 0.0,
                ..Vehicle::mkz()
            },
        ] {
            for circle in AxleCircle::of(&vehicle) {
                for (u, mu, lateral) in [
                    (0.5, 1.0, 2.0),
                    (0.9, 1.0, 8.0),
                    (0.3, 0.5, 1.0),
                    (1.8, 1.2, 3.0),
                    (0.8, 1.0, 9.0),
                    (0.2, 1.0, 0.0),
                ] {
                    let got = axle_interval(&circle, u, mu, lateral).map(|(l, h)| (l, h.min(20.0)));
                    let want = brute(&circle, u, mu, lateral);
                    match (got, want) {
                        (Some((l, h)), Some((bl, bh))) => {
                            assert!(
                                (l - bl).abs() < 2e-4 && (h - bh).abs() < 2e-4,
                                "{circle:?} u {u} mu {mu} ay {lateral}: {l} {h} vs {bl} {bh}"
                            );
                        }
                        (None, None) => {}
                        other => panic!("{circle:?} u {u} mu {mu} ay {lateral}: {other:?}"),
                    }
                }
            }
        }
    }

    #[test]
    fn a_straight_path_is_bounded_by_its_constant_deceleration() {
        // On a straight path the best stop brakes uniformly at v²/(2L); each axle's
        // utilisation of that is the bound.
        let w = Waypoints::from_xy(&[[0.0, 0.0], [30.0, 0.0], [60.0, 0.0]]).unwrap();
        let v = Vehicle::paper();
        let speed = 15.0;
        let b = utilization_bound(&w, speed, 1.0, &v).unwrap();
        let a = speed * speed / (2.0 * 60.0);
        let circles = AxleCircle::of(&v);
        let want = circles[0]
            .utilization(-a, 0.0, 1.0)
            .max(circles[1].utilization(-a, 0.0, 1.0));
        assert!((b.axle - want).abs() < 2e-3 * want, "{} vs {want}", b.axle);
        assert!((b.point_mass - a / GRAVITY).abs() < 2e-3 * a / GRAVITY);
        // A path too short for the brakes has no bound.
        let short = utilization_bound(&w, 60.0, 1.0, &v).unwrap();
        assert!(short.axle.is_infinite() && short.point_mass.is_infinite());
        // The bound rises with the speed and falls with μ.
        let faster = utilization_bound(&w, 20.0, 1.0, &v).unwrap();
        let wet = utilization_bound(&w, 15.0, 0.5, &v).unwrap();
        assert!(faster.axle > b.axle && wet.axle > b.axle);
        // On the straight path the brakes, not the road, set the highest entry speed:
        // v² = 2 a_max L (utilisation 0.56 there).
        let top = max_entry_speed(&w, 1.0, &v, None).unwrap();
        let brakes = (2.0 * v.max_deceleration() * 60.0).sqrt();
        assert!((top - brakes).abs() < 0.02, "{top} vs {brakes}");
        // With brakes strong enough to lock the wheels, the road sets it: the worse axle
        // reaches its circle there.
        let strong = Vehicle {
            max_brake_torque: 20_000.0,
            ..v
        };
        let top = max_entry_speed(&w, 1.0, &strong, None).unwrap();
        let at_top = utilization_bound(&w, top, 1.0, &strong).unwrap();
        assert!((at_top.axle - 1.0).abs() < 1e-3, "{top}: {}", at_top.axle);
    }

    #[test]
    fn bad_input_names_the_argument() {
        let w = crate::scenario::lane_change(15).unwrap();
        let v = Vehicle::mkz();
        assert_eq!(
            utilization_bound(&w, f64::NAN, 1.0, &v)
                .unwrap_err()
                .argument(),
            Some("speed")
        );
        assert_eq!(
            utilization_bound(&w, 200.0, 1.0, &v)
                .unwrap_err()
                .argument(),
            Some("speed")
        );
        assert_eq!(
            utilization_bound(&w, 10.0, 0.0, &v).unwrap_err().argument(),
            Some("mu")
        );
        let bad = Vehicle { m: -1.0, ..v };
        assert_eq!(
            utilization_bound(&w, 10.0, 1.0, &bad)
                .unwrap_err()
                .argument(),
            Some("m")
        );
        assert_eq!(
            max_entry_speed(&w, 5.0, &v, None).unwrap_err().argument(),
            Some("mu")
        );
    }
}
