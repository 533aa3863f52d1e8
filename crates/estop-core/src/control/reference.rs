//! The controller's reference from the trajectory spline (section 3.3, eq. 16-17): the closest
//! point to the vehicle, the path heading and signed curvature there, and the four error states
//! of the path-tracking model.
//!
//! # Closest point
//!
//! The closest point minimises d(t) = ½‖r(t) − p‖² over a window [t_prev, t_prev + horizon] of
//! trajectory time that starts at the previous closest point, so the reference **advances
//! monotonically** along the stop and never jumps back where the path comes near itself. The
//! window is sampled at a fixed number of points (bracket), then the stationarity condition
//! g(t) = (r − p)·ṙ = 0 is solved by Newton's method safeguarded by bisection inside the
//! bracket (g′ = ‖ṙ‖² + (r − p)·r̈). Behind the start, ahead of the end or beside either, the
//! minimum is the end point itself, and the error states are measured against the tangent line
//! there (e₁ is the signed distance from the extended path; the distance along it is reported
//! as `along_track`). Bounded work per call, no allocation.
//!
//! # Tangent and curvature near the stop
//!
//! At the end of a stop the spline's velocity and acceleration vanish, so eq. (16)-(17) become
//! 0/0. Near a segment end where the velocity vanishes the velocity polynomial is re-expanded
//! about that end, v(σ) = σᵐ w(σ) with σ the local time to the end and m the number of vanishing
//! Taylor coefficients (end velocity, acceleration, …). The tangent is w/‖w‖ — the limit of the
//! direction of motion, continuous up to and at the end — and the curvature is
//! κ = ∓(w × w′)/(σᵐ‖w‖³), both without cancellation. The geometric curvature of a stop does
//! diverge at the very end in general (the path ends in a cusp-like point unless the last
//! derivatives are parallel), so κ is clamped to ±`max_curvature` (default: the tightest turn of
//! the vehicle, tan(δ_max)/L); near the stop v_x → 0 as well, so ψ̇_des = v_x κ stays small.
//!
//! The paper's eq. (16) uses atan(ẋ/ẏ) (north-referenced); here ψ_des = atan2(ẏ, ẋ),
//! counter-clockwise from +x.

use crate::angle::wrap_angle;
use crate::error::{Domain, Error, Result};
use crate::planning::polynomial::{Quintic, value_rate_acceleration};
use crate::planning::trajectory::{Segment, clamp_ratio, cross, signed_curvature};
use crate::planning::{Point, Trajectory};
use crate::vehicle::Vehicle;

/// Coefficients of the velocity polynomial (ascending powers, a quartic).
type Quartic = [f64; 5];

/// Taylor coefficients below this fraction of the segment's velocity scale count as zero.
const VANISHING: f64 = 1e-9;
/// Newton iterations at most when refining the closest point.
const NEWTON_ITERATIONS: usize = 30;
/// A tracker scans its whole window at least once every this many updates (20 ms at 500 Hz);
/// in between it follows the closest point it had (see [`ReferenceTracker::update`]).
const SCAN_EVERY: u32 = 10;
/// Below this planned speed at the previous closest point the distance is too flat in time to
/// follow its minimum by Newton's method (the end of a stop): the tracker scans, m/s.
const FOLLOW_SPEED: f64 = 0.5;

/// Settings of the closest-point search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceConfig {
    /// Window of trajectory time searched ahead of the previous closest point, s. Default 2 s:
    /// at 40 m/s that is 80 m of path, far more than the vehicle moves between two steps.
    pub horizon: f64,
    /// Samples bracketing the minimum in the window. Default 32 (≈ 0.9 m apart at 15 m/s).
    pub samples: usize,
    /// Largest |κ| reported, 1/m. Default tan(δ_max)/L of the vehicle (0.217 1/m for the MKZ).
    pub max_curvature: f64,
}

impl ReferenceConfig {
    /// Defaults for `vehicle` (see the fields).
    pub fn for_vehicle(vehicle: &Vehicle) -> Self {
        ReferenceConfig {
            horizon: 2.0,
            samples: 32,
            max_curvature: vehicle.max_steering_angle.tan() / vehicle.wheelbase(),
        }
    }

    /// Checks the settings (argument names are the field names).
    pub fn validate(&self) -> Result<()> {
        let d = Domain::Control;
        crate::error::positive(d, "horizon", self.horizon)?;
        crate::error::positive(d, "max_curvature", self.max_curvature)?;
        if !(2..=1024).contains(&self.samples) {
            return Err(Error::invalid(
                d,
                "samples",
                format!("must lie in [2, 1024], got {}", self.samples),
            ));
        }
        Ok(())
    }
}

impl Default for ReferenceConfig {
    fn default() -> Self {
        Self::for_vehicle(&Vehicle::mkz())
    }
}

/// The path at one trajectory time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathPoint {
    /// Trajectory time, s.
    pub time: f64,
    /// Position, m.
    pub position: Point,
    /// Unit tangent (direction of travel).
    pub tangent: Point,
    /// ψ_des = atan2(t_y, t_x), rad (eq. 16).
    pub heading: f64,
    /// Signed curvature κ = 1/R, 1/m, positive to the left (eq. 17), clamped.
    pub curvature: f64,
    /// Planned speed ‖ṙ‖, m/s.
    pub speed: f64,
    /// Planned tangential acceleration r̈·t, m/s² (negative when braking).
    pub acceleration: f64,
    /// True when the tangent could not be formed here (a stationary trajectory) and the
    /// previous tangent was kept.
    pub tangent_held: bool,
}

/// The four error states of the path-tracking model and what they are measured from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorStates {
    /// e₁ = n·(p − r), m, positive when the vehicle is left of the path (eq. 5).
    pub e1: f64,
    /// ė₁ = v_x sin e₂ + v_y cos e₂, m/s.
    pub e1_rate: f64,
    /// e₂ = ψ − ψ_des wrapped to (−π, π], rad (eq. 6).
    pub e2: f64,
    /// ė₂ = ψ̇ − ψ̇_des, rad/s.
    pub e2_rate: f64,
    /// ψ̇_des = v_x κ, rad/s.
    pub yaw_rate_des: f64,
    /// t·(p − r), m: how far ahead of the closest point along its tangent (non-zero only
    /// beyond the ends).
    pub along_track: f64,
}

/// Eq. (5)-(6) and their rates for a vehicle at `position` with `heading`, longitudinal speed
/// `speed`, lateral velocity `lateral_velocity` and `yaw_rate`, against `point`.
pub fn error_states(
    point: &PathPoint,
    position: &Point,
    heading: f64,
    speed: f64,
    lateral_velocity: f64,
    yaw_rate: f64,
) -> ErrorStates {
    let t = point.tangent;
    let normal = Point::new(-t.y, t.x);
    let offset = position - point.position;
    let e2 = wrap_angle(heading - point.heading);
    let yaw_rate_des = speed * point.curvature;
    ErrorStates {
        e1: normal.dot(&offset),
        e1_rate: speed * e2.sin() + lateral_velocity * e2.cos(),
        e2,
        e2_rate: yaw_rate - yaw_rate_des,
        yaw_rate_des,
        along_track: t.dot(&offset),
    }
}

fn velocity_coefficients(c: &Quintic) -> Quartic {
    let [_, c1, c2, c3, c4, c5] = *c;
    [c1, 2.0 * c2, 3.0 * c3, 4.0 * c4, 5.0 * c5]
}

fn horner(c: &Quartic, x: f64) -> f64 {
    c.iter().rev().fold(0.0, |acc, &ck| acc * x + ck)
}

fn horner_derivative(c: &Quartic, x: f64) -> f64 {
    let [_, c1, c2, c3, c4] = *c;
    c1 + x * (2.0 * c2 + x * (3.0 * c3 + x * 4.0 * c4))
}

/// Coefficients of p(x₀ + u) in powers of u: b_k = Σ_{j≥k} C(j, k) c_j x₀^(j−k).
fn taylor_shift(c: &Quartic, x0: f64) -> Quartic {
    let mut out = [0.0; 5];
    for (k, o) in out.iter_mut().enumerate() {
        *o = c
            .iter()
            .enumerate()
            .skip(k)
            .map(|(j, cj)| binomial(j, k) * cj * x0.powi((j - k) as i32))
            .sum();
    }
    out
}

/// C(n, k) for the small n of a quartic.
fn binomial(n: usize, k: usize) -> f64 {
    (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
}

/// One end's expansion of a segment's velocity (see the module documentation): the Taylor
/// coefficients about that end in σ ≥ 0 (σ = T − τ at the end, σ = τ at the start), whether
/// the velocity vanishes there and the order of its zero.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Expansion {
    dx: Quartic,
    dy: Quartic,
    /// −1 at the end (σ runs backwards), +1 at the start.
    sign: f64,
    /// The velocity vanishes at this end.
    vanishing: bool,
    /// The first coefficient that does not vanish (None: all do).
    order: Option<usize>,
}

/// What the tangent and curvature of a segment need that does not depend on the time in it:
/// its velocity polynomials, their scale and both ends' expansions.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Geometry {
    vx: Quartic,
    vy: Quartic,
    duration: f64,
    scale: f64,
    start: Expansion,
    end: Expansion,
}

impl Geometry {
    /// The geometry of `s`; None when the segment is stationary.
    fn of(s: &Segment) -> Option<Self> {
        let vx = velocity_coefficients(&s.x);
        let vy = velocity_coefficients(&s.y);
        let duration = s.duration;
        let mut scale = 0.0f64;
        let mut power = 1.0;
        for (cx, cy) in vx.iter().zip(vy.iter()) {
            scale = scale.max(cx.abs().max(cy.abs()) * power);
            power *= duration;
        }
        if scale <= 0.0 || !scale.is_finite() {
            return None;
        }
        let negligible = |k: usize, x: f64, y: f64| {
            x.abs().max(y.abs()) * duration.powi(k as i32) <= VANISHING * scale
        };
        let expansion = |dx: Quartic, dy: Quartic, sign: f64| {
            let vanishing = dx
                .first()
                .zip(dy.first())
                .is_some_and(|(&x, &y)| negligible(0, x, y));
            let order = (1..5).find(|&k| match (dx.get(k), dy.get(k)) {
                (Some(&x), Some(&y)) => !negligible(k, x, y),
                _ => false,
            });
            Expansion {
                dx,
                dy,
                sign,
                vanishing,
                order,
            }
        };
        let mut ex = taylor_shift(&vx, duration);
        let mut ey = taylor_shift(&vy, duration);
        for (k, (x, y)) in ex.iter_mut().zip(ey.iter_mut()).enumerate() {
            if k % 2 == 1 {
                *x = -*x;
                *y = -*y;
            }
        }
        Some(Geometry {
            vx,
            vy,
            duration,
            scale,
            start: expansion(vx, vy, 1.0),
            end: expansion(ex, ey, -1.0),
        })
    }

    /// Tangent and curvature at local time `tau`; None where the tangent cannot be formed.
    fn at(&self, tau: f64, max_curvature: f64) -> Option<(Point, f64)> {
        let near_end = tau > 0.5 * self.duration;
        // Expansion about the nearer end.
        let (sigma, e) = if near_end {
            ((self.duration - tau).max(0.0), &self.end)
        } else {
            (tau.max(0.0), &self.start)
        };
        if !e.vanishing {
            // Eq. (16)-(17) directly: the velocity is bounded away from zero near this end.
            let v = Point::new(horner(&self.vx, tau), horner(&self.vy, tau));
            let a = Point::new(
                horner_derivative(&self.vx, tau),
                horner_derivative(&self.vy, tau),
            );
            let speed = v.norm();
            if speed <= VANISHING * self.scale {
                return None;
            }
            return Some((v / speed, signed_curvature(&v, &a, speed, max_curvature)));
        }
        let m = e.order?;
        // w(σ) = Σ_{k≥m} d_k σ^{k−m} and w′(σ).
        let mut w = Point::zeros();
        let mut w_prime = Point::zeros();
        for k in (m..5).rev() {
            let (Some(&x), Some(&y)) = (e.dx.get(k), e.dy.get(k)) else {
                continue;
            };
            w_prime = w_prime * sigma + w;
            w = w * sigma + Point::new(x, y);
        }
        let norm = w.norm();
        if norm <= 0.0 || !norm.is_finite() {
            return None;
        }
        let numerator = e.sign * cross(&w, &w_prime);
        let denominator = sigma.powi(m as i32) * norm.powi(3);
        Some((w / norm, clamp_ratio(numerator, denominator, max_curvature)))
    }
}

/// Tangent and curvature at local time `tau` of a segment, robust where the velocity vanishes
/// at a segment end (see the module documentation). None when the segment is stationary.
fn segment_geometry(s: &Segment, tau: f64, max_curvature: f64) -> Option<(Point, f64)> {
    Geometry::of(s)?.at(tau, max_curvature)
}

/// The trajectory at `t` from the segment search hint `hint`: the segment, the time, position,
/// velocity and acceleration, the same bits as `trajectory.state(t)`'s.
fn kinematics(trajectory: &Trajectory, hint: usize, t: f64) -> (usize, f64, [Point; 3]) {
    let t = if t.is_nan() {
        trajectory.start_time()
    } else {
        t
    };
    let (i, tau) = trajectory.locate_from(hint, t);
    match (trajectory.segments().get(i), trajectory.knot_times().get(i)) {
        (Some(s), Some(&t0)) => {
            let [x, vx, ax] = value_rate_acceleration(&s.x, tau);
            let [y, vy, ay] = value_rate_acceleration(&s.y, tau);
            (
                i,
                t0 + tau,
                [Point::new(x, y), Point::new(vx, vy), Point::new(ax, ay)],
            )
        }
        _ => (i, t, [Point::zeros(); 3]),
    }
}

/// The path point of time `time`, segment `index` and local time `tau`, from its kinematics and
/// the segment's tangent and curvature (None: held at `fallback_tangent`).
fn assemble(
    time: f64,
    [position, velocity, acceleration]: [Point; 3],
    geometry: Option<(Point, f64)>,
    fallback_tangent: Point,
) -> PathPoint {
    let (tangent, curvature, held) = match geometry {
        Some((t, k)) => (t, k, false),
        None => (fallback_tangent, 0.0, true),
    };
    PathPoint {
        time,
        position,
        tangent,
        heading: tangent.y.atan2(tangent.x),
        curvature,
        speed: velocity.norm(),
        acceleration: acceleration.dot(&tangent),
        tangent_held: held,
    }
}

/// The path at trajectory time `t` (clamped to the span), with `fallback_tangent` used where the
/// tangent is undefined (a stationary trajectory).
pub fn path_point(
    trajectory: &Trajectory,
    t: f64,
    max_curvature: f64,
    fallback_tangent: Point,
) -> PathPoint {
    let (hint, time, motion) = kinematics(trajectory, trajectory.locate(t).0, t);
    let (index, tau) = trajectory.locate_from(hint, time);
    let geometry = trajectory
        .segments()
        .get(index)
        .and_then(|s| segment_geometry(s, tau, max_curvature));
    assemble(time, motion, geometry, fallback_tangent)
}

/// [`path_point`] at a sequence of times (a horizon's stages, say): each segment search starts
/// where the last one ended and the last segment's geometry is kept, so that the points are
/// the same bits as `path_point`'s at a fraction of the cost (the geometry is computed once
/// per segment, not once per point).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PathSampler {
    segment: usize,
    geometry: Option<(usize, Segment, Option<Geometry>)>,
}

impl PathSampler {
    /// [`path_point`]`(trajectory, t, max_curvature, fallback_tangent)`.
    pub fn point(
        &mut self,
        trajectory: &Trajectory,
        t: f64,
        max_curvature: f64,
        fallback_tangent: Point,
    ) -> PathPoint {
        let (hint, time, motion) = kinematics(trajectory, self.segment, t);
        let (index, tau) = trajectory.locate_from(hint, time);
        self.segment = index;
        let geometry = trajectory
            .segments()
            .get(index)
            .and_then(|s| cached_geometry(&mut self.geometry, index, s)?.at(tau, max_curvature));
        assemble(time, motion, geometry, fallback_tangent)
    }
}

/// The geometry of segment `index` (`s`), from `cache` when it holds that segment.
fn cached_geometry(
    cache: &mut Option<(usize, Segment, Option<Geometry>)>,
    index: usize,
    s: &Segment,
) -> Option<Geometry> {
    match *cache {
        Some((i, cached, g)) if i == index && cached == *s => g,
        _ => {
            let g = Geometry::of(s);
            *cache = Some((index, *s, g));
            g
        }
    }
}

/// The last segment's [`Geometry`] and the speed bound of the last search window, kept by a
/// tracker between steps (the window moves over a segment in many steps). Each entry is keyed
/// by what it was computed from, so a tracker given another trajectory recomputes it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Cache {
    geometry: Option<(usize, Segment, Option<Geometry>)>,
    /// (first segment, last segment, their pointers, bound).
    speed: Option<(usize, usize, usize, f64)>,
}

/// Closest-point tracking along a trajectory (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceTracker {
    config: ReferenceConfig,
    time: f64,
    tangent: Point,
    /// The segment of the last closest point (where the next search starts walking).
    segment: usize,
    /// Updates left before the next scan of the whole window (0: scan at the next).
    scan_due: u32,
    /// How far the closest point moved at the last update, s (the next one's first guess).
    advance: f64,
    cache: Cache,
}

impl ReferenceTracker {
    /// A tracker at the start of `trajectory`.
    pub fn new(trajectory: &Trajectory, config: ReferenceConfig) -> Result<Self> {
        config.validate()?;
        let start = trajectory.start_time();
        let first = path_point(
            trajectory,
            start,
            config.max_curvature,
            Point::new(1.0, 0.0),
        );
        Ok(ReferenceTracker {
            config,
            time: start,
            tangent: first.tangent,
            segment: 0,
            scan_due: 0,
            advance: 0.0,
            cache: Cache::default(),
        })
    }

    /// The settings.
    pub fn config(&self) -> &ReferenceConfig {
        &self.config
    }

    /// Trajectory time of the last closest point, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Restarts the search on `trajectory` from its closest point to `position` over the whole
    /// span (for a replanned trajectory; the work grows with the number of segments).
    pub fn reset(&mut self, trajectory: &Trajectory, position: &Point) {
        let (t0, t1) = (trajectory.start_time(), trajectory.end_time());
        let samples = (self.config.samples * trajectory.segments().len().max(1)).min(1 << 16);
        let t = closest_in(trajectory, position, t0, t1, samples);
        self.time = t;
        self.segment = 0;
        self.scan_due = 0;
        self.advance = 0.0;
        self.cache = Cache::default();
        let point = path_point(trajectory, t, self.config.max_curvature, self.tangent);
        self.tangent = point.tangent;
    }

    /// The closest point of `trajectory` to `position`, at or after the previous one.
    /// A non-finite position leaves the reference where it was.
    ///
    /// The window [t_prev, t_prev + horizon] is scanned ([`closest_in`]: the global minimum of
    /// its samples, refined) at the first update, after a [`ReferenceTracker::reset`], at least
    /// every [`SCAN_EVERY`] updates, and whenever following fails. In between the tracker
    /// follows the minimum it had: Newton's method on the stationarity condition
    /// (r − p)·ṙ = 0 from the previous time plus the previous advance, within one sample
    /// spacing after it (the same root as the scan's refinement, to its tolerance of 10⁻¹³
    /// s). Where another part of the window comes closer (a path that bends back towards the
    /// vehicle), the scan takes it and following keeps the minimum it had, until the next
    /// scan, at most [`SCAN_EVERY`] − 1 updates later. The
    /// segment searches start from the last closest point's segment and what depends on the
    /// segments only (the tangent's expansions, the window's speed bound) is kept between
    /// updates.
    pub fn update(&mut self, trajectory: &Trajectory, position: &Point) -> PathPoint {
        let t0 = self
            .time
            .clamp(trajectory.start_time(), trajectory.end_time());
        let t = if position.iter().all(|x| x.is_finite()) {
            let t1 = (t0 + self.config.horizon).min(trajectory.end_time());
            let followed = if self.scan_due > 0 {
                self.follow(trajectory, position, t0, t1)
            } else {
                None
            };
            match followed {
                Some(t) => {
                    self.scan_due -= 1;
                    t
                }
                None => {
                    self.scan_due = SCAN_EVERY - 1;
                    let speed = self.speed_bound(trajectory, t0, t1);
                    closest_in_from(
                        trajectory,
                        position,
                        (t0, t1),
                        self.config.samples,
                        speed,
                        self.segment,
                    )
                }
            }
        } else {
            t0
        };
        let point = self.point(trajectory, t);
        self.time = point.time.max(t0);
        self.advance = self.time - t0;
        self.tangent = point.tangent;
        point
    }

    /// The local minimum of the distance to `p` within one sample spacing after `t0` (the
    /// previous closest point): Newton's method on the stationarity condition from `t0` plus
    /// the previous update's advance, each iterate inside (t0, t0 + spacing] with the distance
    /// curving up (g′ > 0). None when it leaves that interval, does not converge, or the plan
    /// is nearly at rest there (below [`FOLLOW_SPEED`]): the caller scans.
    fn follow(&self, trajectory: &Trajectory, p: &Point, t0: f64, t1: f64) -> Option<f64> {
        let hi = (t0 + self.config.horizon / self.config.samples as f64).min(t1);
        if hi <= t0 {
            return None;
        }
        let hint = trajectory.locate_from(self.segment, t0).0;
        let mut t = (t0 + self.advance).clamp(t0, hi);
        for k in 0..NEWTON_ITERATIONS {
            let (_, [position, velocity, acceleration]) = trajectory.kinematics_from(hint, t);
            let speed2 = velocity.norm_squared();
            if k == 0 && speed2 < FOLLOW_SPEED * FOLLOW_SPEED {
                return None;
            }
            let offset = position - p;
            let g = offset.dot(&velocity);
            let dg = speed2 + offset.dot(&acceleration);
            if g == 0.0 && dg > 0.0 {
                return Some(t);
            }
            // A NaN fails both tests as a bad value would.
            let curving_up = dg > 0.0;
            if !curving_up {
                return None;
            }
            let next = t - g / dg;
            let inside = next > t0 && next <= hi;
            if !inside {
                return None;
            }
            if (next - t).abs() <= 1e-13 * (1.0 + t.abs()) {
                return Some(next);
            }
            t = next;
        }
        None
    }

    /// [`path_point`] at `t`, with the segment searches started at the tracker's segment and
    /// the segment's geometry kept.
    fn point(&mut self, trajectory: &Trajectory, t: f64) -> PathPoint {
        let (hint, time, motion) = kinematics(trajectory, self.segment, t);
        let (index, tau) = trajectory.locate_from(hint, time);
        self.segment = index;
        let geometry = trajectory.segments().get(index).and_then(|s| {
            cached_geometry(&mut self.cache.geometry, index, s)?.at(tau, self.config.max_curvature)
        });
        assemble(time, motion, geometry, self.tangent)
    }

    /// [`speed_bound`] over [t0, t1], kept while the window covers the same segments of the
    /// same trajectory.
    fn speed_bound(&mut self, trajectory: &Trajectory, t0: f64, t1: f64) -> f64 {
        let (first, _) = trajectory.locate_from(self.segment, t0);
        let (last, _) = trajectory.locate_from(first, t1);
        let identity = trajectory.segments().as_ptr() as usize;
        match self.cache.speed {
            Some((f, l, id, bound)) if (f, l, id) == (first, last, identity) => bound,
            _ => {
                let bound = segments_speed_bound(trajectory, first, last);
                self.cache.speed = Some((first, last, identity, bound));
                bound
            }
        }
    }
}

/// Trajectory time in [t0, t1] closest to `p`: `samples` uniform samples bracket the minimum,
/// safeguarded Newton refines it. The samples walk the segments forward
/// ([`Trajectory::position_from`]) and evaluate positions only: the same numbers as
/// `trajectory.state(t).position`, at a fraction of the cost (this runs at every control step).
///
/// Samples that provably cannot beat the best so far are skipped: with V ≥ ‖ṙ‖ over the window
/// ([`speed_bound`]), a sample at distance d_j bounds every later sample t by
/// ‖r(t) − p‖ ≥ d_j − V (t − t_j), so the samples with V (t − t_j) < d_j − d_best (less a
/// rounding margin) are farther than the best and are not evaluated. The bracket, and so the
/// result, is exactly that of the full scan (the tests check it bit for bit).
fn closest_in(trajectory: &Trajectory, p: &Point, t0: f64, t1: f64, samples: usize) -> f64 {
    if t1 <= t0 {
        return t0;
    }
    let speed = speed_bound(trajectory, t0, t1);
    closest_in_from(trajectory, p, (t0, t1), samples, speed, 0)
}

/// [`closest_in`] with the window's speed bound `speed` given and the segment searches started
/// at `hint` (any segment; the same results, found by a shorter walk from a near one).
fn closest_in_from(
    trajectory: &Trajectory,
    p: &Point,
    (t0, t1): (f64, f64),
    samples: usize,
    speed: f64,
    hint: usize,
) -> f64 {
    if t1 <= t0 {
        return t0;
    }
    let h = (t1 - t0) / samples as f64;
    let at = |k: usize| if k == samples { t1 } else { t0 + h * k as f64 };
    // Inflated against rounding; NaN or infinite (no bound) skips nothing.
    let speed = speed * (1.0 + 1e-9);
    let (mut best_k, mut best_d) = (0usize, f64::INFINITY);
    let first = trajectory.locate_from(hint, t0).0;
    let mut segment = first;
    let mut k = 0;
    while k <= samples {
        let t = at(k);
        let (i, position) = trajectory.position_from(segment, t);
        segment = i;
        let d = (position - p).norm_squared();
        if d < best_d {
            best_k = k;
            best_d = d;
        }
        let distance = d.sqrt();
        let slack = distance - best_d.sqrt() - 1e-9 * (1.0 + distance + p.amax());
        k += 1;
        // The last sample is always evaluated (it is also the bracket's end).
        while k < samples && speed * (at(k) - t) < slack {
            k += 1;
        }
    }
    bracket_and_refine(trajectory, p, t0, t1, samples, best_k, best_d, first)
}

/// An upper bound of the speed ‖ṙ‖ over [t0, t1]: per segment Σₖ k |cₖ| Tᵏ⁻¹ on each axis
/// (the derivative's coefficients at the segment's full duration), combined as a vector norm.
fn speed_bound(trajectory: &Trajectory, t0: f64, t1: f64) -> f64 {
    let (first, _) = trajectory.locate(t0);
    let (last, _) = trajectory.locate_from(first, t1);
    segments_speed_bound(trajectory, first, last)
}

/// [`speed_bound`] of segments `first..=last`.
fn segments_speed_bound(trajectory: &Trajectory, first: usize, last: usize) -> f64 {
    let axis = |c: &Quintic, duration: f64| {
        let mut power = 1.0;
        let mut sum = 0.0;
        for (k, ck) in c.iter().enumerate().skip(1) {
            sum += k as f64 * ck.abs() * power;
            power *= duration;
        }
        sum
    };
    trajectory
        .segments()
        .get(first..=last)
        .map_or(f64::INFINITY, |segments| {
            segments.iter().fold(0.0, |v: f64, s| {
                // √(x² + y²) rather than hypot: a bound, inflated by the caller, at a
                // fraction of the cost (the sums cannot overflow for a valid trajectory).
                let (bx, by) = (axis(&s.x, s.duration), axis(&s.y, s.duration));
                v.max((bx * bx + by * by).sqrt())
            })
        })
}

/// The bracket around sample `best_k` (distance² `best_d`) of a scan of [t0, t1] by `samples`,
/// refined by [`refine`]; the refined time if it is at least as close as the sample.
#[allow(clippy::too_many_arguments)]
fn bracket_and_refine(
    trajectory: &Trajectory,
    p: &Point,
    t0: f64,
    t1: f64,
    samples: usize,
    best_k: usize,
    best_d: f64,
    first: usize,
) -> f64 {
    let h = (t1 - t0) / samples as f64;
    let at = |k: usize| if k == samples { t1 } else { t0 + h * k as f64 };
    let best_t = at(best_k);
    let lo = if best_k == 0 { t0 } else { at(best_k - 1) };
    let hi = if best_k == samples {
        t1
    } else {
        at(best_k + 1)
    };
    let hint = trajectory.locate_from(first, lo).0;
    let refined = refine(trajectory, p, lo, hi, best_t, hint);
    let (_, position) = trajectory.position_from(hint, refined);
    if (position - p).norm_squared() <= best_d {
        refined
    } else {
        best_t
    }
}

/// [`closest_in`] with every sample evaluated: the reference the pruned scan is tested against.
#[cfg(test)]
fn closest_in_full(trajectory: &Trajectory, p: &Point, t0: f64, t1: f64, samples: usize) -> f64 {
    if t1 <= t0 {
        return t0;
    }
    let h = (t1 - t0) / samples as f64;
    let at = |k: usize| if k == samples { t1 } else { t0 + h * k as f64 };
    let (mut best_k, mut best_d) = (0usize, f64::INFINITY);
    let mut segment = trajectory.locate(t0).0;
    for k in 0..=samples {
        let (i, position) = trajectory.position_from(segment, at(k));
        segment = i;
        let d = (position - p).norm_squared();
        if d < best_d {
            best_k = k;
            best_d = d;
        }
    }
    let first = trajectory.locate(t0).0;
    bracket_and_refine(trajectory, p, t0, t1, samples, best_k, best_d, first)
}

/// Safeguarded Newton (bisection fallback) on g(t) = (r − p)·ṙ in [lo, hi], starting at `t`;
/// `hint` is a segment at or before the bracket.
fn refine(trajectory: &Trajectory, p: &Point, lo: f64, hi: f64, t: f64, hint: usize) -> f64 {
    let (g_lo, _) = stationarity(trajectory, p, hint, lo);
    let (g_hi, _) = stationarity(trajectory, p, hint, hi);
    if g_lo >= 0.0 {
        return lo; // increasing at lo: the minimum of the bracket is at lo
    }
    if g_hi <= 0.0 {
        return hi; // decreasing up to hi
    }
    newton(trajectory, p, lo, hi, t, hint)
}

/// g(t) = (r − p)·ṙ and g′(t) = ‖ṙ‖² + (r − p)·r̈.
fn stationarity(trajectory: &Trajectory, p: &Point, hint: usize, t: f64) -> (f64, f64) {
    let (_, [position, velocity, acceleration]) = trajectory.kinematics_from(hint, t);
    let offset = position - p;
    (
        offset.dot(&velocity),
        velocity.norm_squared() + offset.dot(&acceleration),
    )
}

/// The Newton iterations of [`refine`] on a bracket with g(lo) < 0 < g(hi).
fn newton(
    trajectory: &Trajectory,
    p: &Point,
    mut lo: f64,
    mut hi: f64,
    mut t: f64,
    hint: usize,
) -> f64 {
    for _ in 0..NEWTON_ITERATIONS {
        let (gt, dg) = stationarity(trajectory, p, hint, t);
        if gt == 0.0 {
            return t;
        }
        if gt < 0.0 {
            lo = t;
        } else {
            hi = t;
        }
        let newton = t - gt / dg;
        let next = if dg > 0.0 && newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        if (next - t).abs() <= 1e-13 * (1.0 + t.abs()) {
            return next;
        }
        t = next;
    }
    t
}

#[cfg(test)]
mod previous;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::{BoundaryConditions, StopOptions, Waypoints, min_jerk, plan_stop};
    use proptest::prelude::*;

    fn lane_change_waypoints() -> Waypoints {
        crate::scenario::lane_change(crate::scenario::LANE_CHANGE_WAYPOINTS).unwrap()
    }

    fn lane_change(speed: f64) -> Trajectory {
        plan_stop(&lane_change_waypoints(), speed, &StopOptions::paper())
            .unwrap()
            .trajectory
    }

    fn brute_force(tr: &Trajectory, p: &Point, t0: f64, t1: f64, n: usize) -> (f64, f64) {
        (0..=n)
            .map(|k| t0 + (t1 - t0) * k as f64 / n as f64)
            .map(|t| (t, (tr.state(t).position - p).norm()))
            .fold((t0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a })
    }

    #[test]
    fn taylor_shift_matches_evaluation() {
        let c = [0.3, -1.0, 2.0, 0.7, -0.4];
        let s = taylor_shift(&c, 1.7);
        for u in [-0.5, 0.0, 0.3] {
            assert!((horner(&s, u) - horner(&c, 1.7 + u)).abs() < 1e-12);
        }
    }

    /// The sampler gives `path_point`'s bits at any sequence of times (forward along a horizon,
    /// backwards, jumping between segments, past both ends) and on another trajectory.
    #[test]
    fn the_sampler_is_path_point() {
        let cfg = ReferenceConfig::default();
        let mut sampler = PathSampler::default();
        for tr in [lane_change(15.0), lane_change(9.0)] {
            let end = tr.end_time();
            let times = (0..400).map(|k| k as f64 * 0.05).chain([
                end + 1.0,
                -1.0,
                3.3,
                0.2,
                end,
                end - 1e-9,
                f64::NAN,
            ]);
            for t in times {
                let a = sampler.point(&tr, t, cfg.max_curvature, Point::x());
                let b = path_point(&tr, t, cfg.max_curvature, Point::x());
                assert_eq!(format!("{a:?}"), format!("{b:?}"), "t = {t}");
            }
        }
    }

    #[test]
    fn heading_and_curvature_are_continuous_to_the_stop() {
        let tr = lane_change(15.0);
        let cfg = ReferenceConfig::default();
        let end = tr.end_time();
        let mut previous = path_point(&tr, end - 0.5, cfg.max_curvature, Point::x());
        // Approach the end geometrically down to σ = 1e-12 s, and evaluate at the end itself.
        let mut sigma = 0.5;
        while sigma > 1e-12 {
            sigma *= 0.7;
            let p = path_point(&tr, end - sigma, cfg.max_curvature, Point::x());
            assert!(!p.tangent_held);
            let jump = wrap_angle(p.heading - previous.heading).abs();
            assert!(jump < 2e-3, "heading jumps by {jump} at σ = {sigma}");
            assert!((p.tangent.norm() - 1.0).abs() < 1e-12);
            assert!(p.curvature.abs() <= cfg.max_curvature);
            previous = p;
        }
        let at_end = path_point(&tr, end, cfg.max_curvature, Point::x());
        assert!(wrap_angle(at_end.heading - previous.heading).abs() < 1e-6);
        assert!(
            at_end.heading.abs() < 0.05,
            "the lane change ends heading +x"
        );
        assert!(at_end.speed < 1e-9 && at_end.acceleration.abs() < 1e-9);
        // Away from the end it is eq. (17) exactly.
        for t in [0.5, 2.0, 4.0, 6.0] {
            let p = path_point(&tr, t, 10.0, Point::x());
            let k = tr.state(t).curvature();
            assert!((p.curvature - k).abs() < 1e-9 * (1.0 + k.abs()), "{t}");
            let v = tr.state(t).velocity;
            assert!((p.heading - v.y.atan2(v.x)).abs() < 1e-12);
        }
    }

    #[test]
    fn straight_stop_has_zero_curvature_to_the_end() {
        let w = Waypoints::new((0..=8).map(|i| Point::new(5.0 * i as f64, 0.0)).collect()).unwrap();
        let tr = plan_stop(&w, 12.0, &StopOptions::paper())
            .unwrap()
            .trajectory;
        for k in 0..=200 {
            let t = tr.end_time() * k as f64 / 200.0;
            let p = path_point(&tr, t, 0.2, Point::x());
            assert!(
                p.curvature.abs() < 1e-12 && p.heading.abs() < 1e-12,
                "{t} {p:?}"
            );
        }
    }

    #[test]
    fn beside_ahead_and_behind_the_ends() {
        let tr = lane_change(15.0);
        let cfg = ReferenceConfig::default();
        // Behind the start and to the left: reference is the start, e₁ = +1, along = −3.
        let mut tracker = ReferenceTracker::new(&tr, cfg).unwrap();
        let p = Point::new(-3.0, 1.0);
        let point = tracker.update(&tr, &p);
        assert_eq!(point.time, tr.start_time());
        let e = error_states(&point, &p, 0.0, 10.0, 0.0, 0.0);
        assert!(
            (e.e1 - 1.0).abs() < 1e-9 && (e.along_track + 3.0).abs() < 1e-9,
            "{e:?}"
        );
        // Ahead of the end and to the right (the path ends at (70, 4) heading +x).
        let mut tracker = ReferenceTracker::new(&tr, cfg).unwrap();
        tracker.reset(&tr, &Point::new(69.0, 4.0));
        let p = Point::new(75.0, 3.5);
        let point = tracker.update(&tr, &p);
        // The plan is at rest at its end, so times within ~1e-7 s of it are the same point.
        assert!((point.position - tr.state(tr.end_time()).position).norm() < 1e-9);
        // At rest with zero acceleration the direction of travel is the jerk's direction.
        let end = tr.state(tr.end_time());
        let t = end.jerk / end.jerk.norm();
        assert!((point.tangent - t).norm() < 1e-9, "{} {t}", point.tangent);
        let offset = p - end.position;
        let e = error_states(&point, &p, 0.0, 0.0, 0.0, 0.0);
        assert!((e.e1 - cross(&t, &offset)).abs() < 1e-8, "{e:?}");
        assert!((e.along_track - t.dot(&offset)).abs() < 1e-8, "{e:?}");
        assert!(
            (e.e1 + 0.5).abs() < 0.05 && (e.along_track - 5.0).abs() < 0.01,
            "{e:?}"
        );
        // Beside the middle: a point 1 m left of the path has e₁ = 1.
        let mut tracker = ReferenceTracker::new(&tr, cfg).unwrap();
        let on = path_point(&tr, 2.0, cfg.max_curvature, Point::x());
        let beside = on.position + Point::new(-on.tangent.y, on.tangent.x);
        let mut point = tracker.update(&tr, &beside);
        for _ in 0..3 {
            point = tracker.update(&tr, &beside);
        }
        assert!((point.time - 2.0).abs() < 1e-6, "{}", point.time);
        let e = error_states(&point, &beside, on.heading + 0.1, 10.0, 0.0, 0.0);
        assert!((e.e1 - 1.0).abs() < 1e-6 && (e.e2 - 0.1).abs() < 1e-9);
    }

    #[test]
    fn the_tracker_follows_between_scans_along_the_lane_change() {
        let tr = lane_change(15.0);
        let cfg = ReferenceConfig::default();
        let mut tracker = ReferenceTracker::new(&tr, cfg).unwrap();
        let (mut scans, mut updates) = (0, 0);
        let mut t = 0.0;
        while t < tr.end_time() {
            let on = path_point(&tr, t, cfg.max_curvature, Point::x());
            let q = on.position + Point::new(-on.tangent.y, on.tangent.x) * 0.1;
            tracker.update(&tr, &q);
            scans += usize::from(tracker.scan_due == SCAN_EVERY - 1);
            updates += 1;
            t += 0.002;
        }
        // One scan in SCAN_EVERY while moving, every update in the last, slow part.
        assert!(scans * 5 < updates, "{scans} scans in {updates} updates");
        assert!(
            scans * (SCAN_EVERY as usize) >= updates,
            "{scans} in {updates}"
        );
    }

    #[test]
    fn monotone_along_the_stop() {
        let tr = lane_change(15.0);
        let mut tracker = ReferenceTracker::new(&tr, ReferenceConfig::default()).unwrap();
        // Drive along the path 0.4 m to its left, then go backwards: the reference never
        // moves back.
        let mut last = tracker.time();
        for k in 0..=300 {
            let t = tr.end_time() * k as f64 / 300.0;
            let on = path_point(&tr, t, 1.0, Point::x());
            let p = on.position + Point::new(-on.tangent.y, on.tangent.x) * 0.4;
            let point = tracker.update(&tr, &p);
            assert!(point.time >= last);
            last = point.time;
        }
        let behind = tracker.update(&tr, &Point::new(10.0, 0.0));
        assert_eq!(behind.time, last);
        // A NaN position holds the reference.
        let held = tracker.update(&tr, &Point::new(f64::NAN, 0.0));
        assert_eq!(held.time, last);
    }

    /// A random min-jerk spline through a random waypoint chain.
    fn random_spline(lengths: &[f64], turns: &[f64], speed: f64) -> Trajectory {
        let mut heading = 0.0;
        let mut p = Point::zeros();
        let mut pts = vec![p];
        for (l, t) in lengths.iter().zip(turns) {
            heading += t;
            p += Point::new(heading.cos(), heading.sin()) * *l;
            pts.push(p);
        }
        let w = Waypoints::new(pts).unwrap();
        let times: Vec<f64> = std::iter::once(0.0)
            .chain(lengths.iter().scan(0.0, |acc, l| {
                *acc += l / speed;
                Some(*acc)
            }))
            .collect();
        let bc = BoundaryConditions {
            start_velocity: Point::new(speed, 0.0),
            start_acceleration: Point::zeros(),
            end_velocity: Point::zeros(),
            end_acceleration: Point::zeros(),
        };
        min_jerk(&w, &times, &bc).unwrap()
    }

    /// Tracks a point moving along `tr` at `offset` to its left (61 updates over the stop) and
    /// checks what [`ReferenceTracker::update`] documents. An update that scans finds the
    /// window's global minimum: never farther than a 2000-sample brute force of the window,
    /// up to 10⁻⁹ m. An update that follows finds a local minimum of the distance in
    /// (t0, t0 + one sample spacing]: a stationary point, (r − p)·ṙ = 0 to rounding, with the
    /// distance curving up; it may keep that minimum while another part of the window is as
    /// near or nearer (a path that comes back, or a spline that slows to a crawl before its
    /// end), until the next scan, at most `SCAN_EVERY` − 1 updates later. The reference never
    /// goes back.
    fn follow_guarantee_holds(tr: &Trajectory, offset: f64) -> std::result::Result<(), String> {
        let mut tracker = ReferenceTracker::new(tr, ReferenceConfig::default()).unwrap();
        let steps = 60;
        let mut since_scan = 0;
        for k in 0..=steps {
            let t = tr.end_time() * k as f64 / steps as f64;
            let on = path_point(tr, t, 10.0, Point::x());
            let q = on.position + Point::new(-on.tangent.y, on.tangent.x) * offset;
            let t0 = tracker.time();
            let point = tracker.update(tr, &q);
            let found = (point.position - q).norm();
            if point.time < t0 {
                return Err(format!("step {k}: went back from {t0} to {}", point.time));
            }
            if tracker.scan_due == SCAN_EVERY - 1 {
                since_scan = 0;
                let t1 = (t0 + tracker.config().horizon).min(tr.end_time());
                let (_, brute) = brute_force(tr, &q, t0, t1, 2000);
                if found > brute + 1e-9 {
                    return Err(format!("step {k} (scan): found {found} brute {brute}"));
                }
            } else {
                since_scan += 1;
                let s = tr.state(point.time);
                let offset = s.position - q;
                let g = offset.dot(&s.velocity);
                let dg = s.velocity.norm_squared() + offset.dot(&s.acceleration);
                let scale = offset.norm() * s.velocity.norm();
                if g.abs() > 1e-9 * scale || dg <= 0.0 || since_scan >= SCAN_EVERY {
                    return Err(format!(
                        "step {k} (follow): g {g} (scale {scale}), g' {dg}, {since_scan} since a scan"
                    ));
                }
            }
        }
        Ok(())
    }

    /// A draw that failed the former form of `tracking_matches_brute_force` (seen on aarch64):
    /// 6 m from 19 m/s (30 m/s², no car's stop), so the spline slows to 0.5 m/s in its last
    /// centimetres and the distance to the point has two minima 4.7·10⁻⁹ m apart in the
    /// window, at t = 0.3041 s and at the end (0.3146 s). At update 58 the tracker followed
    /// the first (a local minimum, as documented) while the brute force of the whole window
    /// took the end: the two references are equally near, and the next scan takes the closer.
    #[test]
    fn follows_a_local_minimum_where_two_are_equally_near() {
        let lengths = [3.0, 3.0];
        let turns = [0.0, 0.249_479_405_313_706, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let (speed, offset) = (19.073_160_474_764_4, 1.838_594_542_487_448_4);
        let tr = random_spline(&lengths, &turns, speed);
        follow_guarantee_holds(&tr, offset).unwrap();
        // The former assertion (the window's global minimum at every update) fails here.
        let mut tracker = ReferenceTracker::new(&tr, ReferenceConfig::default()).unwrap();
        let mut worst = 0.0f64;
        for k in 0..=60 {
            let t = tr.end_time() * f64::from(k) / 60.0;
            let on = path_point(&tr, t, 10.0, Point::x());
            let q = on.position + Point::new(-on.tangent.y, on.tangent.x) * offset;
            let t0 = tracker.time();
            let found = (tracker.update(&tr, &q).position - q).norm();
            let t1 = (t0 + tracker.config().horizon).min(tr.end_time());
            worst = worst.max(found - brute_force(&tr, &q, t0, t1, 2000).1);
        }
        assert!(worst > 1e-9 && worst < 1e-8, "{worst}");
    }

    proptest! {
        #![proptest_config(estop_test_support::config(32))]

        /// Global closest point (reset) against brute-force sampling on random splines.
        #[test]
        fn closest_point_matches_brute_force(
            lengths in proptest::collection::vec(2.0f64..10.0, 2..8),
            turns in proptest::collection::vec(-0.5f64..0.5, 8),
            speed in 2.0f64..20.0,
            qx in -5.0f64..60.0, qy in -20.0f64..20.0,
        ) {
            let tr = random_spline(&lengths, &turns, speed);
            let q = Point::new(qx, qy);
            let mut tracker = ReferenceTracker::new(&tr, ReferenceConfig::default()).unwrap();
            tracker.reset(&tr, &q);
            let found = (tr.state(tracker.time()).position - q).norm();
            let (_, brute) = brute_force(&tr, &q, tr.start_time(), tr.end_time(), 8000);
            // Never worse than the dense sampling (up to its own resolution), and a true
            // stationary point or an end.
            prop_assert!(found <= brute + 1e-9, "found {} brute {}", found, brute);
        }

        /// Following a point that moves along the path with a lateral offset: every update
        /// keeps the tracker's documented guarantee ([`follow_guarantee_holds`]).
        #[test]
        fn tracking_matches_brute_force(
            lengths in proptest::collection::vec(3.0f64..10.0, 2..8),
            turns in proptest::collection::vec(-0.3f64..0.3, 8),
            speed in 2.0f64..20.0,
            offset in -2.0f64..2.0,
        ) {
            let tr = random_spline(&lengths, &turns, speed);
            if let Err(e) = follow_guarantee_holds(&tr, offset) {
                prop_assert!(false, "{}", e);
            }
        }

        /// The pruned scan finds exactly the full scan's time (same bits), for points on,
        /// beside and far from random splines, windows anywhere, and the whole-span search.
        #[test]
        fn pruned_scan_equals_the_full_scan(
            lengths in proptest::collection::vec(0.5f64..30.0, 1..10),
            turns in proptest::collection::vec(-1.5f64..1.5, 10),
            speed in 0.5f64..40.0,
            qx in -50.0f64..150.0, qy in -80.0f64..80.0,
            start in 0.0f64..1.0, horizon in 0.01f64..5.0,
            samples in 2usize..200,
            near in proptest::bool::ANY,
        ) {
            let tr = random_spline(&lengths, &turns, speed);
            let t0 = tr.start_time() + start * tr.duration();
            let t1 = (t0 + horizon).min(tr.end_time());
            let q = if near {
                tr.state(t0 + 0.3 * (t1 - t0)).position + Point::new(qx, qy) * 0.01
            } else {
                Point::new(qx, qy)
            };
            prop_assert_eq!(
                closest_in(&tr, &q, t0, t1, samples).to_bits(),
                closest_in_full(&tr, &q, t0, t1, samples).to_bits()
            );
            let (a, b) = (tr.start_time(), tr.end_time());
            prop_assert_eq!(
                closest_in(&tr, &q, a, b, samples * 4).to_bits(),
                closest_in_full(&tr, &q, a, b, samples * 4).to_bits()
            );
        }

        /// The tracker against a search from scratch at every update (the pruned scan of the
        /// window from the previous time, the previous tangent and curvature), on random
        /// splines (to their stationary ends) followed at an offset: the same bits when it
        /// scans; when it follows, a local minimum of the distance within one sample spacing,
        /// at least as stationary and as close as the scan's when both found the same root
        /// (the scan may instead take another minimum of the window, a closer part of the path
        /// or its end, which following reaches at the next scan).
        #[test]
        fn the_tracker_matches_a_search_from_scratch(
            lengths in proptest::collection::vec(1.0f64..20.0, 1..8),
            turns in proptest::collection::vec(-0.5f64..0.5, 8),
            speed in 1.0f64..30.0,
            offset in -2.0f64..2.0,
            noise in proptest::collection::vec(-0.05f64..0.05, 64),
        ) {
            // Stops a car can make (at most 12 m/s² on average): shorter ones bend their
            // splines into wiggles with nearby minima of the distance, where following and
            // scanning may each keep a different one.
            prop_assume!(speed * speed / (2.0 * lengths.iter().sum::<f64>()) <= 12.0);
            let tr = random_spline(&lengths, &turns, speed);
            let cfg = ReferenceConfig::default();
            let spacing = cfg.horizon / cfg.samples as f64;
            let mut tracker = ReferenceTracker::new(&tr, cfg).unwrap();
            let mut time = tr.start_time();
            let mut tangent = tracker.tangent;
            let steps = 300;
            for k in 0..=steps + 4 {
                let t = tr.end_time() * (k.min(steps) as f64 / steps as f64);
                let on = previous::path_point(&tr, t, cfg.max_curvature, Point::x());
                let jitter = noise[k % noise.len()];
                let q = on.position + Point::new(-on.tangent.y, on.tangent.x) * (offset + jitter);
                let point = tracker.update(&tr, &q);
                let t0 = time.clamp(tr.start_time(), tr.end_time());
                let t1 = (t0 + cfg.horizon).min(tr.end_time());
                let found = closest_in(&tr, &q, t0, t1, cfg.samples);
                let expected = previous::path_point(&tr, found, cfg.max_curvature, tangent);
                prop_assert_eq!(path_point(&tr, found, cfg.max_curvature, tangent), expected);
                if tracker.scan_due == SCAN_EVERY - 1 {
                    prop_assert_eq!(point, expected, "step {} (a scan)", k);
                } else {
                    // A local minimum: no closer at ±1 µs, within one spacing of t0.
                    let d = (point.position - q).norm();
                    for dt in [-1e-6, 1e-6] {
                        let near = tr.state((point.time + dt).clamp(t0, t1)).position;
                        prop_assert!((near - q).norm() >= d - 1e-12, "step {}", k);
                    }
                    prop_assert!(point.time > t0 && point.time <= t0 + spacing + 1e-12);
                    if (found - point.time).abs() < 1e-6 {
                        // The same root (within what the scan's refinement, which can stop
                        // short of it after 30 bisections, leaves): as stationary, and no
                        // farther from q.
                        let (g_follow, _) = stationarity(&tr, &q, 0, point.time);
                        let (g_scan, _) = stationarity(&tr, &q, 0, found);
                        let scale = 1e-12 * (1.0 + q.norm()) * (1.0 + expected.speed);
                        prop_assert!(
                            g_follow.abs() <= g_scan.abs() + scale,
                            "step {}: g {} against the scan's {}", k, g_follow, g_scan
                        );
                        let closer = (point.position - q).norm() - (expected.position - q).norm();
                        prop_assert!(closer <= 1e-12 * (1.0 + q.norm()), "step {}: {}", k, closer);
                    }
                }
                time = point.time.max(t0);
                tangent = point.tangent;
            }
        }

        /// The speed bound holds: no two samples of a random spline are farther apart than
        /// the bound times their time difference.
        #[test]
        fn speed_bound_bounds_the_motion(
            lengths in proptest::collection::vec(0.5f64..30.0, 1..10),
            turns in proptest::collection::vec(-1.5f64..1.5, 10),
            speed in 0.5f64..40.0,
        ) {
            let tr = random_spline(&lengths, &turns, speed);
            let v = speed_bound(&tr, tr.start_time(), tr.end_time());
            let n = 500;
            let dt = tr.duration() / n as f64;
            for k in 0..n {
                let t = tr.start_time() + dt * k as f64;
                let step = (tr.state(t + dt).position - tr.state(t).position).norm();
                prop_assert!(step <= v * dt * (1.0 + 1e-9), "{} > {}", step, v * dt);
                prop_assert!(tr.state(t).speed() <= v * (1.0 + 1e-12));
            }
        }
    }
}
