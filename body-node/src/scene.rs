//! The bodies of a scene as a body node moves them: one answer per step
//! request. The body node on the bus and the fluid node's standalone link
//! both answer through [`SceneBodies::answer`], so that the two runs see the
//! same states bit for bit, free swimmers included.

use crate::body::Body;
use crate::error::BodyError;
use crate::free::FluidAround;
use protocol::config::{MAX_SPEED_OVER_U, SceneConfig};
use protocol::wire::{BodyStates, Header, RunId, StepRequest};

/// How many intervals of [0, time.end] [`SceneBodies::check_placement`]
/// looks at a prescribed body's path over.
pub const PLACEMENT_TIMES: usize = 256;

/// Every body of a scene, sampled at its particle spacing, in the scene's fluid.
#[derive(Debug)]
pub struct SceneBodies {
    bodies: Vec<Body>,
    fluid: FluidAround,
}

impl SceneBodies {
    /// Samples the bodies of `config`.
    pub fn new(config: &SceneConfig) -> Result<Self, BodyError> {
        let bodies = config
            .bodies
            .iter()
            .map(|b| Body::new(b, config.resolution.dx))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            bodies,
            fluid: FluidAround::of(config),
        })
    }

    /// Checks, before the run, that every body stays inside the tank (its
    /// surface samples at least half a spacing off each wall, where the
    /// fluid's first lattice row lies), off the obstacles (by as much) and
    /// out of every other body, over the whole prescribed path: at
    /// [`PLACEMENT_TIMES`] times over [0, time.end] for a prescribed body, at
    /// t = 0 for a free swimmer (its path is the fluid's to decide); and
    /// that a prescribed body never moves faster than the fluid node lets the
    /// fluid go (10 U). An error names the body, the time and where it is.
    pub fn check_placement(&self, config: &SceneConfig) -> Result<(), BodyError> {
        let d = &config.domain;
        let margin = 0.5 * config.resolution.dx;
        let walls = [!d.periodic_x, !d.periodic_y];
        let end = config.time.end;
        let speed_limit = MAX_SPEED_OVER_U * config.velocity_scale();
        let times = |body: &Body| -> Vec<f64> {
            if body.is_free() {
                vec![0.0]
            } else {
                (0..=PLACEMENT_TIMES)
                    .map(|k| end * k as f64 / PLACEMENT_TIMES as f64)
                    .collect()
            }
        };
        let error = |body: &Body, message: String| BodyError::Placement {
            body: body.name().to_string(),
            message,
        };
        for (b, body) in self.bodies.iter().enumerate() {
            for t in times(body) {
                let state = body.state(t);
                let outline = &state.surface.positions;
                // The fluid node stops a run whose fluid is faster than 10 U:
                // a body that moves faster would stop it at once.
                let speed = state
                    .surface
                    .velocities
                    .iter()
                    .map(|v| v[0].hypot(v[1]))
                    .fold(0.0, f64::max);
                if !body.is_free() && speed > speed_limit {
                    return Err(error(
                        body,
                        format!(
                            "at t = {t:.6} its outline moves at {speed:.4e}, above the run's \
                             limit on fluid speed {MAX_SPEED_OVER_U} U = {speed_limit:.4e} (U = \
                             fluid.velocity_scale, or the fastest wall): slow its motion \
                             (amplitude, period, velocity) or raise fluid.velocity_scale"
                        ),
                    ));
                }
                for axis in (0..2).filter(|&a| walls[a]) {
                    let (lo, hi) = outline
                        .iter()
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                            (lo.min(x[axis]), hi.max(x[axis]))
                        });
                    let limit = d.size[axis] - margin;
                    if lo < margin || hi > limit {
                        return Err(error(
                            body,
                            format!(
                                "at t = {t:.6} its outline reaches {} = {:.4}, outside the tank \
                                 [0, {}] × [0, {}] or within half a spacing ({margin}) of its \
                                 walls: move it (bodies[{b}].position), make it smaller or \
                                 shorten time.end",
                                ["x", "y"][axis],
                                if lo < margin { lo } else { hi },
                                d.size[0],
                                d.size[1]
                            ),
                        ));
                    }
                }
                for &x in outline {
                    if let Some(k) = d.obstacles.iter().position(|o| {
                        let [lo, hi] = o.corners();
                        (0..2).all(|a| x[a] > lo[a] - margin && x[a] < hi[a] + margin)
                    }) {
                        return Err(error(
                            body,
                            format!(
                                "at t = {t:.6} its outline point ({:.4}, {:.4}) lies in \
                                 domain.obstacles[{k}] (or within half a spacing of it)",
                                x[0], x[1]
                            ),
                        ));
                    }
                    if let Some(other) = self
                        .bodies
                        .iter()
                        .enumerate()
                        .find(|&(o, other)| {
                            o != b && (!other.is_free() || t == 0.0) && other.contains(x, t)
                        })
                        .map(|(_, other)| other)
                    {
                        return Err(error(
                            body,
                            format!(
                                "at t = {t:.6} its outline point ({:.4}, {:.4}) lies inside body `{}`: \
                                 bodies must not overlap",
                                x[0],
                                x[1],
                                other.name()
                            ),
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// The bodies, in the order of the scene.
    pub fn bodies(&self) -> &[Body] {
        &self.bodies
    }

    /// The bodies, to change their gaits ([`crate::Controls::apply`]).
    pub fn bodies_mut(&mut self) -> &mut [Body] {
        &mut self.bodies
    }

    /// The states of every body at the request's `next_time`, under run id
    /// `run`: each free swimmer first advances from the request's time with
    /// the force the request carries for it. An error names a free swimmer
    /// the request has no force for, or one that cannot take the step.
    pub fn answer(&mut self, run: &RunId, request: &StepRequest) -> Result<BodyStates, BodyError> {
        let (from, to) = (request.header.time, request.next_time);
        let mut states = Vec::with_capacity(self.bodies.len());
        for body in &mut self.bodies {
            if body.is_free() {
                let force = request
                    .forces
                    .iter()
                    .find(|f| f.body == body.name())
                    .ok_or_else(|| BodyError::Motion {
                        body: body.name().to_string(),
                        message: format!(
                            "step request {} carries no force for this free swimmer",
                            request.header.step
                        ),
                    })?;
                body.advance(force, &self.fluid, from, to)?;
            }
            states.push(
                body.state(to)
                    .to_message(body.name(), body.particle_volumes()),
            );
        }
        Ok(BodyStates {
            header: Header::new(run, request.header.step, to),
            bodies: states,
        })
    }
}
