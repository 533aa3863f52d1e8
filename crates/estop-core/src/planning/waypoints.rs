//! A validated chain of waypoints: the safe path the vehicle must follow to its stop.

use crate::error::{Domain, Error, Result};

/// A point (or vector) in the world frame, m.
pub type Point = nalgebra::Vector2<f64>;

/// A chain of at least two finite waypoints with no two consecutive ones closer than
/// [`Waypoints::MIN_SPACING`], together with the cumulative chord distance to each.
///
/// Consecutive duplicates are **rejected**, not dropped: a repeated waypoint is a sign of a fault
/// upstream and silently changing the path would hide it. Callers that want to drop them can use
/// [`Waypoints::new_dropping_duplicates`], which says how many it removed.
#[derive(Debug, Clone, PartialEq)]
pub struct Waypoints {
    points: Vec<Point>,
    cumulative: Vec<f64>,
}

impl Waypoints {
    /// Smallest accepted distance between consecutive waypoints, m.
    pub const MIN_SPACING: f64 = 1e-3;
    /// Largest accepted number of waypoints. A stop is at most a few hundred metres; this bound
    /// keeps memory and solve time bounded whatever arrives.
    pub const MAX_POINTS: usize = 100_000;
    /// Largest accepted coordinate magnitude, m. Paths are in a local frame; anything larger is
    /// a frame or units error and would lose precision.
    pub const MAX_COORDINATE: f64 = 1e7;

    /// Validates `points` (argument name `waypoints`).
    pub fn new(points: Vec<Point>) -> Result<Self> {
        Self::check_shape(&points)?;
        let mut cumulative = Vec::with_capacity(points.len());
        let mut total = 0.0;
        cumulative.push(0.0);
        for (i, pair) in points.windows(2).enumerate() {
            if let [p, q] = pair {
                let d = (q - p).norm();
                if d < Self::MIN_SPACING {
                    return Err(Error::invalid(
                        Domain::Planning,
                        "waypoints",
                        format!(
                            "waypoints {i} and {} are {d:.3e} m apart; consecutive waypoints must be \
                             at least {} m apart (duplicates are rejected)",
                            i + 1,
                            Self::MIN_SPACING
                        ),
                    ));
                }
                total += d;
                cumulative.push(total);
            }
        }
        Ok(Waypoints { points, cumulative })
    }

    /// Like [`Waypoints::new`], but drops every waypoint closer than [`Waypoints::MIN_SPACING`]
    /// to the last one kept. Returns the chain and the number of points dropped.
    pub fn new_dropping_duplicates(points: Vec<Point>) -> Result<(Self, usize)> {
        Self::check_shape(&points)?;
        let before = points.len();
        let mut kept: Vec<Point> = Vec::with_capacity(before);
        for p in points {
            match kept.last() {
                Some(last) if (p - last).norm() < Self::MIN_SPACING => {}
                _ => kept.push(p),
            }
        }
        let dropped = before - kept.len();
        Ok((Self::new(kept)?, dropped))
    }

    /// Builds from `[x, y]` pairs.
    pub fn from_xy(xy: &[[f64; 2]]) -> Result<Self> {
        Self::new(xy.iter().map(|&[x, y]| Point::new(x, y)).collect())
    }

    fn check_shape(points: &[Point]) -> Result<()> {
        let invalid = |reason: String| Err(Error::invalid(Domain::Planning, "waypoints", reason));
        if points.len() < 2 {
            return invalid(format!("need at least 2 waypoints, got {}", points.len()));
        }
        if points.len() > Self::MAX_POINTS {
            return invalid(format!(
                "at most {} waypoints are accepted, got {}",
                Self::MAX_POINTS,
                points.len()
            ));
        }
        if let Some((i, p)) = points
            .iter()
            .enumerate()
            .find(|(_, p)| !(p.x.is_finite() && p.y.is_finite()))
        {
            return invalid(format!("waypoint {i} is not finite: ({}, {})", p.x, p.y));
        }
        if let Some((i, p)) = points
            .iter()
            .enumerate()
            .find(|(_, p)| p.x.abs().max(p.y.abs()) > Self::MAX_COORDINATE)
        {
            return invalid(format!(
                "waypoint {i} = ({}, {}) is beyond ±{} m",
                p.x,
                p.y,
                Self::MAX_COORDINATE
            ));
        }
        Ok(())
    }

    /// The waypoints.
    pub fn points(&self) -> &[Point] {
        &self.points
    }

    /// Number of waypoints (at least 2).
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Always false: a chain has at least two points.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Cumulative chord distance d_k from the first waypoint to waypoint k (d_0 = 0), m.
    pub fn cumulative_distance(&self) -> &[f64] {
        &self.cumulative
    }

    /// Total chord length Δx of eq. (11), m.
    pub fn length(&self) -> f64 {
        self.cumulative.last().copied().unwrap_or(0.0)
    }

    /// The first waypoint.
    pub fn first(&self) -> Point {
        self.points.first().copied().unwrap_or_else(Point::zeros)
    }

    /// The last waypoint.
    pub fn last(&self) -> Point {
        self.points.last().copied().unwrap_or_else(Point::zeros)
    }

    /// Heading of the first segment, rad (counter-clockwise from +x).
    pub fn initial_heading(&self) -> f64 {
        match self.points.as_slice() {
            [p, q, ..] => (q.y - p.y).atan2(q.x - p.x),
            _ => 0.0,
        }
    }
}

/// The path from `position` on: `position`, then the points of `path` more than `min_ahead`
/// ahead of it along `heading` (their projection on (cos ψ, sin ψ) from `position`), in order.
/// What a stop is planned along from the vehicle's current state: the waypoints it has passed,
/// or is too close to, are dropped.
pub fn path_ahead(position: Point, heading: f64, path: &[Point], min_ahead: f64) -> Vec<Point> {
    let direction = Point::new(heading.cos(), heading.sin());
    let mut points = Vec::with_capacity(path.len() + 1);
    points.push(position);
    points.extend(
        path.iter()
            .filter(|q| (*q - position).dot(&direction) > min_ahead)
            .copied(),
    );
    points
}

#[cfg(test)]
mod path_ahead_tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn drops_what_is_behind_or_too_close() {
        let path: Vec<Point> = (0..6)
            .map(|i| Point::new(10.0 * f64::from(i), 0.0))
            .collect();
        let ahead = path_ahead(Point::new(20.3, 0.4), 0.0, &path, 0.5);
        assert_eq!(
            ahead,
            vec![
                Point::new(20.3, 0.4),
                Point::new(30.0, 0.0),
                Point::new(40.0, 0.0),
                Point::new(50.0, 0.0)
            ]
        );
        // Heading north: only the projection on +y counts.
        let ahead = path_ahead(
            Point::new(0.0, 0.0),
            std::f64::consts::FRAC_PI_2,
            &path,
            0.5,
        );
        assert_eq!(ahead, vec![Point::new(0.0, 0.0)]);
    }

    proptest! {
        /// The start, then exactly the points whose projection exceeds `min_ahead`, in order.
        #[test]
        fn keeps_exactly_the_points_ahead(
            xy in proptest::collection::vec((-50.0f64..50.0, -50.0f64..50.0), 0..20),
            px in -20.0f64..20.0,
            py in -20.0f64..20.0,
            heading in -4.0f64..4.0,
            min_ahead in 0.0f64..5.0,
        ) {
            let path: Vec<Point> = xy.iter().map(|&(x, y)| Point::new(x, y)).collect();
            let position = Point::new(px, py);
            let ahead = path_ahead(position, heading, &path, min_ahead);
            prop_assert_eq!(ahead.first(), Some(&position));
            // The projection written out independently; within 1e-9 m of the boundary the
            // two roundings may disagree, so only points clear of it are judged.
            let projection = |q: &Point| (q.x - px) * heading.cos() + (q.y - py) * heading.sin();
            let kept = ahead.get(1..).unwrap_or(&[]);
            for q in &path {
                if projection(q) > min_ahead + 1e-9 {
                    prop_assert!(kept.contains(q), "{q:?} is ahead");
                } else if projection(q) < min_ahead - 1e-9 {
                    prop_assert!(!kept.contains(q), "{q:?} is not ahead");
                }
            }
            // A subsequence of the path: in its order, nothing added.
            let mut rest = path.iter();
            prop_assert!(kept.iter().all(|q| rest.any(|p| p == q)));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cumulative_distance_is_the_chord_sum() {
        let w = Waypoints::from_xy(&[[0.0, 0.0], [3.0, 4.0], [3.0, 10.0]]).unwrap();
        assert_eq!(w.cumulative_distance(), &[0.0, 5.0, 11.0]);
        assert_eq!(w.length(), 11.0);
        assert!((w.initial_heading() - (4.0f64).atan2(3.0)).abs() < 1e-15);
    }

    #[test]
    fn rejects_bad_chains() {
        for bad in [
            vec![[0.0, 0.0]],
            vec![[0.0, 0.0], [f64::NAN, 1.0]],
            vec![[0.0, 0.0], [1.0, 1.0], [1.0, 1.0]],
            vec![[0.0, 0.0], [1e12, 0.0]],
        ] {
            let e = Waypoints::from_xy(&bad).unwrap_err();
            assert_eq!(e.argument(), Some("waypoints"), "{e}");
        }
    }

    #[test]
    fn dropping_duplicates_says_how_many() {
        let pts = [[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 1e-5], [2.0, 0.0]]
            .iter()
            .map(|&[x, y]| Point::new(x, y))
            .collect();
        let (w, dropped) = Waypoints::new_dropping_duplicates(pts).unwrap();
        assert_eq!((w.len(), dropped), (3, 2));
    }
}
