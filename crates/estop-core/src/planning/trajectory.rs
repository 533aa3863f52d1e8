//! The planned trajectory: piecewise quintic in x and y over shared knot times, and everything a
//! planner, a controller or a plot evaluates on it.

use super::polynomial::{Quintic, derivatives, jerk_cost, value, value_rate_acceleration};
use super::waypoints::Point;
use crate::error::{Domain, Error, Result};

/// One segment of a trajectory: both axes over the same local time τ ∈ [0, `duration`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// Duration T_i, s.
    pub duration: f64,
    /// x(τ) coefficients, ascending powers.
    pub x: Quintic,
    /// y(τ) coefficients, ascending powers.
    pub y: Quintic,
}

/// Position and derivatives of a trajectory at one time (world frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryState {
    /// Time, s (after clamping to the trajectory's span).
    pub time: f64,
    /// Position, m.
    pub position: Point,
    /// Velocity, m/s.
    pub velocity: Point,
    /// Acceleration, m/s².
    pub acceleration: Point,
    /// Jerk, m/s³.
    pub jerk: Point,
    /// Snap (fourth derivative), m/s⁴.
    pub snap: Point,
}

/// Speeds below this are treated as standstill when dividing by the speed, m/s.
pub const STANDSTILL_SPEED: f64 = 1e-9;

impl TrajectoryState {
    /// Speed |v|, m/s.
    pub fn speed(&self) -> f64 {
        self.velocity.norm()
    }

    /// Tangential acceleration v·a/|v| (negative when braking), m/s²; zero at standstill.
    pub fn tangential_acceleration(&self) -> f64 {
        let s = self.speed();
        if s < STANDSTILL_SPEED {
            0.0
        } else {
            self.velocity.dot(&self.acceleration) / s
        }
    }

    /// Signed lateral (normal) acceleration (v × a)/|v|, positive to the left, m/s²; zero at
    /// standstill.
    pub fn lateral_acceleration(&self) -> f64 {
        let s = self.speed();
        if s < STANDSTILL_SPEED {
            0.0
        } else {
            cross(&self.velocity, &self.acceleration) / s
        }
    }

    /// Signed curvature κ = (v × a)/|v|³ (eq. 17 as 1/R), positive to the left, 1/m; zero at
    /// standstill.
    pub fn curvature(&self) -> f64 {
        let s = self.speed();
        if s < STANDSTILL_SPEED {
            0.0
        } else {
            signed_curvature(&self.velocity, &self.acceleration, s, f64::INFINITY)
        }
    }

    /// Magnitude of the acceleration vector, m/s² (the quantity of eq. 20 per unit mass).
    pub fn acceleration_magnitude(&self) -> f64 {
        self.acceleration.norm()
    }
}

/// Eq. (17) as 1/R: the signed curvature (v × a)/|v|³ of a motion with velocity `velocity`
/// (of norm `speed` > 0) and acceleration `acceleration`, positive to the left, 1/m, clamped to
/// ±`limit` (infinite: not clamped) without dividing where the ratio would exceed it. The
/// tracking reference and the planned trajectory's states share it.
pub fn signed_curvature(velocity: &Point, acceleration: &Point, speed: f64, limit: f64) -> f64 {
    clamp_ratio(cross(velocity, acceleration), speed * speed * speed, limit)
}

/// n / d clamped to ±`limit` (d ≥ 0), the sign of n, without the division when it would
/// exceed the limit (d may underflow to 0 where the velocity vanishes).
pub fn clamp_ratio(n: f64, d: f64, limit: f64) -> f64 {
    if n.abs() >= limit * d {
        if n == 0.0 { 0.0 } else { limit.copysign(n) }
    } else {
        n / d
    }
}

/// z-component of the 2-D cross product.
pub fn cross(u: &Point, v: &Point) -> f64 {
    u.x * v.y - u.y * v.x
}

/// A piecewise-polynomial 2-D trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    knot_times: Vec<f64>,
    segments: Vec<Segment>,
}

/// Uniform samples per segment used to bracket a peak before refining it.
pub const PEAK_SAMPLES_PER_SEGMENT: usize = 24;
/// Best samples refined per quantity: a peak that is not among the best few samples cannot
/// overtake them by more than the curvature of the quantity over one sample interval.
pub const PEAK_CANDIDATES: usize = 3;
/// Golden-section iterations refining a peak (the bracket shrinks by 0.618 each: 32 iterations
/// narrow it to 2e-7 of a sample interval, far below what a smooth maximum can tell apart).
const PEAK_REFINE_ITERATIONS: usize = 32;

/// A segment's best sample of one quantity: where a refinement starts.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    segment: usize,
    tau: f64,
    value: f64,
}

impl Candidate {
    const NONE: Candidate = Candidate {
        segment: 0,
        tau: 0.0,
        value: f64::NEG_INFINITY,
    };
}

/// Keeps `list` as the best candidates in decreasing value (one per segment by construction).
fn insert_candidate(list: &mut [Candidate; PEAK_CANDIDATES], c: Candidate) {
    if let Some(last) = list.last_mut()
        && c.value > last.value
    {
        *last = c;
        list.sort_by(|x, y| y.value.total_cmp(&x.value));
    }
}

impl Trajectory {
    /// Builds a trajectory from its knot times and segments; segment i spans
    /// [knot_times[i], knot_times[i+1]] and its duration must match.
    pub fn new(knot_times: Vec<f64>, segments: Vec<Segment>) -> Result<Self> {
        check_knot_times(&knot_times, segments.len() + 1)?;
        for (i, (s, w)) in segments.iter().zip(knot_times.windows(2)).enumerate() {
            if let [t0, t1] = w {
                let expected = t1 - t0;
                if (s.duration - expected).abs() > 1e-12 * expected.max(1.0) {
                    return Err(Error::invalid(
                        Domain::Planning,
                        "segments",
                        format!(
                            "segment {i} lasts {} s but its knots span {expected} s",
                            s.duration
                        ),
                    ));
                }
            }
            if !s.x.iter().chain(s.y.iter()).all(|c| c.is_finite()) {
                return Err(Error::invalid(
                    Domain::Planning,
                    "segments",
                    format!("segment {i} has non-finite coefficients"),
                ));
            }
        }
        Ok(Trajectory {
            knot_times,
            segments,
        })
    }

    /// The same trajectory delayed by `offset` seconds: the same segments, every knot time
    /// plus `offset` (state(t + offset) of the result is state(t) of `self`). A plan made at a
    /// later time is put on the clock of an earlier one this way.
    pub fn shifted(&self, offset: f64) -> Result<Self> {
        let knots = self.knot_times.iter().map(|t| t + offset).collect();
        Trajectory::new(knots, self.segments.clone())
    }

    /// Knot times (one per waypoint), s.
    pub fn knot_times(&self) -> &[f64] {
        &self.knot_times
    }

    /// The segments.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// Time of the first knot, s.
    pub fn start_time(&self) -> f64 {
        self.knot_times.first().copied().unwrap_or(0.0)
    }

    /// Time of the last knot, s.
    pub fn end_time(&self) -> f64 {
        self.knot_times.last().copied().unwrap_or(0.0)
    }

    /// Duration from the first to the last knot, s.
    pub fn duration(&self) -> f64 {
        self.end_time() - self.start_time()
    }

    /// Segment index and local time of `t`, clamped to the trajectory's span.
    pub fn locate(&self, t: f64) -> (usize, f64) {
        let last = self.segments.len().saturating_sub(1);
        let t = t.clamp(self.start_time(), self.end_time());
        // First knot strictly greater than t, minus one, is the segment containing t.
        let i = self
            .knot_times
            .partition_point(|&k| k <= t)
            .saturating_sub(1)
            .min(last);
        let t0 = self.knot_times.get(i).copied().unwrap_or(0.0);
        (i, t - t0)
    }

    /// [`Trajectory::locate`] starting the search at segment `hint` (any index; pass the
    /// segment returned for an earlier time when stepping forward): a short walk instead of a
    /// binary search. Returns exactly what `locate` returns.
    pub fn locate_from(&self, hint: usize, t: f64) -> (usize, f64) {
        let last = self.segments.len().saturating_sub(1);
        let t = t.clamp(self.start_time(), self.end_time());
        let knot = |i: usize| self.knot_times.get(i).copied().unwrap_or(f64::INFINITY);
        let mut i = hint.min(last);
        while i > 0 && knot(i) > t {
            i -= 1;
        }
        while i < last && knot(i + 1) <= t {
            i += 1;
        }
        let t0 = self.knot_times.get(i).copied().unwrap_or(0.0);
        (i, t - t0)
    }

    /// Position at `t` with the segment search started at `hint` ([`Trajectory::locate_from`]);
    /// returns the segment used and the position, bit-identical to `state(t).position`.
    pub fn position_from(&self, hint: usize, t: f64) -> (usize, Point) {
        let t = if t.is_nan() { self.start_time() } else { t };
        let (i, tau) = self.locate_from(hint, t);
        match self.segments.get(i) {
            Some(s) => (i, Point::new(value(&s.x, tau), value(&s.y, tau))),
            None => (i, Point::zeros()),
        }
    }

    /// Position, velocity and acceleration at `t` with the segment search started at `hint`;
    /// bit-identical to those of `state(t)`.
    pub fn kinematics_from(&self, hint: usize, t: f64) -> (usize, [Point; 3]) {
        let t = if t.is_nan() { self.start_time() } else { t };
        let (i, tau) = self.locate_from(hint, t);
        match self.segments.get(i) {
            Some(s) => {
                let [x, vx, ax] = value_rate_acceleration(&s.x, tau);
                let [y, vy, ay] = value_rate_acceleration(&s.y, tau);
                (
                    i,
                    [Point::new(x, y), Point::new(vx, vy), Point::new(ax, ay)],
                )
            }
            None => (i, [Point::zeros(); 3]),
        }
    }

    /// Position and derivatives at time `t`. Times outside the span are clamped to it: before
    /// the start the state is the start state, after the end the end state (at rest for a stop).
    /// A NaN time evaluates at the start.
    pub fn state(&self, t: f64) -> TrajectoryState {
        let t = if t.is_nan() { self.start_time() } else { t };
        let (i, tau) = self.locate(t);
        match self.segments.get(i) {
            Some(s) => segment_state(s, tau, self.knot_times.get(i).copied().unwrap_or(0.0)),
            None => TrajectoryState {
                time: t,
                position: Point::zeros(),
                velocity: Point::zeros(),
                acceleration: Point::zeros(),
                jerk: Point::zeros(),
                snap: Point::zeros(),
            },
        }
    }

    /// State at local time `tau` of segment `index` (clamped to the segment).
    pub fn segment_state(&self, index: usize, tau: f64) -> Option<TrajectoryState> {
        let s = self.segments.get(index)?;
        let t0 = self.knot_times.get(index).copied()?;
        Some(segment_state(s, tau.clamp(0.0, s.duration), t0))
    }

    /// Sum over both axes of ∫ jerk² dt, exact.
    pub fn jerk_cost(&self) -> f64 {
        self.segments
            .iter()
            .map(|s| jerk_cost(&s.x, s.duration) + jerk_cost(&s.y, s.duration))
            .sum()
    }

    /// Arc length from the start to time `t` (clamped), m: 8-point Gauss-Legendre per segment,
    /// exact to rounding for the smooth speeds of a stop.
    pub fn arc_length(&self, t: f64) -> f64 {
        let (index, tau) = self.locate(t);
        let mut length = 0.0;
        for (i, s) in self.segments.iter().enumerate() {
            if i < index {
                length += segment_arc_length(s, s.duration);
            } else {
                length += segment_arc_length(s, tau);
                break;
            }
        }
        length
    }

    /// Total arc length, m.
    pub fn length(&self) -> f64 {
        self.arc_length(self.end_time())
    }

    /// Time and value of the largest `f(state)` over the trajectory (see [`Trajectory::peaks`]).
    pub fn peak(&self, f: impl Fn(&TrajectoryState) -> f64) -> (f64, f64) {
        let [p] = self.peaks(|s| [f(s)]);
        p
    }

    /// Time and value of the largest of each of the N quantities `f(state)` over the trajectory,
    /// in one pass.
    ///
    /// Every segment is sampled at [`PEAK_SAMPLES_PER_SEGMENT`] + 1 evenly spaced points; for each
    /// quantity the [`PEAK_CANDIDATES`] best samples (in different segments or far enough apart)
    /// are refined by golden-section search over the two sample intervals around them. The
    /// result is never below the best sample. NaN values count as −∞.
    pub fn peaks<const N: usize>(
        &self,
        f: impl Fn(&TrajectoryState) -> [f64; N],
    ) -> [(f64, f64); N] {
        self.peaks_sampled(PEAK_SAMPLES_PER_SEGMENT, f)
    }

    /// [`Trajectory::peaks`] with `samples` intervals per segment (at least 2): fewer samples
    /// are cheaper and suit screening many candidate plans whose peaks are broad.
    pub fn peaks_sampled<const N: usize>(
        &self,
        samples: usize,
        f: impl Fn(&TrajectoryState) -> [f64; N],
    ) -> [(f64, f64); N] {
        let samples = samples.max(2);
        let value = |state: &TrajectoryState| {
            f(state).map(|v| if v.is_nan() { f64::NEG_INFINITY } else { v })
        };
        let mut candidates = [[Candidate::NONE; PEAK_CANDIDATES]; N];
        for (i, s) in self.segments.iter().enumerate() {
            let t0 = self.knot_times.get(i).copied().unwrap_or(0.0);
            let h = s.duration / samples as f64;
            let mut segment_best = [Candidate::NONE; N];
            for k in 0..=samples {
                let tau = k as f64 * h;
                let values = value(&segment_state(s, tau, t0));
                for (best, v) in segment_best.iter_mut().zip(values) {
                    if v > best.value {
                        *best = Candidate {
                            segment: i,
                            tau,
                            value: v,
                        };
                    }
                }
            }
            for (list, best) in candidates.iter_mut().zip(segment_best) {
                insert_candidate(list, best);
            }
        }
        let mut out = [(self.start_time(), f64::NEG_INFINITY); N];
        for (q, (list, best)) in candidates.iter().zip(out.iter_mut()).enumerate() {
            for c in list.iter().filter(|c| c.value > f64::NEG_INFINITY) {
                let (Some(s), Some(t0)) =
                    (self.segments.get(c.segment), self.knot_times.get(c.segment))
                else {
                    continue;
                };
                let h = s.duration / samples as f64;
                let component = |tau: f64| {
                    value(&segment_state(s, tau, *t0))
                        .get(q)
                        .copied()
                        .unwrap_or(f64::NEG_INFINITY)
                };
                let (tau, v) = golden_max(
                    &component,
                    (c.tau - h).max(0.0),
                    (c.tau + h).min(s.duration),
                    (c.tau, c.value),
                );
                if v > best.1 {
                    *best = (t0 + tau, v);
                }
            }
        }
        out
    }

    /// Samples `f(state)` at `count` evenly spaced times over the span (both ends included).
    pub fn sample_times(&self, count: usize) -> Vec<f64> {
        let (t0, t1) = (self.start_time(), self.end_time());
        match count {
            0 => Vec::new(),
            1 => vec![t0],
            _ => (0..count)
                .map(|k| t0 + (t1 - t0) * k as f64 / (count - 1) as f64)
                .collect(),
        }
    }
}

/// Golden-section refinement of a maximum bracketed in [lo, hi], never returning less than the
/// sampled best `(tau, value)`.
fn golden_max(
    value: &impl Fn(f64) -> f64,
    mut lo: f64,
    mut hi: f64,
    sampled: (f64, f64),
) -> (f64, f64) {
    const INV_PHI: f64 = 0.618_033_988_749_894_8;
    let mut best = sampled;
    let mut x1 = hi - INV_PHI * (hi - lo);
    let mut x2 = lo + INV_PHI * (hi - lo);
    let (mut f1, mut f2) = (value(x1), value(x2));
    for _ in 0..PEAK_REFINE_ITERATIONS {
        if f1 < f2 {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + INV_PHI * (hi - lo);
            f2 = value(x2);
        } else {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - INV_PHI * (hi - lo);
            f1 = value(x1);
        }
    }
    for (x, f) in [(x1, f1), (x2, f2)] {
        if f > best.1 {
            best = (x, f);
        }
    }
    best
}

fn segment_state(s: &Segment, tau: f64, t0: f64) -> TrajectoryState {
    let dx = derivatives(&s.x, tau);
    let dy = derivatives(&s.y, tau);
    TrajectoryState {
        time: t0 + tau,
        position: Point::new(dx[0], dy[0]),
        velocity: Point::new(dx[1], dy[1]),
        acceleration: Point::new(dx[2], dy[2]),
        jerk: Point::new(dx[3], dy[3]),
        snap: Point::new(dx[4], dy[4]),
    }
}

/// 8-point Gauss-Legendre nodes and weights on [−1, 1].
const GAUSS_8: [(f64, f64); 8] = [
    (-0.960_289_856_497_536_3, 0.101_228_536_290_376_26),
    (-0.796_666_477_413_626_7, 0.222_381_034_453_374_47),
    (-0.525_532_409_916_329, 0.313_706_645_877_887_3),
    (-0.183_434_642_495_649_8, 0.362_683_783_378_362),
    (0.183_434_642_495_649_8, 0.362_683_783_378_362),
    (0.525_532_409_916_329, 0.313_706_645_877_887_3),
    (0.796_666_477_413_626_7, 0.222_381_034_453_374_47),
    (0.960_289_856_497_536_3, 0.101_228_536_290_376_26),
];

fn segment_arc_length(s: &Segment, tau_end: f64) -> f64 {
    // Two panels so the integrand |v| (smooth but not polynomial) is integrated to ~1e-12.
    let panels = 2;
    let width = tau_end / panels as f64;
    let mut length = 0.0;
    for p in 0..panels {
        let mid = width * (p as f64 + 0.5);
        for (node, weight) in GAUSS_8 {
            let tau = mid + 0.5 * width * node;
            let vx = derivatives(&s.x, tau)[1];
            let vy = derivatives(&s.y, tau)[1];
            length += 0.5 * width * weight * vx.hypot(vy);
        }
    }
    length
}

/// Checks knot times: `expected` of them, finite, strictly increasing (argument `knot_times`).
pub(crate) fn check_knot_times(knot_times: &[f64], expected: usize) -> Result<()> {
    let invalid = |reason: String| Err(Error::invalid(Domain::Planning, "knot_times", reason));
    if knot_times.len() != expected {
        return invalid(format!(
            "need one knot time per waypoint ({expected}), got {}",
            knot_times.len()
        ));
    }
    if let Some((i, t)) = knot_times.iter().enumerate().find(|(_, t)| !t.is_finite()) {
        return invalid(format!("knot time {i} is not finite: {t}"));
    }
    let limit = crate::error::MAX_MAGNITUDE;
    if let Some((i, t)) = knot_times.iter().enumerate().find(|(_, t)| t.abs() > limit) {
        return invalid(format!("knot time {i} = {t} s is beyond ±{limit:e} s"));
    }
    for (i, w) in knot_times.windows(2).enumerate() {
        if let [a, b] = w {
            // A segment shorter than a microsecond is a timing error, and would make the QP
            // numerically singular.
            if b - a < 1e-6 {
                return invalid(format!(
                    "knot times must increase by at least 1e-6 s; knot {} = {b} follows {a}",
                    i + 1
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod shift_tests {
    use crate::planning::{StopOptions, Waypoints, plan_stop};

    /// A shifted trajectory is the same curve on a later clock: bit for bit at the knots'
    /// local times, and a bad offset is a typed error naming the knots.
    #[test]
    fn shifting_moves_the_clock_not_the_curve() {
        let w = Waypoints::from_xy(&[[0.0, 0.0], [10.0, 0.0], [20.0, 2.0], [40.0, 3.5]]).unwrap();
        let t = plan_stop(&w, 12.0, &StopOptions::paper())
            .unwrap()
            .trajectory;
        let s = t.shifted(1.5).unwrap();
        assert_eq!(s.segments(), t.segments());
        assert_eq!(s.start_time(), t.start_time() + 1.5);
        assert_eq!(s.end_time(), t.end_time() + 1.5);
        for k in 0..=40 {
            let tau = t.end_time() * f64::from(k) / 40.0;
            let (a, b) = (t.state(tau), s.state(tau + 1.5));
            assert!((a.position - b.position).norm() < 1e-9, "at {tau}");
            assert!((a.velocity - b.velocity).norm() < 1e-9, "at {tau}");
            assert!((a.acceleration - b.acceleration).norm() < 1e-9, "at {tau}");
        }
        assert_eq!(t.shifted(0.0).unwrap(), t);
        let e = t.shifted(f64::NAN).unwrap_err();
        assert_eq!(e.argument(), Some("knot_times"), "{e}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Five segments of unequal durations with arbitrary coefficients.
    fn pieces() -> Trajectory {
        let knots = vec![0.0, 0.7, 1.0, 2.5, 2.6, 4.0];
        let segments = knots
            .windows(2)
            .enumerate()
            .map(|(i, w)| {
                let f = i as f64;
                Segment {
                    duration: w[1] - w[0],
                    x: [f, 1.0 + f, -0.3 * f, 0.2, -0.05 * f, 0.01],
                    y: [-f, 0.5, 0.1 * f, -0.2 * f, 0.03, -0.004 * f],
                }
            })
            .collect();
        Trajectory::new(knots, segments).unwrap()
    }

    proptest! {
        /// The hinted lookups return exactly what `locate` and `state` return, from any hint,
        /// at any time (outside the span too).
        #[test]
        fn hinted_lookups_are_bit_identical(t in -1.0f64..5.0, hint in 0usize..8) {
            let tr = pieces();
            prop_assert_eq!(tr.locate_from(hint, t), tr.locate(t));
            let s = tr.state(t);
            let (i, p) = tr.position_from(hint, t);
            prop_assert_eq!(i, tr.locate(t).0);
            prop_assert_eq!(p, s.position);
            let (_, [q, v, a]) = tr.kinematics_from(hint, t);
            prop_assert_eq!((q, v, a), (s.position, s.velocity, s.acceleration));
        }
    }

    #[test]
    fn hinted_lookups_at_the_knots_and_nan() {
        let tr = pieces();
        for &k in tr.knot_times() {
            for hint in 0..6 {
                assert_eq!(tr.locate_from(hint, k), tr.locate(k));
                assert_eq!(tr.position_from(hint, k).1, tr.state(k).position);
            }
        }
        assert_eq!(tr.position_from(3, f64::NAN).1, tr.state(f64::NAN).position);
    }

    fn circle_arc() -> Trajectory {
        // x = cos(t), y = sin(t) approximated by one quintic Taylor segment is not a circle; use
        // a straight line at unit speed and a parabola instead, whose quantities are known.
        let seg = Segment {
            duration: 2.0,
            x: [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
            y: [0.0, 0.0, 0.5, 0.0, 0.0, 0.0],
        };
        Trajectory::new(vec![0.0, 2.0], vec![seg]).unwrap()
    }

    #[test]
    fn parabola_quantities() {
        let tr = circle_arc();
        // x = t, y = t²/2: v = (1, t), a = (0, 1), κ = 1/(1+t²)^{3/2}.
        let s = tr.state(1.0);
        assert!((s.curvature() - 1.0 / 2f64.powf(1.5)).abs() < 1e-14);
        assert!((s.lateral_acceleration() - 1.0 / 2f64.sqrt()).abs() < 1e-14);
        assert!((s.tangential_acceleration() - 1.0 / 2f64.sqrt()).abs() < 1e-14);
        // Arc length of y = x²/2 from 0 to 2: (x√(1+x²) + asinh x)/2.
        let exact = (2.0 * 5f64.sqrt() + 2f64.asinh()) / 2.0;
        assert!(
            (tr.length() - exact).abs() < 1e-10,
            "{}",
            tr.length() - exact
        );
        // Clamping.
        assert_eq!(tr.state(-1.0).position, tr.state(0.0).position);
        assert_eq!(tr.state(9.0).position, tr.state(2.0).position);
        assert_eq!(tr.state(f64::NAN).time, 0.0);
    }

    #[test]
    fn peak_finds_interior_maxima() {
        let tr = circle_arc();
        // |a_lat| = 1/sqrt(1+t²) peaks at t = 0; curvature likewise.
        let (t, v) = tr.peak(|s| -(s.time - 1.234_567).powi(2));
        assert!((t - 1.234_567).abs() < 1e-7 && v.abs() < 1e-12, "{t} {v}");
        let (t, _) = tr.peak(|s| s.curvature());
        assert!(t.abs() < 1e-12);
    }

    #[test]
    fn locate_is_consistent_at_knots() {
        let seg = |d: f64| Segment {
            duration: d,
            x: [0.0; 6],
            y: [0.0; 6],
        };
        let tr = Trajectory::new(vec![1.0, 2.0, 4.0], vec![seg(1.0), seg(2.0)]).unwrap();
        assert_eq!(tr.locate(1.0), (0, 0.0));
        assert_eq!(tr.locate(2.0), (1, 0.0));
        assert_eq!(tr.locate(4.0), (1, 2.0));
        assert_eq!(tr.locate(0.0), (0, 0.0));
        assert!(Trajectory::new(vec![0.0, 1.0], vec![seg(2.0)]).is_err());
        assert!(Trajectory::new(vec![0.0, 0.0], vec![seg(0.0)]).is_err());
    }
}
