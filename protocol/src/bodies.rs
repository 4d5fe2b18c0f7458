//! Bodies of a scene: the `[[bodies]]` array of the scene TOML.
//!
//! One table per body, flat keys; which keys a body takes depends on its
//! `shape` and `motion`:
//!
//! ```toml
//! [[bodies]]
//! name = "foil"
//! shape = "naca"            # naca | leech | cylinder | block
//! length = 1.0              # chord c = body length L
//! thickness = 0.12          # NACA00tt thickness ratio t
//! trailing_edge = "closed"  # open (the standard a4 = -0.1015, default) | closed
//! position = [1.0, 1.5]     # leading edge (naca, leech) or centre (cylinder, block)
//! motion = "undulating"     # fixed | translating | undulating
//! envelope = "linear"       # linear: A x / L (thesis eq. 6.0.2) | carling
//! amplitude = 0.1           # A (linear envelope only)
//! wavelength = 1.0          # λ
//! period = 1.0              # T
//! phase = 0.0               # φ in radians (default 0)
//! ramp_periods = 1.0        # amplitude ramp sin(π t / (2 T_ramp)), T_ramp = ramp_periods T (default 0 = none)
//! free = ["surge"]          # free swimming (undulating only): rigid degrees of freedom moved by the fluid's forces
//! density_ratio = 1.0       # body density over the fluid's (free only; default 1, neutrally buoyant)
//! added_mass = 1.0          # fraction of the equivalent ellipse's added mass in the update (free only; default 1, 0 = plain explicit)
//! ```
//!
//! A key that does not belong to the body's shape or motion is an error that
//! names it, as is a missing one; ranges are checked by [`BodyConfig::validate`].

use serde::{Deserialize, Serialize};

/// One body of a scene, as the `[[bodies]]` table reads once its keys are checked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "BodyTable", into = "BodyTable")]
pub struct BodyConfig {
    /// Name of the body in messages, outputs and force histories; unique in a scene.
    pub name: String,
    /// Outline of the body in its rest frame.
    pub shape: Shape,
    /// Leading edge / head (naca, leech) or centre (cylinder, block) at t = 0.
    pub position: [f64; 2],
    /// Prescribed motion (for a free swimmer: the undulation in its own frame).
    pub motion: Motion,
    /// Free swimming: rigid degrees of freedom integrated from the fluid's forces.
    pub swimming: Option<FreeSwimming>,
}

/// Free swimming: the undulation is prescribed in the body's frame, and the
/// rigid motion of that frame (the centre of mass and the heading) follows
/// Newton's laws under the fluid's force and torque.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FreeSwimming {
    /// Rigid degrees of freedom left free; the others stay at rest.
    pub free: Freedoms,
    /// Body density over the fluid density ρ_b/ρ; the mass is ρ_b times the body's area.
    pub density_ratio: f64,
    /// Fraction of the added mass of the body's equivalent ellipse that the
    /// update puts on its left-hand side (and, lagged, on its right): 0 is the
    /// plain explicit update.
    pub added_mass: f64,
}

/// Which rigid degrees of freedom move: surge along the scene's x, sway along
/// its y (the body's axes at rest), yaw the rotation about the centre of mass.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Freedoms {
    pub surge: bool,
    pub sway: bool,
    pub yaw: bool,
}

/// One entry of the `free` key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Freedom {
    /// Translation along x.
    #[serde(rename = "surge")]
    Surge,
    /// Translation along y.
    #[serde(rename = "sway")]
    Sway,
    /// Rotation about the centre of mass.
    #[serde(rename = "yaw")]
    Yaw,
}

impl Freedoms {
    /// The `free` list of these freedoms, in the order surge, sway, yaw.
    pub fn list(self) -> Vec<Freedom> {
        [
            (Freedom::Surge, self.surge),
            (Freedom::Sway, self.sway),
            (Freedom::Yaw, self.yaw),
        ]
        .into_iter()
        .filter_map(|(f, on)| on.then_some(f))
        .collect()
    }
}

/// Outline of a body in its rest frame, chord along +x from the leading edge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// NACA 4-digit symmetric profile, half-thickness 5 t c [a0 √ξ + a1 ξ + … + a4 ξ⁴].
    Naca {
        /// Chord c (= body length L).
        length: f64,
        /// Thickness ratio t (0.12 for NACA0012).
        thickness: f64,
        /// Which coefficient row of `naca4_thickness.csv`.
        trailing_edge: TrailingEdge,
    },
    /// Filament of constant thickness with square ends (the thesis's leech, ch. 6.0.5).
    Leech {
        /// Body length L.
        length: f64,
        /// Full thickness, absolute.
        thickness: f64,
    },
    /// Circular cylinder (the thesis's "esfera").
    Cylinder {
        /// Radius.
        radius: f64,
    },
    /// Axis-aligned rectangle.
    Block {
        /// Width and height.
        size: [f64; 2],
    },
}

impl Shape {
    /// The outline's smallest and largest width in its rest frame: no
    /// rotation makes the body narrower than the first, and no tank whose
    /// diagonal is shorter than the second holds it. For a profile the
    /// smallest is its greatest thickness t·c (NACA 4-digit: at 30 % chord).
    pub fn extents(&self) -> (f64, f64) {
        match *self {
            Shape::Naca {
                length, thickness, ..
            } => (thickness * length, length),
            Shape::Leech { length, thickness } => (thickness, length.hypot(thickness)),
            Shape::Cylinder { radius } => (2.0 * radius, 2.0 * radius),
            Shape::Block { size } => (size[0].min(size[1]), size[0].hypot(size[1])),
        }
    }
}

/// NACA trailing edge: the row of `naca4_thickness.csv` to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum TrailingEdge {
    /// The standard coefficients (a4 = −0.1015): y_t(c) = 0.00126 c for t = 0.12.
    #[default]
    #[serde(rename = "open")]
    Open,
    /// The closed variant (a4 = −0.1036): y_t(c) = 0.
    #[serde(rename = "closed")]
    Closed,
}

/// Prescribed motion of a body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion {
    /// At rest (an obstacle).
    Fixed,
    /// Rigid translation x(t) = x0 + U t.
    Translating {
        /// Velocity U = [u, v].
        velocity: [f64; 2],
    },
    /// Rigid oscillation from rest, x(t) = x0 + d (1 − cos 2πt/T): velocity
    /// d (2π/T) sin 2πt/T, zero at t = 0, so the fluid starts at rest with the
    /// body (the added-mass test of an oscillating cylinder).
    Oscillating {
        /// Half the stroke, d = [dx, dy]: the body travels 2d and back.
        displacement: [f64; 2],
        /// Period T.
        period: f64,
    },
    /// Travelling-wave undulation of the midline (naca and leech only).
    Undulating(Undulation),
}

impl Motion {
    /// Displacement from the start and velocity of a rigid motion at time t
    /// (zero for an undulation, whose midline moves instead).
    pub fn rigid(&self, t: f64) -> ([f64; 2], [f64; 2]) {
        match *self {
            Motion::Fixed | Motion::Undulating(_) => ([0.0; 2], [0.0; 2]),
            Motion::Translating { velocity } => ([velocity[0] * t, velocity[1] * t], velocity),
            Motion::Oscillating {
                displacement: d,
                period,
            } => {
                let omega = 2.0 * std::f64::consts::PI / period;
                let (sin, cos) = (omega * t).sin_cos();
                (
                    [d[0] * (1.0 - cos), d[1] * (1.0 - cos)],
                    [d[0] * omega * sin, d[1] * omega * sin],
                )
            }
        }
    }
}

/// Midline law y_c(x, t) = r(t) A(x) sin(2π (x/λ − t/T) + φ), thesis eq. 6.0.2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Undulation {
    /// Amplitude envelope A(x).
    pub envelope: Envelope,
    /// Wavelength λ.
    pub wavelength: f64,
    /// Period T.
    pub period: f64,
    /// Phase φ in radians.
    pub phase: f64,
    /// Ramp r(t) = sin(π t / (2 T_ramp)) for t < T_ramp = ramp_periods T, then 1; 0 = no ramp.
    pub ramp_periods: f64,
}

/// Amplitude envelope of the undulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Envelope {
    /// A(x) = A x / L (thesis eq. 6.0.2, after Lamas et al. 2014).
    Linear {
        /// Amplitude A at the tail, absolute.
        amplitude: f64,
    },
    /// Carling et al. 1998 / Kern & Koumoutsakos 2006, the row of
    /// `undulating_swimmer_kinematics.csv`: A(x) = 0.125 L (x/L + 0.03125)/1.03125.
    Carling,
}

/// `shape` key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ShapeKind {
    /// NACA 4-digit symmetric profile.
    #[serde(rename = "naca")]
    Naca,
    /// Filament of constant thickness.
    #[serde(rename = "leech")]
    Leech,
    /// Circular cylinder.
    #[serde(rename = "cylinder")]
    Cylinder,
    /// Rectangle.
    #[serde(rename = "block")]
    Block,
}

impl ShapeKind {
    /// The name used in configs.
    pub fn name(self) -> &'static str {
        match self {
            ShapeKind::Naca => "naca",
            ShapeKind::Leech => "leech",
            ShapeKind::Cylinder => "cylinder",
            ShapeKind::Block => "block",
        }
    }
}

/// `motion` key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum MotionKind {
    /// At rest.
    #[serde(rename = "fixed")]
    Fixed,
    /// Rigid translation.
    #[serde(rename = "translating")]
    Translating,
    /// Rigid oscillation from rest.
    #[serde(rename = "oscillating")]
    Oscillating,
    /// Midline undulation.
    #[serde(rename = "undulating")]
    Undulating,
}

impl MotionKind {
    /// The name used in configs.
    pub fn name(self) -> &'static str {
        match self {
            MotionKind::Fixed => "fixed",
            MotionKind::Translating => "translating",
            MotionKind::Oscillating => "oscillating",
            MotionKind::Undulating => "undulating",
        }
    }
}

/// `envelope` key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum EnvelopeKind {
    /// A x / L.
    #[serde(rename = "linear")]
    Linear,
    /// Carling 1998 / Kern & Koumoutsakos 2006.
    #[serde(rename = "carling")]
    Carling,
}

/// The `[[bodies]]` table exactly as written: every key of every shape and motion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyTable {
    /// Name of the body, unique in the scene.
    pub name: String,
    /// Outline: "naca", "leech", "cylinder" or "block".
    pub shape: ShapeKind,
    /// Chord c = body length L (naca, leech).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub length: Option<f64>,
    /// Thickness ratio t (naca) or absolute full thickness (leech).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thickness: Option<f64>,
    /// "open" (default) or "closed" trailing edge (naca).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trailing_edge: Option<TrailingEdge>,
    /// Radius (cylinder).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    /// Width and height (block).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub size: Option<[f64; 2]>,
    /// Leading edge / head (naca, leech) or centre (cylinder, block) at t = 0.
    pub position: [f64; 2],
    /// "fixed", "translating", "oscillating" or "undulating".
    pub motion: MotionKind,
    /// Velocity [u, v] (translating).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<[f64; 2]>,
    /// Half stroke d of x0 + d (1 − cos 2πt/T) (oscillating).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub displacement: Option<[f64; 2]>,
    /// Amplitude envelope: "linear" or "carling" (undulating).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub envelope: Option<EnvelopeKind>,
    /// Tail amplitude A of the linear envelope A x / L (undulating, linear).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amplitude: Option<f64>,
    /// Wavelength λ (undulating).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wavelength: Option<f64>,
    /// Period T (undulating, oscillating).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub period: Option<f64>,
    /// Phase φ in radians (undulating; default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phase: Option<f64>,
    /// Start-up ramp of the amplitude over ramp_periods · T (undulating; default 0 = none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ramp_periods: Option<f64>,
    /// Rigid degrees of freedom moved by the fluid: "surge", "sway", "yaw" (undulating).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub free: Option<Vec<Freedom>>,
    /// ρ_body / ρ_fluid of a free swimmer (default 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub density_ratio: Option<f64>,
    /// Fraction of the equivalent ellipse's added mass in a free swimmer's update (default 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub added_mass: Option<f64>,
}

impl BodyTable {
    /// The optional keys given in this table, in declaration order.
    fn given_keys(&self) -> Vec<&'static str> {
        [
            ("length", self.length.is_some()),
            ("thickness", self.thickness.is_some()),
            ("trailing_edge", self.trailing_edge.is_some()),
            ("radius", self.radius.is_some()),
            ("size", self.size.is_some()),
            ("velocity", self.velocity.is_some()),
            ("displacement", self.displacement.is_some()),
            ("envelope", self.envelope.is_some()),
            ("amplitude", self.amplitude.is_some()),
            ("wavelength", self.wavelength.is_some()),
            ("period", self.period.is_some()),
            ("phase", self.phase.is_some()),
            ("ramp_periods", self.ramp_periods.is_some()),
            ("free", self.free.is_some()),
            ("density_ratio", self.density_ratio.is_some()),
            ("added_mass", self.added_mass.is_some()),
        ]
        .into_iter()
        .filter_map(|(key, given)| given.then_some(key))
        .collect()
    }
}

/// The keys of an undulating body; the last, the amplitude, belongs to the
/// linear envelope only.
const UNDULATION_KEYS: [&str; 9] = [
    "envelope",
    "wavelength",
    "period",
    "phase",
    "ramp_periods",
    "free",
    "density_ratio",
    "added_mass",
    "amplitude",
];

/// `value` or the error "`<what>` needs `<key>`".
fn required<T>(value: Option<T>, key: &str, what: &str) -> Result<T, String> {
    value.ok_or_else(|| format!("{what} needs `{key}`"))
}

impl TryFrom<BodyTable> for BodyConfig {
    type Error = String;

    /// Checks that the table holds exactly the keys of its shape and motion. The
    /// parser places these errors at the `[[bodies]]` array, so they name the body.
    fn try_from(table: BodyTable) -> Result<Self, String> {
        let name = table.name.clone();
        Self::from_table(table).map_err(|e| format!("body \"{name}\": {e}"))
    }
}

impl BodyConfig {
    fn from_table(table: BodyTable) -> Result<Self, String> {
        let shape_of = format!("shape = \"{}\"", table.shape.name());
        let (shape, shape_keys): (Shape, &[&str]) = match table.shape {
            ShapeKind::Naca => (
                Shape::Naca {
                    length: required(table.length, "length", &shape_of)?,
                    thickness: required(table.thickness, "thickness", &shape_of)?,
                    trailing_edge: table.trailing_edge.unwrap_or_default(),
                },
                &["length", "thickness", "trailing_edge"],
            ),
            ShapeKind::Leech => (
                Shape::Leech {
                    length: required(table.length, "length", &shape_of)?,
                    thickness: required(table.thickness, "thickness", &shape_of)?,
                },
                &["length", "thickness"],
            ),
            ShapeKind::Cylinder => (
                Shape::Cylinder {
                    radius: required(table.radius, "radius", &shape_of)?,
                },
                &["radius"],
            ),
            ShapeKind::Block => (
                Shape::Block {
                    size: required(table.size, "size", &shape_of)?,
                },
                &["size"],
            ),
        };
        let motion_of = format!("motion = \"{}\"", table.motion.name());
        let (motion, motion_keys): (Motion, &[&str]) = match table.motion {
            MotionKind::Fixed => (Motion::Fixed, &[]),
            MotionKind::Translating => (
                Motion::Translating {
                    velocity: required(table.velocity, "velocity", &motion_of)?,
                },
                &["velocity"],
            ),
            MotionKind::Oscillating => (
                Motion::Oscillating {
                    displacement: required(table.displacement, "displacement", &motion_of)?,
                    period: required(table.period, "period", &motion_of)?,
                },
                &["displacement", "period"],
            ),
            MotionKind::Undulating => {
                let envelope = match required(table.envelope, "envelope", &motion_of)? {
                    EnvelopeKind::Linear => Envelope::Linear {
                        amplitude: required(table.amplitude, "amplitude", "envelope = \"linear\"")?,
                    },
                    EnvelopeKind::Carling => Envelope::Carling,
                };
                let keys: &[&str] = match envelope {
                    Envelope::Linear { .. } => &UNDULATION_KEYS,
                    Envelope::Carling => &UNDULATION_KEYS[..UNDULATION_KEYS.len() - 1],
                };
                (
                    Motion::Undulating(Undulation {
                        envelope,
                        wavelength: required(table.wavelength, "wavelength", &motion_of)?,
                        period: required(table.period, "period", &motion_of)?,
                        phase: table.phase.unwrap_or(0.0),
                        ramp_periods: table.ramp_periods.unwrap_or(0.0),
                    }),
                    keys,
                )
            }
        };
        if let Some(stray) = table
            .given_keys()
            .into_iter()
            .find(|key| !shape_keys.contains(key) && !motion_keys.contains(key))
        {
            let carling = table.motion == MotionKind::Undulating
                && table.envelope == Some(EnvelopeKind::Carling);
            let context = if stray == "amplitude" && carling {
                "envelope = \"carling\" (its amplitude comes from the data file)".to_string()
            } else {
                format!("{shape_of} with {motion_of}")
            };
            return Err(format!("`{stray}` does not apply to {context}"));
        }
        let swimming = match table.free {
            Some(list) => Some(FreeSwimming {
                free: freedoms(&list)?,
                density_ratio: table.density_ratio.unwrap_or(1.0),
                added_mass: table.added_mass.unwrap_or(1.0),
            }),
            None => {
                if let Some(key) = [
                    ("density_ratio", table.density_ratio.is_some()),
                    ("added_mass", table.added_mass.is_some()),
                ]
                .into_iter()
                .find_map(|(key, given)| given.then_some(key))
                {
                    return Err(format!(
                        "`{key}` applies to a free swimmer only: add `free = [\"surge\"]` (or more) or drop it"
                    ));
                }
                None
            }
        };
        Ok(BodyConfig {
            name: table.name,
            shape,
            position: table.position,
            motion,
            swimming,
        })
    }
}

impl From<BodyConfig> for BodyTable {
    fn from(config: BodyConfig) -> Self {
        let mut table = BodyTable {
            name: config.name,
            shape: ShapeKind::Naca,
            length: None,
            thickness: None,
            trailing_edge: None,
            radius: None,
            size: None,
            position: config.position,
            motion: MotionKind::Fixed,
            velocity: None,
            displacement: None,
            envelope: None,
            amplitude: None,
            wavelength: None,
            period: None,
            phase: None,
            ramp_periods: None,
            free: None,
            density_ratio: None,
            added_mass: None,
        };
        if let Some(swimming) = config.swimming {
            table.free = Some(swimming.free.list());
            table.density_ratio = Some(swimming.density_ratio);
            table.added_mass = Some(swimming.added_mass);
        }
        match config.shape {
            Shape::Naca {
                length,
                thickness,
                trailing_edge,
            } => {
                table.length = Some(length);
                table.thickness = Some(thickness);
                table.trailing_edge = Some(trailing_edge);
            }
            Shape::Leech { length, thickness } => {
                table.shape = ShapeKind::Leech;
                table.length = Some(length);
                table.thickness = Some(thickness);
            }
            Shape::Cylinder { radius } => {
                table.shape = ShapeKind::Cylinder;
                table.radius = Some(radius);
            }
            Shape::Block { size } => {
                table.shape = ShapeKind::Block;
                table.size = Some(size);
            }
        }
        match config.motion {
            Motion::Fixed => {}
            Motion::Translating { velocity } => {
                table.motion = MotionKind::Translating;
                table.velocity = Some(velocity);
            }
            Motion::Oscillating {
                displacement,
                period,
            } => {
                table.motion = MotionKind::Oscillating;
                table.displacement = Some(displacement);
                table.period = Some(period);
            }
            Motion::Undulating(u) => {
                table.motion = MotionKind::Undulating;
                match u.envelope {
                    Envelope::Linear { amplitude } => {
                        table.envelope = Some(EnvelopeKind::Linear);
                        table.amplitude = Some(amplitude);
                    }
                    Envelope::Carling => table.envelope = Some(EnvelopeKind::Carling),
                }
                table.wavelength = Some(u.wavelength);
                table.period = Some(u.period);
                table.phase = Some(u.phase);
                table.ramp_periods = Some(u.ramp_periods);
            }
        }
        table
    }
}

/// The freedoms of a `free` list: at least one, none twice.
fn freedoms(list: &[Freedom]) -> Result<Freedoms, String> {
    if list.is_empty() {
        return Err(
            "`free` is empty: list the rigid degrees of freedom the fluid moves (\"surge\", \"sway\", \"yaw\"), or drop the key for a prescribed body"
                .to_string(),
        );
    }
    let mut free = Freedoms::default();
    for f in list {
        let (slot, name) = match f {
            Freedom::Surge => (&mut free.surge, "surge"),
            Freedom::Sway => (&mut free.sway, "sway"),
            Freedom::Yaw => (&mut free.yaw, "yaw"),
        };
        if *slot {
            return Err(format!("`free` lists \"{name}\" twice"));
        }
        *slot = true;
    }
    Ok(free)
}

/// `prefix.field`, or `field` when the prefix is empty.
fn key(prefix: &str, field: &str) -> String {
    if prefix.is_empty() {
        field.to_string()
    } else {
        format!("{prefix}.{field}")
    }
}

/// Err("<key>: must be a finite number > 0, got <value>") unless `value` is.
fn positive(prefix: &str, field: &str, value: f64) -> Result<(), String> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(format!(
            "{}: must be a finite number > 0, got {value}",
            key(prefix, field)
        ))
    }
}

/// Err("<key>: must be finite, got <value>") unless every component is.
fn finite(prefix: &str, field: &str, values: &[f64]) -> Result<(), String> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(format!(
            "{}: must be finite, got {values:?}",
            key(prefix, field)
        ))
    }
}

impl BodyConfig {
    /// Checks the ranges serde cannot; `key_prefix` (e.g. `bodies[2]`) starts every key named.
    pub fn validate(&self, key_prefix: &str) -> Result<(), String> {
        let p = key_prefix;
        if self.name.trim().is_empty() {
            return Err(format!("{}: must not be empty", key(p, "name")));
        }
        finite(p, "position", &self.position)?;
        match self.shape {
            Shape::Naca {
                length, thickness, ..
            } => {
                positive(p, "length", length)?;
                positive(p, "thickness", thickness)?;
                if thickness >= 1.0 {
                    return Err(format!(
                        "{}: is the ratio t = thickness / chord and must be < 1, got {thickness}",
                        key(p, "thickness")
                    ));
                }
            }
            Shape::Leech { length, thickness } => {
                positive(p, "length", length)?;
                positive(p, "thickness", thickness)?;
            }
            Shape::Cylinder { radius } => positive(p, "radius", radius)?,
            Shape::Block { size } => {
                positive(p, "size[0]", size[0])?;
                positive(p, "size[1]", size[1])?;
            }
        }
        match self.motion {
            Motion::Fixed => {}
            Motion::Translating { velocity } => finite(p, "velocity", &velocity)?,
            Motion::Oscillating {
                displacement,
                period,
            } => {
                finite(p, "displacement", &displacement)?;
                positive(p, "period", period)?;
            }
            Motion::Undulating(u) => {
                if matches!(self.shape, Shape::Cylinder { .. } | Shape::Block { .. }) {
                    return Err(format!(
                        "{}: \"undulating\" needs a slender body (shape = \"naca\" or \"leech\")",
                        key(p, "motion")
                    ));
                }
                if let Envelope::Linear { amplitude } = u.envelope
                    && !(amplitude.is_finite() && amplitude >= 0.0)
                {
                    return Err(format!(
                        "{}: must be a finite number ≥ 0, got {amplitude}",
                        key(p, "amplitude")
                    ));
                }
                positive(p, "wavelength", u.wavelength)?;
                positive(p, "period", u.period)?;
                finite(p, "phase", &[u.phase])?;
                if !(u.ramp_periods.is_finite() && u.ramp_periods >= 0.0) {
                    return Err(format!(
                        "{}: must be a finite number ≥ 0, got {}",
                        key(p, "ramp_periods"),
                        u.ramp_periods
                    ));
                }
            }
        }
        if let Some(swimming) = self.swimming {
            if !matches!(self.motion, Motion::Undulating(_)) {
                return Err(format!(
                    "{}: free swimming needs motion = \"undulating\" (the undulation it swims with)",
                    key(p, "free")
                ));
            }
            if swimming.free == Freedoms::default() {
                return Err(format!("{}: no degree of freedom is free", key(p, "free")));
            }
            let ratio = swimming.density_ratio;
            if !(ratio.is_finite() && ratio > 0.0) {
                return Err(format!(
                    "{}: is the body's density over the fluid's (1 = neutrally buoyant) and must be a finite number > 0, got {ratio}",
                    key(p, "density_ratio")
                ));
            }
            let added = swimming.added_mass;
            if !(added.is_finite() && added >= 0.0) {
                return Err(format!(
                    "{}: is a fraction of the equivalent ellipse's added mass (0 = plain explicit update) and must be a finite number ≥ 0, got {added}",
                    key(p, "added_mass")
                ));
            }
        }
        Ok(())
    }
}

/// Validates every body of a scene as `<key>[i]` and checks that names are unique.
pub fn validate_bodies(bodies: &[BodyConfig], key: &str) -> Result<(), String> {
    for (i, body) in bodies.iter().enumerate() {
        body.validate(&format!("{key}[{i}]"))?;
        if let Some(j) = bodies[..i].iter().position(|b| b.name == body.name) {
            return Err(format!(
                "{key}[{i}].name: \"{}\" is already the name of {key}[{j}]",
                body.name
            ));
        }
    }
    Ok(())
}

/// A run-time change of an undulating body's gait (the body node applies it
/// on a [`crate::wire::BodyCommand`]): the amplitude envelope A(x) and the
/// frequency 1/T of the scene, each times a scale, reached smoothly over
/// `transition` seconds from the values in force when it is applied. The phase
/// θ = 2π x/λ − Φ(t) + φ is integrated (dΦ/dt = 2π f(t)), so a change of
/// frequency never moves the body at once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UndulationChange {
    /// New amplitude over the scene's envelope A(x) (1 = as configured, 0 = straight).
    pub amplitude_scale: f64,
    /// New frequency over the scene's 1/T (1 = as configured, 0 = the wave stops).
    pub frequency_scale: f64,
    /// Seconds over which both move from their current values to the new ones.
    pub transition: f64,
}

impl UndulationChange {
    /// Checks the ranges: scales finite and ≥ 0, transition finite and > 0
    /// (a sudden change of amplitude would move the body at once).
    pub fn validate(&self) -> Result<(), String> {
        for (field, value) in [
            ("amplitude_scale", self.amplitude_scale),
            ("frequency_scale", self.frequency_scale),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(format!("{field}: must be a finite number ≥ 0, got {value}"));
            }
        }
        positive("", "transition", self.transition)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A scene fragment holding only the bodies, as the scene config will.
    #[derive(Debug, Deserialize, Serialize)]
    #[serde(deny_unknown_fields)]
    struct Bodies {
        bodies: Vec<BodyConfig>,
    }

    const FOUR_BODIES: &str = r#"
[[bodies]]
name = "foil"
shape = "naca"
length = 1.0
thickness = 0.12
trailing_edge = "closed"
position = [1.0, 1.5]
motion = "undulating"
envelope = "linear"
amplitude = 0.1
wavelength = 1.0
period = 1.0
phase = 1.5707963267948966
ramp_periods = 1.0

[[bodies]]
name = "eel"
shape = "leech"
length = 1.0
thickness = 0.04
position = [1.0, 0.5]
motion = "undulating"
envelope = "carling"
wavelength = 1.0
period = 1.0

[[bodies]]
name = "sphere"
shape = "cylinder"
radius = 1.0
position = [4.0, 4.0]
motion = "translating"
velocity = [0.1, 0.0]

[[bodies]]
name = "block"
shape = "block"
size = [0.2, 0.2]
position = [0.5, 0.5]
motion = "fixed"
"#;

    fn parse(text: &str) -> Result<Vec<BodyConfig>, String> {
        toml::from_str::<Bodies>(text)
            .map(|b| b.bodies)
            .map_err(|e| e.to_string())
    }

    #[test]
    fn four_bodies_parse_with_their_own_values() {
        let bodies = parse(FOUR_BODIES).unwrap();
        validate_bodies(&bodies, "bodies").unwrap();
        assert_eq!(bodies.len(), 4);
        assert_eq!(
            bodies[0].shape,
            Shape::Naca {
                length: 1.0,
                thickness: 0.12,
                trailing_edge: TrailingEdge::Closed
            }
        );
        let Motion::Undulating(u) = bodies[0].motion else {
            panic!("foil undulates");
        };
        assert_eq!(u.envelope, Envelope::Linear { amplitude: 0.1 });
        assert_eq!(
            (u.phase, u.ramp_periods),
            (std::f64::consts::FRAC_PI_2, 1.0)
        );
        let Motion::Undulating(u) = bodies[1].motion else {
            panic!("eel undulates");
        };
        assert_eq!(u.envelope, Envelope::Carling);
        assert_eq!((u.phase, u.ramp_periods), (0.0, 0.0));
        assert_eq!(
            bodies[2].motion,
            Motion::Translating {
                velocity: [0.1, 0.0]
            }
        );
        assert_eq!(bodies[3].motion, Motion::Fixed);
    }

    #[test]
    fn bodies_round_trip_through_toml() {
        let bodies = parse(FOUR_BODIES).unwrap();
        let text = toml::to_string(&Bodies {
            bodies: bodies.clone(),
        })
        .unwrap();
        assert_eq!(parse(&text).unwrap(), bodies);
    }

    #[test]
    fn unknown_key_is_named_with_its_line() {
        let text = FOUR_BODIES.replace("radius = 1.0", "radius = 1.0\nradiuss = 2.0");
        let e = parse(&text).unwrap_err();
        assert!(e.contains("radiuss"), "{e}");
        assert!(e.contains("line 32"), "{e}");
    }

    #[test]
    fn key_of_another_shape_or_motion_is_named() {
        let text = FOUR_BODIES.replace("radius = 1.0", "radius = 1.0\nthickness = 0.1");
        let e = parse(&text).unwrap_err();
        assert!(
            e.contains("`thickness` does not apply to shape = \"cylinder\""),
            "{e}"
        );
        let text = FOUR_BODIES.replace(
            "envelope = \"carling\"",
            "envelope = \"carling\"\namplitude = 0.2",
        );
        let e = parse(&text).unwrap_err();
        assert!(
            e.contains("`amplitude` does not apply to envelope = \"carling\""),
            "{e}"
        );
        let text = FOUR_BODIES.replace("motion = \"fixed\"", "motion = \"fixed\"\nperiod = 1.0");
        let e = parse(&text).unwrap_err();
        assert!(e.contains("`period` does not apply"), "{e}");
    }

    #[test]
    fn missing_key_is_named() {
        let text = FOUR_BODIES.replace("velocity = [0.1, 0.0]", "");
        let e = parse(&text).unwrap_err();
        assert!(
            e.contains("motion = \"translating\" needs `velocity`"),
            "{e}"
        );
        assert!(e.contains("body \"sphere\""), "{e}");
        let text = FOUR_BODIES.replace("amplitude = 0.1", "");
        let e = parse(&text).unwrap_err();
        assert!(e.contains("envelope = \"linear\" needs `amplitude`"), "{e}");
    }

    #[test]
    fn negative_thickness_is_rejected_by_name() {
        let text = FOUR_BODIES.replace("thickness = 0.04", "thickness = -0.04");
        let bodies = parse(&text).unwrap();
        let e = validate_bodies(&bodies, "bodies").unwrap_err();
        assert!(e.starts_with("bodies[1].thickness: must be"), "{e}");
        assert!(e.contains("-0.04"), "{e}");
    }

    #[test]
    fn out_of_range_values_are_named() {
        let cases = [
            ("thickness = 0.12", "thickness = 1.2", "bodies[0].thickness"),
            ("amplitude = 0.1", "amplitude = -0.1", "bodies[0].amplitude"),
            (
                "ramp_periods = 1.0",
                "ramp_periods = -1.0",
                "bodies[0].ramp_periods",
            ),
            ("radius = 1.0", "radius = 0.0", "bodies[2].radius"),
            (
                "size = [0.2, 0.2]",
                "size = [0.2, -0.2]",
                "bodies[3].size[1]",
            ),
            (
                "velocity = [0.1, 0.0]",
                "velocity = [nan, 0.0]",
                "bodies[2].velocity",
            ),
        ];
        for (from, to, key) in cases {
            let bodies = parse(&FOUR_BODIES.replace(from, to)).unwrap();
            let e = validate_bodies(&bodies, "bodies").unwrap_err();
            assert!(e.starts_with(key), "{to}: {e}");
        }
    }

    #[test]
    fn undulating_cylinder_and_duplicate_names_are_rejected() {
        let mut bodies = parse(FOUR_BODIES).unwrap();
        bodies[2].motion = bodies[0].motion;
        let e = validate_bodies(&bodies, "bodies").unwrap_err();
        assert!(e.starts_with("bodies[2].motion"), "{e}");
        let mut bodies = parse(FOUR_BODIES).unwrap();
        bodies[3].name = "foil".into();
        let e = validate_bodies(&bodies, "bodies").unwrap_err();
        assert!(
            e.contains("bodies[3].name") && e.contains("bodies[0]"),
            "{e}"
        );
    }

    /// FOUR_BODIES with its eel (bodies[1]) free in surge and yaw.
    fn free_swimmer() -> String {
        FOUR_BODIES.replace(
            "envelope = \"carling\"",
            "envelope = \"carling\"\nfree = [\"surge\", \"yaw\"]\ndensity_ratio = 0.5",
        )
    }

    #[test]
    fn free_swimmer_parses_with_defaults_and_round_trips() {
        let bodies = parse(&free_swimmer()).unwrap();
        validate_bodies(&bodies, "bodies").unwrap();
        let swimming = bodies[1].swimming.expect("a free swimmer");
        assert_eq!(
            swimming.free,
            Freedoms {
                surge: true,
                sway: false,
                yaw: true
            }
        );
        assert_eq!((swimming.density_ratio, swimming.added_mass), (0.5, 1.0));
        let text = toml::to_string(&Bodies {
            bodies: bodies.clone(),
        })
        .unwrap();
        assert_eq!(parse(&text).unwrap(), bodies);
        // Without `free` the same body is prescribed.
        let text = free_swimmer()
            .replace("free = [\"surge\", \"yaw\"]\n", "")
            .replace("density_ratio = 0.5\n", "");
        assert_eq!(parse(&text).unwrap()[1].swimming, None);
    }

    #[test]
    fn bad_free_swimming_keys_are_named() {
        for (from, to, expected) in [
            (
                "density_ratio = 0.5",
                "density_ratio = -2.5",
                "bodies[1].density_ratio: is the body's density over the fluid's",
            ),
            (
                "density_ratio = 0.5",
                "density_ratio = 0.0",
                "bodies[1].density_ratio",
            ),
            (
                "density_ratio = 0.5",
                "added_mass = nan",
                "bodies[1].added_mass",
            ),
        ] {
            let bodies = parse(&free_swimmer().replace(from, to)).unwrap();
            let e = validate_bodies(&bodies, "bodies").unwrap_err();
            assert!(e.starts_with(expected), "{to}: {e}");
            assert!(e.contains("got"), "{e}");
        }
        let bodies =
            parse(&free_swimmer().replace("density_ratio = 0.5", "density_ratio = -2.5")).unwrap();
        let e = validate_bodies(&bodies, "bodies").unwrap_err();
        assert!(e.ends_with("got -2.5"), "{e}");
        let free = "free = [\"surge\", \"yaw\"]";
        for (from, to, expected) in [
            (free, "free = []", "`free` is empty"),
            (
                free,
                "free = [\"surge\", \"surge\"]",
                "`free` lists \"surge\" twice",
            ),
            (free, "free = [\"heave\"]", "heave"),
            (free, "", "`density_ratio` applies to a free swimmer only"),
            (
                "density_ratio = 0.5",
                "density_ratio = \"heavy\"",
                "density_ratio",
            ),
        ] {
            let e = parse(&free_swimmer().replace(from, to)).unwrap_err();
            assert!(e.contains(expected), "{to}: {e}");
        }
        let translating = FOUR_BODIES.replace(
            "velocity = [0.1, 0.0]",
            "velocity = [0.1, 0.0]\nfree = [\"surge\"]",
        );
        let e = parse(&translating).unwrap_err();
        assert!(
            e.contains(
                "`free` does not apply to shape = \"cylinder\" with motion = \"translating\""
            ),
            "{e}"
        );
    }
}
