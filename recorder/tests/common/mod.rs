//! A small run's worth of messages, shared by the recorder's tests.

use protocol::wire::{
    BodyForce, BodyStateMsg, BodyStates, Diagnostics, Forces, Header, KIND_BODY, KIND_FLUID,
    KIND_WALL, NodeName, ParticleFrame, RunId, STATUS_FINISHED, STATUS_RUNNING, StepRequest,
};

pub const STEPS: u64 = 6;
pub const DT: f64 = 0.01;
/// A frame every this many steps.
pub const FRAME_EVERY: u64 = 2;

pub fn run() -> RunId {
    RunId::new("r1").unwrap()
}

pub fn body_node() -> NodeName {
    NodeName::new("bodies").unwrap()
}

/// One step's messages, in the order the fluid node and the body node publish them.
pub struct Step {
    pub request: StepRequest,
    pub states: BodyStates,
    pub forces: Forces,
    pub diagnostics: Diagnostics,
    pub frame: Option<ParticleFrame>,
}

/// Values that are awkward for a codec: -0.0, a subnormal, thirds, a NaN.
fn awkward(step: u64, i: usize) -> f64 {
    match i % 4 {
        0 => -0.0,
        1 => 5e-324 * (step + 1) as f64,
        2 => (step as f64 + 1.0) / 3.0,
        _ => 1.0 + f64::EPSILON * step as f64,
    }
}

pub fn steps() -> Vec<Step> {
    let run = run();
    (0..STEPS)
        .map(|n| {
            let t = n as f64 * DT;
            let force = BodyForce {
                body: "fish".into(),
                fx: awkward(n, 2),
                fy: awkward(n, 1),
                torque: -0.5,
                power: if n == 0 { f64::NAN } else { 0.1 * n as f64 },
                fx_pressure: awkward(n, 3),
                fy_pressure: awkward(n, 4),
                fx_viscous: awkward(n, 2) - awkward(n, 3),
                fy_viscous: f64::NAN,
            };
            let positions: Vec<[f64; 2]> = (0..4).map(|i| [awkward(n, i), 0.5]).collect();
            let last = n + 1 == STEPS;
            Step {
                request: StepRequest {
                    header: Header::new(&run, n, t),
                    dt: DT + f64::EPSILON * n as f64,
                    next_time: t + DT,
                    forces: vec![force.clone()],
                },
                states: BodyStates {
                    header: Header::new(&run, n, t + DT),
                    bodies: vec![BodyStateMsg {
                        name: "fish".into(),
                        velocities: vec![[0.1, -0.0]; positions.len()],
                        normals: vec![[0.0, 1.0]; positions.len()],
                        volumes: vec![1e-4; positions.len()],
                        positions,
                        surface_positions: vec![[0.25, 0.5]],
                        surface_normals: vec![[1.0, 0.0]],
                        surface_weights: vec![0.01],
                        surface_velocities: vec![[0.1, 0.0]],
                        rigid: None,
                    }],
                },
                forces: Forces {
                    header: Header::new(&run, n, t),
                    forces: vec![force],
                },
                diagnostics: Diagnostics {
                    header: Header::new(&run, n, t),
                    dt: DT,
                    max_speed: 1.0 + n as f64,
                    kinetic_energy: 0.5,
                    penetrations: n,
                    divergence_rms: if n % 2 == 0 { f64::NAN } else { 1e-3 },
                    status: if last {
                        STATUS_FINISHED
                    } else {
                        STATUS_RUNNING
                    }
                    .into(),
                },
                frame: (n % FRAME_EVERY == 0).then(|| ParticleFrame {
                    header: Header::new(&run, n, t),
                    positions: vec![[awkward(n, 1), 0.0], [0.5, 0.5], [1.0, 1.0]],
                    velocities: vec![[0.0, 0.0], [1.0, -1.0], [0.0, 0.0]],
                    pressure: vec![1.0, 2.0, f64::NAN],
                    kind: vec![KIND_FLUID, KIND_BODY, KIND_WALL],
                }),
            }
        })
        .collect()
}
