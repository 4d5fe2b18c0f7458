//! Free swimming: the rigid motion of a body whose undulation is prescribed in
//! its own frame, integrated from the force and torque the fluid exerts on it.
//!
//! The prescribed kinematics give every particle a position p(t) and velocity
//! ṗ(t) in the body's frame. With V the particle areas, c = Σ V p / Σ V their
//! centroid and d = p − c, w = ṗ − ċ the deformation about it (Σ V w = 0), the
//! body stands in the scene at
//!
//! r = X + R(θ) d,   v = U + ω ẑ × R(θ) d + R(θ) w,
//!
//! X the centre of mass, U its velocity, θ the heading and ω = dθ/dt. So the
//! deformation carries no momentum (Kern & Koumoutsakos 2006's recoil
//! correction): M dU/dt = F, and the angular momentum about X is
//! H = I ω + L, I = ρ_b Σ V |d|², L = ρ_b Σ V d × w, with dH/dt = τ.
//!
//! The update of step n (forces at t_{n−1}, states wanted at t_n = t_{n−1} + Δt):
//!
//! (M + m_a) (U_n − U_{n−1}) / Δt = F + m_a ΔU_{n−1} / Δt_{n−1},   X_n = X_{n−1} + Δt (U_{n−1} + U_n) / 2,
//! ((I_n + J_a) ω_n + L_n − H_{n−1} − J_a ω_{n−1}) / Δt = τ + J_a Δω_{n−1} / Δt_{n−1},   θ_n = θ_{n−1} + Δt (ω_{n−1} + ω_n) / 2,
//!
//! with ΔU_{n−1}, Δω_{n−1} the velocity changes of the last update and
//! Δt_{n−1} = t_{n−1} − t_{n−2} the fluid's last step. The fluid's force holds
//! the reaction −m ΔU / Δt_{n−1} of the fluid it had to set moving in its last
//! step (the added mass m), one update late: every scheme takes the new body
//! state before it computes the force it sends with the next request (wcsph
//! before its rates, the projection schemes in their predictor, so that the
//! pressure answers the body's motion of the same step). The explicit update
//! m_a = 0 then multiplies the velocity change by −m_true/M every step (at a
//! constant Δt) and diverges once the added mass exceeds the body's. An
//! estimate m_a on the left and the lagged term on the right cancel it: the
//! factor becomes (m_a − m_true)/(M + m_a), stable while m_true < M + 2 m_a,
//! whatever the steps. The estimate is the
//! potential-flow added mass of the ellipse of the body's length and largest
//! thickness (semi-axes a = L/2, b): ρ π b² along the body, ρ π a² across,
//! ρ π (a² − b²)² / 8 in rotation (Newman 1977, Marine Hydrodynamics §4.13),
//! times the config's `added_mass`; along the scene's axes it is R diag R ᵀ.
//!
//! Masses and moments are kept over the fluid density ρ (the body knows its
//! density ratio ρ_b/ρ), so M/ρ = (ρ_b/ρ) Σ V.

use protocol::bodies::{FreeSwimming, Freedoms};
use protocol::state::BodyState;
use protocol::wire::{BodyForce, RigidMotion};
use std::f64::consts::PI;

/// Area-weighted moments of the prescribed deformation at one time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Moments {
    /// c = Σ V p / Σ V.
    pub(crate) centroid: [f64; 2],
    /// ċ = Σ V ṗ / Σ V.
    pub(crate) centroid_velocity: [f64; 2],
    /// Σ p / n, the unweighted centroid: the fluid node's torque reference.
    mean: [f64; 2],
    /// Σ V |d|².
    inertia: f64,
    /// Σ V d × w.
    spin: f64,
}

impl Moments {
    /// The moments of the particles of `state` (prescribed frame) of areas `volumes`.
    pub(crate) fn of(state: &BodyState, volumes: &[f64]) -> Self {
        let area: f64 = volumes.iter().sum();
        let n = state.positions.len() as f64;
        let (mut c, mut cv, mut mean) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        for ((p, v), &vol) in state.positions.iter().zip(&state.velocities).zip(volumes) {
            for a in 0..2 {
                c[a] += vol * p[a];
                cv[a] += vol * v[a];
                mean[a] += p[a];
            }
        }
        let c = [c[0] / area, c[1] / area];
        let cv = [cv[0] / area, cv[1] / area];
        let (mut inertia, mut spin) = (0.0, 0.0);
        for ((p, v), &vol) in state.positions.iter().zip(&state.velocities).zip(volumes) {
            let d = [p[0] - c[0], p[1] - c[1]];
            let w = [v[0] - cv[0], v[1] - cv[1]];
            inertia += vol * (d[0] * d[0] + d[1] * d[1]);
            spin += vol * cross(d, w);
        }
        Self {
            centroid: c,
            centroid_velocity: cv,
            mean: [mean[0] / n, mean[1] / n],
            inertia,
            spin,
        }
    }
}

/// a × b, the z component.
fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// R(θ) v.
pub(crate) fn rotate(theta: f64, v: [f64; 2]) -> [f64; 2] {
    let (s, c) = theta.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1]]
}

/// The fluid in which a free body swims: what the update needs of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FluidAround {
    /// ρ of the fluid.
    pub density: f64,
    /// Body force per unit mass g (the body's weight is M g; its buoyancy
    /// comes with the fluid's pressure).
    pub body_force: [f64; 2],
}

impl FluidAround {
    /// The fluid of a scene: its density and body force.
    pub fn of(config: &protocol::config::SceneConfig) -> Self {
        Self {
            density: config.fluid.density,
            body_force: config.fluid.body_force,
        }
    }
}

/// Why a free body could not take a step.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum StepError {
    /// The step does not start where the body is.
    Time { asked: f64, at: f64, to: f64 },
    /// The force or torque is not a finite number.
    Force(BodyForce),
}

impl std::fmt::Display for StepError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StepError::Time { asked, at, to } => write!(
                f,
                "a step from t = {asked} to t = {to} was asked, but the free body is at t = {at} (a step request was skipped or repeated)"
            ),
            StepError::Force(force) => write!(
                f,
                "the fluid's force is not finite (fx = {}, fy = {}, torque = {}): cannot move a free body with it",
                force.fx, force.fy, force.torque
            ),
        }
    }
}

/// The rigid state of a free body and what its update needs.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct FreeBody {
    free: Freedoms,
    density_ratio: f64,
    /// M/ρ.
    mass: f64,
    /// Added mass over ρ along the body's axis, across it, and in rotation
    /// (the estimate times the config's fraction).
    added: [f64; 3],
    /// Time of `rigid`.
    time: f64,
    rigid: RigidMotion,
    /// H/ρ, the angular momentum about the centre of mass.
    angular_momentum: f64,
    /// ΔU_x, ΔU_y and Δω of the last update.
    increment: [f64; 3],
    /// Δt of the last update (0 before the first).
    last_dt: f64,
    /// The deformation's moments at `time`.
    moments: Moments,
}

impl FreeBody {
    /// At rest at t = 0 in the prescribed state `initial` (of particle areas
    /// `volumes`), for a body of length `length` and largest half-thickness `half`.
    pub(crate) fn new(
        config: &FreeSwimming,
        initial: &BodyState,
        volumes: &[f64],
        length: f64,
        half: f64,
    ) -> Self {
        let moments = Moments::of(initial, volumes);
        let (a, b) = (0.5 * length, half);
        let f = config.added_mass;
        Self {
            free: config.free,
            density_ratio: config.density_ratio,
            mass: config.density_ratio * volumes.iter().sum::<f64>(),
            added: [
                f * PI * b * b,
                f * PI * a * a,
                f * PI * (a * a - b * b).powi(2) / 8.0,
            ],
            time: initial.time,
            rigid: RigidMotion {
                position: moments.centroid,
                ..RigidMotion::default()
            },
            angular_momentum: config.density_ratio * moments.spin,
            increment: [0.0; 3],
            last_dt: 0.0,
            moments,
        }
    }

    /// The rigid motion at time t: the integrated one continued at constant
    /// velocity beyond (or before) the time it was integrated to.
    pub(crate) fn rigid_at(&self, t: f64) -> RigidMotion {
        let s = t - self.time;
        let r = &self.rigid;
        RigidMotion {
            position: [
                r.position[0] + s * r.velocity[0],
                r.position[1] + s * r.velocity[1],
            ],
            heading: r.heading + s * r.angular_velocity,
            ..*r
        }
    }

    /// `prescribed` (the body's frame at its time, of moments `moments`) placed
    /// in the scene by the rigid motion at that time.
    pub(crate) fn place(&self, mut prescribed: BodyState, moments: &Moments) -> BodyState {
        let rigid = self.rigid_at(prescribed.time);
        let (x, u, theta, omega) = (
            rigid.position,
            rigid.velocity,
            rigid.heading,
            rigid.angular_velocity,
        );
        let (c, cv) = (moments.centroid, moments.centroid_velocity);
        let move_point = |p: &mut [f64; 2], v: &mut [f64; 2]| {
            let d = rotate(theta, [p[0] - c[0], p[1] - c[1]]);
            let w = rotate(theta, [v[0] - cv[0], v[1] - cv[1]]);
            *p = [x[0] + d[0], x[1] + d[1]];
            *v = [u[0] - omega * d[1] + w[0], u[1] + omega * d[0] + w[1]];
        };
        for (p, v) in prescribed
            .positions
            .iter_mut()
            .zip(prescribed.velocities.iter_mut())
        {
            move_point(p, v);
        }
        let s = &mut prescribed.surface;
        for (p, v) in s.positions.iter_mut().zip(s.velocities.iter_mut()) {
            move_point(p, v);
        }
        for n in prescribed.normals.iter_mut().chain(s.normals.iter_mut()) {
            *n = rotate(theta, *n);
        }
        prescribed.rigid = Some(rigid);
        prescribed
    }

    /// The point of the body's prescribed frame (moments `moments` at time t)
    /// that sits at scene point `point` at t.
    pub(crate) fn to_body_frame(&self, point: [f64; 2], t: f64, moments: &Moments) -> [f64; 2] {
        let rigid = self.rigid_at(t);
        let d = rotate(
            -rigid.heading,
            [point[0] - rigid.position[0], point[1] - rigid.position[1]],
        );
        [moments.centroid[0] + d[0], moments.centroid[1] + d[1]]
    }

    /// Velocity at scene point `point` (time t, moments `moments`) of the
    /// material whose prescribed velocity is `prescribed`.
    pub(crate) fn velocity_at(
        &self,
        point: [f64; 2],
        prescribed: [f64; 2],
        t: f64,
        moments: &Moments,
    ) -> [f64; 2] {
        let rigid = self.rigid_at(t);
        let cv = moments.centroid_velocity;
        let w = rotate(
            rigid.heading,
            [prescribed[0] - cv[0], prescribed[1] - cv[1]],
        );
        let d = [point[0] - rigid.position[0], point[1] - rigid.position[1]];
        let (u, omega) = (rigid.velocity, rigid.angular_velocity);
        [u[0] - omega * d[1] + w[0], u[1] + omega * d[0] + w[1]]
    }

    /// Advances the rigid motion from its time `from` to `to` under the fluid's
    /// `force` at `from` (torque about the unweighted centroid of the particles,
    /// as the fluid node computes it); `after` are the deformation's moments at `to`.
    pub(crate) fn advance(
        &mut self,
        force: &BodyForce,
        fluid: &FluidAround,
        from: f64,
        to: f64,
        after: Moments,
    ) -> Result<(), StepError> {
        if from.to_bits() != self.time.to_bits() || to.is_nan() || to < from {
            return Err(StepError::Time {
                asked: from,
                at: self.time,
                to,
            });
        }
        if ![force.fx, force.fy, force.torque]
            .iter()
            .all(|v| v.is_finite())
        {
            return Err(StepError::Force(force.clone()));
        }
        let dt = to - from;
        if dt == 0.0 {
            return Ok(());
        }
        let rigid = self.rigid;
        let theta = rigid.heading;
        let rho = fluid.density;
        let g = fluid.body_force;
        // Force over ρ with the weight; torque about the centre of mass over ρ.
        let f = [
            force.fx / rho + self.mass * g[0],
            force.fy / rho + self.mass * g[1],
        ];
        let lever = rotate(
            theta,
            [
                self.moments.mean[0] - self.moments.centroid[0],
                self.moments.mean[1] - self.moments.centroid[1],
            ],
        );
        let torque = force.torque / rho + cross(lever, [force.fx / rho, force.fy / rho]);

        // Translation: (M + M_a) a = F + M_a a_{n−1} over the free axes.
        let (s, c) = theta.sin_cos();
        let [along, across, spin_added] = self.added;
        let added = [
            [along * c * c + across * s * s, (along - across) * s * c],
            [(along - across) * s * c, along * s * s + across * c * c],
        ];
        // The velocity change the fluid's force answers, over the fluid's last step.
        let lagged = if self.last_dt > 0.0 {
            self.increment.map(|d| d / self.last_dt)
        } else {
            [0.0; 3]
        };
        let previous = [lagged[0], lagged[1]];
        let rhs = [
            f[0] + added[0][0] * previous[0] + added[0][1] * previous[1],
            f[1] + added[1][0] * previous[0] + added[1][1] * previous[1],
        ];
        let lhs = [
            [self.mass + added[0][0], added[0][1]],
            [added[1][0], self.mass + added[1][1]],
        ];
        let a = match (self.free.surge, self.free.sway) {
            (true, true) => {
                let det = lhs[0][0] * lhs[1][1] - lhs[0][1] * lhs[1][0];
                [
                    (rhs[0] * lhs[1][1] - rhs[1] * lhs[0][1]) / det,
                    (rhs[1] * lhs[0][0] - rhs[0] * lhs[1][0]) / det,
                ]
            }
            (true, false) => [rhs[0] / lhs[0][0], 0.0],
            (false, true) => [0.0, rhs[1] / lhs[1][1]],
            (false, false) => [0.0, 0.0],
        };
        let u = [rigid.velocity[0] + dt * a[0], rigid.velocity[1] + dt * a[1]];
        let x = [
            rigid.position[0] + 0.5 * dt * (rigid.velocity[0] + u[0]),
            rigid.position[1] + 0.5 * dt * (rigid.velocity[1] + u[1]),
        ];

        // Rotation: H = I ω + L, dH/dt = τ, with the added inertia J_a.
        let (omega, momentum) = if self.free.yaw {
            let inertia = self.density_ratio * after.inertia;
            let spin = self.density_ratio * after.spin;
            let omega = (self.angular_momentum - spin
                + spin_added * rigid.angular_velocity
                + dt * (torque + spin_added * lagged[2]))
                / (inertia + spin_added);
            (omega, inertia * omega + spin)
        } else {
            (0.0, self.density_ratio * after.spin)
        };
        self.rigid = RigidMotion {
            position: x,
            velocity: u,
            heading: theta + 0.5 * dt * (rigid.angular_velocity + omega),
            angular_velocity: omega,
        };
        self.angular_momentum = momentum;
        self.increment = [
            u[0] - rigid.velocity[0],
            u[1] - rigid.velocity[1],
            omega - rigid.angular_velocity,
        ];
        self.last_dt = dt;
        self.time = to;
        self.moments = after;
        Ok(())
    }
}
