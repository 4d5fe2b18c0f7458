//! tisph body node: kinematics of undulating (NACA, leech) and rigid (cylinder,
//! block) bodies, sampled as boundary particles and surface samples for the
//! fluid node (DESIGN §2 fictitious domain and forces, §3 bodies), and free
//! swimmers whose rigid motion follows the fluid's forces ([`SceneBodies`]).
//!
//! A library with no I/O (the two reference tables it reads, the NACA
//! coefficients and the swimmer kinematics, are compiled in:
//! [`protocol::data`]) and no bus: the bus adapter comes with the binary.
//!
//! ```no_run
//! use body_node::Body;
//! use protocol::bodies::{BodyConfig, Envelope, Motion, Shape, TrailingEdge, Undulation};
//!
//! let foil = BodyConfig {
//!     name: "foil".into(),
//!     shape: Shape::Naca { length: 1.0, thickness: 0.12, trailing_edge: TrailingEdge::Closed },
//!     position: [1.0, 1.5],
//!     motion: Motion::Undulating(Undulation {
//!         envelope: Envelope::Linear { amplitude: 0.1 },
//!         wavelength: 1.0,
//!         period: 1.0,
//!         phase: 0.0,
//!         ramp_periods: 1.0,
//!     }),
//!     swimming: None,
//! };
//! let body = Body::new(&foil, 0.01)?;
//! let state = body.state(0.5); // positions, exact velocities, normals, surface samples
//! assert_eq!(state.positions.len(), body.particle_count());
//! # Ok::<(), body_node::BodyError>(())
//! ```

mod body;
mod control;
mod error;
mod free;
mod midline;
mod naca;
#[cfg(feature = "bus")]
pub mod node;
mod sampling;
mod scene;
mod section;

pub use body::Body;
pub use control::{CommandCounts, CommandRejection, Controls};
pub use error::BodyError;
pub use free::FluidAround;
pub use midline::{CARLING_SET, Midline, MidlinePoint};
pub use naca::{NacaCoefficients, NacaThickness};
pub use protocol::data::DataError;
pub use protocol::state::{BodyState, SurfaceSamples};
pub use scene::SceneBodies;
