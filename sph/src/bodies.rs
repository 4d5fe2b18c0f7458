//! Moving bodies as seen by the fluid: boundary particles whose positions and
//! velocities come from the body node every step (the fictitious domain of
//! DESIGN §2), the inside test (the outline's polygon) behind the start, the
//! penetration count and the guard,
//! and the force, torque and power the fluid exerts on each body.

use protocol::state::BodyState;

/// Force, torque and power of the fluid on one body, as on the wire.
pub use protocol::wire::BodyForce;

/// The bodies of a scene at the current time, with their particle id ranges.
#[derive(Debug, Clone, Default)]
pub struct BodySet {
    /// Name of each body.
    pub names: Vec<String>,
    /// State of each body at the current time.
    pub states: Vec<BodyState>,
    /// First particle id of each body (its particles have consecutive ids).
    pub first_id: Vec<u32>,
}

impl BodySet {
    /// A zero force on every body, in order (the forces before the first step).
    pub fn zero_forces(&self) -> Vec<BodyForce> {
        self.names
            .iter()
            .map(|n| BodyForce {
                body: n.clone(),
                ..BodyForce::default()
            })
            .collect()
    }

    /// True when the scene has no moving body.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// Body index and index within the body of a particle id, if it is a body particle.
    pub fn owner(&self, id: u32) -> Option<(usize, usize)> {
        self.first_id
            .iter()
            .zip(&self.states)
            .enumerate()
            .find(|(_, (first, s))| id >= **first && ((id - **first) as usize) < s.positions.len())
            .map(|(b, (first, _))| (b, (id - first) as usize))
    }

    /// Checks that new states match the bodies (names, counts, finite values).
    pub fn check(&self, states: &[BodyState]) -> Result<(), String> {
        if states.len() != self.states.len() {
            return Err(format!(
                "expected states of {} bodies, got {}",
                self.states.len(),
                states.len()
            ));
        }
        for ((name, old), new) in self.names.iter().zip(&self.states).zip(states) {
            if new.positions.len() != old.positions.len()
                || new.velocities.len() != old.positions.len()
                || new.surface.positions.len() != old.surface.positions.len()
            {
                return Err(format!(
                    "body {name:?}: {} particles and {} surface samples, expected {} and {}",
                    new.positions.len(),
                    new.surface.positions.len(),
                    old.positions.len(),
                    old.surface.positions.len()
                ));
            }
            let finite = new
                .positions
                .iter()
                .chain(&new.velocities)
                .chain(&new.surface.positions)
                .all(|v| v[0].is_finite() && v[1].is_finite());
            if !finite {
                return Err(format!("body {name:?}: non-finite position or velocity"));
            }
        }
        Ok(())
    }

    /// Whether `x` lies inside the closed outline of body `b`: the polygon
    /// through its surface samples, which go around the body in order
    /// (counter-clockwise). A crossing count, so it holds at any depth and
    /// for any shape, and knows nothing of the body's particles.
    pub fn encloses(&self, b: usize, x: [f64; 2]) -> bool {
        let s = &self.states[b].surface.positions;
        let mut inside = false;
        for (k, p) in s.iter().enumerate() {
            let q = s[(k + 1) % s.len()];
            if (p[1] > x[1]) != (q[1] > x[1])
                && x[0] < p[0] + (x[1] - p[1]) / (q[1] - p[1]) * (q[0] - p[0])
            {
                inside = !inside;
            }
        }
        inside
    }

    /// Distance from `x` to the outline of body `b` (the polygon through its
    /// surface samples).
    pub fn outline_distance(&self, b: usize, x: [f64; 2]) -> f64 {
        let s = &self.states[b].surface.positions;
        let mut nearest = f64::INFINITY;
        for (k, p) in s.iter().enumerate() {
            let q = s[(k + 1) % s.len()];
            let (d, e) = ([q[0] - p[0], q[1] - p[1]], [x[0] - p[0], x[1] - p[1]]);
            let length2 = d[0] * d[0] + d[1] * d[1];
            let t = if length2 > 0.0 {
                ((e[0] * d[0] + e[1] * d[1]) / length2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            nearest = nearest.min((e[0] - t * d[0]).hypot(e[1] - t * d[1]));
        }
        nearest
    }

    /// The body whose outline encloses `x`, if any, with its surface sample
    /// nearest to `x`.
    pub fn enclosing(&self, x: [f64; 2]) -> Option<(usize, usize)> {
        let b = (0..self.states.len()).find(|&b| self.encloses(b, x))?;
        let s = &self.states[b].surface.positions;
        let distance2 = |k: usize| (x[0] - s[k][0]).powi(2) + (x[1] - s[k][1]).powi(2);
        let k = (0..s.len()).min_by(|&i, &j| distance2(i).total_cmp(&distance2(j)))?;
        Some((b, k))
    }

    /// Bounding box of every body, grown by `margin`.
    pub fn bounds(&self, margin: f64) -> Vec<[[f64; 2]; 2]> {
        self.states
            .iter()
            .map(|s| {
                let mut lo = [f64::INFINITY; 2];
                let mut hi = [f64::NEG_INFINITY; 2];
                for p in &s.positions {
                    for a in 0..2 {
                        lo[a] = lo[a].min(p[a] - margin);
                        hi[a] = hi[a].max(p[a] + margin);
                    }
                }
                [lo, hi]
            })
            .collect()
    }

    /// Centroid of each body's particles (the reference point of the torque).
    pub fn centroids(&self) -> Vec<[f64; 2]> {
        self.states
            .iter()
            .map(|s| {
                let n = s.positions.len().max(1) as f64;
                let sum = s
                    .positions
                    .iter()
                    .fold([0.0; 2], |a, p| [a[0] + p[0], a[1] + p[1]]);
                [sum[0] / n, sum[1] / n]
            })
            .collect()
    }
}

/// True when `x` lies in one of the boxes (of [`BodySet::bounds`]).
pub fn in_any_box(boxes: &[[[f64; 2]; 2]], x: [f64; 2]) -> bool {
    boxes
        .iter()
        .any(|[lo, hi]| x[0] >= lo[0] && x[0] <= hi[0] && x[1] >= lo[1] && x[1] <= hi[1])
}
