//! A body of a scene: its rest-frame sampling, done once, and its state at any
//! time from the prescribed motion.
//!
//! Material point (x, η) of the rest frame (x from the head along the body, η
//! across) sits at reference + (x, η) + offset(x, t) and moves with the
//! velocity of its column:
//! - fixed: offset 0;
//! - translating: offset U t, velocity U (x(t) = x0 + U t);
//! - undulating: offset (0, y_c(x, t)), velocity (0, ∂y_c/∂t) (thesis eqs.
//!   6.0.3–6.0.7: the body is y = y_c ± y_t). Points move vertically by an
//!   amount that depends on x only, so the velocity field is divergence-free
//!   and the deformation keeps every area (the fictitious domain of DESIGN §2
//!   relies on it). The deformation gradient is F = [[1, 0], [g, 1]] with g =
//!   ∂y_c/∂x: tangents map by F, normals by F⁻ᵀ = [[1, −g], [0, 1]].
//!
//! A free swimmer (`free` in its config) is that prescribed state placed in
//! the scene by a rigid motion integrated from the fluid's forces
//! ([`Body::advance`], the `free` module).

use crate::error::BodyError;
use crate::free::{FluidAround, FreeBody, Moments};
use crate::midline::Midline;
use crate::naca::{NacaCoefficients, NacaThickness};
use crate::sampling::{
    MaterialParticles, MaterialSurface, disc_particles, disc_surface, normalised,
    slender_particles, slender_surface,
};
use crate::section::{Profile, UpperSide};
use protocol::bodies::{BodyConfig, Motion, Shape, UndulationChange};
use protocol::state::{BodyState, SurfaceSamples};
use protocol::wire::BodyForce;

/// Outline of a body in its rest frame.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Geometry {
    /// 0 ≤ x ≤ L, |η| ≤ y_t(x), reference point at the head on the midline.
    Slender(Profile),
    /// |(x, η)| ≤ R, reference point at the centre.
    Disc { radius: f64 },
}

/// Prescribed motion.
#[derive(Debug, Clone, PartialEq)]
enum Kinematics {
    /// Fixed, translating or oscillating: every point moves alike.
    Rigid(Motion),
    Undulating(Midline),
}

/// Motion of the material points of one column x at time t.
struct ColumnMotion {
    /// Displacement from the rest position.
    offset: [f64; 2],
    velocity: [f64; 2],
    /// g = ∂y_c/∂x, the shear of the deformation gradient.
    shear: f64,
}

impl Kinematics {
    fn at(&self, x: f64, t: f64) -> ColumnMotion {
        match self {
            Kinematics::Rigid(motion) => {
                let (offset, velocity) = motion.rigid(t);
                ColumnMotion {
                    offset,
                    velocity,
                    shear: 0.0,
                }
            }
            Kinematics::Undulating(midline) => {
                let point = midline.undulation_midline(x, t);
                ColumnMotion {
                    offset: [0.0, point.y],
                    velocity: [0.0, point.velocity],
                    shear: point.slope,
                }
            }
        }
    }

    /// The horizontal displacement, the same for every material point.
    fn horizontal_offset(&self, t: f64) -> f64 {
        match self {
            Kinematics::Rigid(motion) => motion.rigid(t).0[0],
            Kinematics::Undulating(_) => 0.0,
        }
    }
}

/// A body sampled at the fluid's particle spacing: boundary particles filling
/// it (columns for slender bodies and blocks, rings for a cylinder) and surface
/// samples along its outline, both as material points fixed at construction.
#[derive(Debug)]
pub struct Body {
    name: String,
    geometry: Geometry,
    kinematics: Kinematics,
    /// Head on the midline (slender) or centre (disc) of the rest frame, in the scene.
    reference: [f64; 2],
    particles: MaterialParticles,
    surface: MaterialSurface,
    /// The rigid motion of a free swimmer.
    free: Option<FreeBody>,
}

impl Body {
    /// Builds and samples the body of `config` at particle spacing `dx`; NACA
    /// coefficients and the Carling envelope come from the reference data.
    pub fn new(config: &BodyConfig, dx: f64) -> Result<Self, BodyError> {
        let body = || config.name.clone();
        config.validate("").map_err(|message| BodyError::Config {
            body: body(),
            message,
        })?;
        if !(dx.is_finite() && dx > 0.0) {
            return Err(BodyError::Resolution {
                body: body(),
                field: "dx",
                message: format!("the particle spacing must be a finite number > 0, got {dx}"),
            });
        }
        let at_least = |field: &'static str, value: f64, least: f64, why: &str| {
            if value >= least * dx {
                Ok(())
            } else {
                Err(BodyError::Resolution {
                    body: body(),
                    field,
                    message: format!("{value} is below {least} dx = {} ({why})", least * dx),
                })
            }
        };
        let two_across = "two particles across at least";
        let (geometry, reference) = match config.shape {
            Shape::Naca {
                length,
                thickness,
                trailing_edge,
            } => {
                at_least("length", length, 2.0, two_across)?;
                at_least(
                    "thickness",
                    thickness * length,
                    1.0,
                    "the profile's greatest thickness t·c, one particle across at least",
                )?;
                let coefficients =
                    NacaCoefficients::load(trailing_edge).map_err(|error| BodyError::Data {
                        body: body(),
                        field: "trailing_edge",
                        error,
                    })?;
                let profile = NacaThickness::new(length, thickness, &coefficients);
                (Geometry::Slender(Profile::Naca(profile)), config.position)
            }
            Shape::Leech { length, thickness } => {
                at_least("length", length, 2.0, two_across)?;
                at_least("thickness", thickness, 1.0, "one particle across at least")?;
                let half = 0.5 * thickness;
                (
                    Geometry::Slender(Profile::Constant { length, half }),
                    config.position,
                )
            }
            Shape::Cylinder { radius } => {
                at_least("radius", radius, 1.0, "one ring at least")?;
                (Geometry::Disc { radius }, config.position)
            }
            Shape::Block { size } => {
                at_least("size[0]", size[0], 2.0, two_across)?;
                at_least("size[1]", size[1], 2.0, two_across)?;
                let profile = Profile::Constant {
                    length: size[0],
                    half: 0.5 * size[1],
                };
                let head = [config.position[0] - 0.5 * size[0], config.position[1]];
                (Geometry::Slender(profile), head)
            }
        };
        let kinematics = match (config.motion, geometry) {
            (
                motion @ (Motion::Fixed | Motion::Translating { .. } | Motion::Oscillating { .. }),
                _,
            ) => Kinematics::Rigid(motion),
            (Motion::Undulating(undulation), Geometry::Slender(profile)) => {
                at_least(
                    "wavelength",
                    undulation.wavelength,
                    4.0,
                    "a body wave drawn by four particles at least",
                )?;
                Kinematics::Undulating(Midline::new(&undulation, profile.length()).map_err(
                    |error| BodyError::Data {
                        body: body(),
                        field: "envelope",
                        error,
                    },
                )?)
            }
            (Motion::Undulating(_), Geometry::Disc { .. }) => {
                return Err(BodyError::Config {
                    body: body(),
                    message: "motion: \"undulating\" needs a slender body".to_string(),
                });
            }
        };
        let (particles, surface) = match geometry {
            Geometry::Slender(profile) => {
                let side = UpperSide::new(profile);
                (
                    slender_particles(&profile, &side, dx),
                    slender_surface(&profile, &side, dx),
                )
            }
            Geometry::Disc { radius } => (disc_particles(radius, dx), disc_surface(radius, dx)),
        };
        let mut body = Self {
            name: config.name.clone(),
            geometry,
            kinematics,
            reference,
            particles,
            surface,
            free: None,
        };
        if let (Some(swimming), Geometry::Slender(profile)) = (&config.swimming, geometry) {
            // The largest half-thickness, for the added-mass estimate.
            let half = (0..=1000)
                .map(|k| profile.half_thickness(profile.length() * k as f64 / 1000.0))
                .fold(0.0, f64::max);
            body.free = Some(FreeBody::new(
                swimming,
                &body.prescribed_state(0.0),
                body.particle_volumes(),
                profile.length(),
                half,
            ));
        }
        Ok(body)
    }

    /// True for a free swimmer, whose rigid motion [`Body::advance`] integrates.
    pub fn is_free(&self) -> bool {
        self.free.is_some()
    }

    /// Advances a free swimmer's rigid motion from `from` (the time of its last
    /// state) to `to` under the fluid's `force` at `from`, in `fluid`; nothing
    /// for a prescribed body. An error names a step that does not start where
    /// the body is, or a force that is not finite.
    pub fn advance(
        &mut self,
        force: &BodyForce,
        fluid: &FluidAround,
        from: f64,
        to: f64,
    ) -> Result<(), BodyError> {
        if self.free.is_none() {
            return Ok(());
        }
        let after = Moments::of(&self.prescribed_state(to), self.particle_volumes());
        match &mut self.free {
            Some(free) => {
                free.advance(force, fluid, from, to, after)
                    .map_err(|e| BodyError::Motion {
                        body: self.name.clone(),
                        message: e.to_string(),
                    })
            }
            None => Ok(()),
        }
    }

    /// The body's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of boundary particles (the same at every time).
    pub fn particle_count(&self) -> usize {
        self.particles.coords.len()
    }

    /// Number of surface samples (the same at every time).
    pub fn surface_sample_count(&self) -> usize {
        self.surface.coords.len()
    }

    /// Area each particle stands for, in particle order; constant in time (the
    /// motion keeps areas) and summing to the body's area by the midpoint rule.
    pub fn particle_volumes(&self) -> &[f64] {
        &self.particles.volumes
    }

    /// Exact area of the body (the same at every time).
    pub fn area(&self) -> f64 {
        match self.geometry {
            Geometry::Slender(profile) => profile.area(),
            Geometry::Disc { radius } => std::f64::consts::PI * radius * radius,
        }
    }

    /// Changes the gait of an undulating body from time `start` on (see
    /// [`Midline::change_gait`]): states at earlier times stay as they were.
    /// An error, and no change, for a body that does not undulate or a change
    /// out of range.
    pub fn change_undulation(
        &mut self,
        start: f64,
        change: &UndulationChange,
    ) -> Result<(), BodyError> {
        let error = |message: String| BodyError::Gait {
            body: self.name.clone(),
            message,
        };
        change.validate().map_err(error)?;
        match &mut self.kinematics {
            Kinematics::Undulating(midline) => {
                midline.change_gait(start, change);
                Ok(())
            }
            Kinematics::Rigid(_) => Err(error(
                "does not undulate, so its gait cannot change".to_string(),
            )),
        }
    }

    /// Particles and surface samples at time t. A free swimmer is placed by its
    /// rigid motion, continued at constant velocity from the time it was
    /// advanced to (exact at that time).
    pub fn state(&self, t: f64) -> BodyState {
        let prescribed = self.prescribed_state(t);
        match &self.free {
            None => prescribed,
            Some(free) => {
                let moments = Moments::of(&prescribed, self.particle_volumes());
                free.place(prescribed, &moments)
            }
        }
    }

    /// The prescribed motion at time t, in the scene frame of the config.
    fn prescribed_state(&self, t: f64) -> BodyState {
        let columns: Vec<ColumnMotion> = self
            .particles
            .stations
            .iter()
            .map(|&x| self.kinematics.at(x, t))
            .collect();
        let n = self.particle_count();
        let (mut positions, mut velocities, mut normals) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        for ((&[x, eta], &[nx, ny]), &column) in self
            .particles
            .coords
            .iter()
            .zip(&self.particles.normals)
            .zip(&self.particles.station)
        {
            let motion = &columns[column];
            positions.push(self.place([x, eta], motion));
            velocities.push(motion.velocity);
            normals.push(normalised([nx - motion.shear * ny, ny]));
        }
        let m = self.surface_sample_count();
        let mut surface = SurfaceSamples {
            positions: Vec::with_capacity(m),
            normals: Vec::with_capacity(m),
            weights: Vec::with_capacity(m),
            velocities: Vec::with_capacity(m),
        };
        for ((&[x, eta], &[tx, ty]), &length) in self
            .surface
            .coords
            .iter()
            .zip(&self.surface.tangents)
            .zip(&self.surface.lengths)
        {
            let motion = self.kinematics.at(x, t);
            // F τ: the deformed tangent, its length the stretch of the cell.
            let tangent = [tx, ty + motion.shear * tx];
            let stretch = tangent[0].hypot(tangent[1]);
            surface.positions.push(self.place([x, eta], &motion));
            surface
                .normals
                .push([tangent[1] / stretch, -tangent[0] / stretch]);
            surface.weights.push(length * stretch);
            surface.velocities.push(motion.velocity);
        }
        BodyState {
            time: t,
            positions,
            velocities,
            normals,
            surface,
            rigid: None,
        }
    }

    /// Scene position of the rest-frame point (x, η) moved by `motion`.
    fn place(&self, [x, eta]: [f64; 2], motion: &ColumnMotion) -> [f64; 2] {
        [
            self.reference[0] + x + motion.offset[0],
            self.reference[1] + eta + motion.offset[1],
        ]
    }

    /// The rest-frame point that sits at `point` at time t, if it is in the
    /// body, and the deformation's moments at t for a free swimmer.
    fn material_point(&self, point: [f64; 2], t: f64) -> Option<([f64; 2], Option<Moments>)> {
        let (point, moments) = match &self.free {
            None => (point, None),
            Some(free) => {
                let moments = Moments::of(&self.prescribed_state(t), self.particle_volumes());
                (free.to_body_frame(point, t, &moments), Some(moments))
            }
        };
        let x = point[0] - self.reference[0] - self.kinematics.horizontal_offset(t);
        let eta = point[1] - self.reference[1] - self.kinematics.at(x, t).offset[1];
        let inside = match self.geometry {
            Geometry::Slender(profile) => {
                (0.0..=profile.length()).contains(&x) && eta.abs() <= profile.half_thickness(x)
            }
            Geometry::Disc { radius } => x.hypot(eta) <= radius,
        };
        inside.then_some(([x, eta], moments))
    }

    /// True if `point` lies in the body (outline included) at time t.
    pub fn contains(&self, point: [f64; 2], t: f64) -> bool {
        self.material_point(point, t).is_some()
    }

    /// Velocity of the body's material at `point` at time t; None outside the body.
    pub fn velocity_at(&self, point: [f64; 2], t: f64) -> Option<[f64; 2]> {
        let ([x, _], moments) = self.material_point(point, t)?;
        let velocity = self.kinematics.at(x, t).velocity;
        match (&self.free, moments) {
            (Some(free), Some(moments)) => Some(free.velocity_at(point, velocity, t, &moments)),
            _ => Some(velocity),
        }
    }
}
