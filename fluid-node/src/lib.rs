//! tisph fluid node: SPH particles with a weakly compressible or a truly
//! incompressible (projection) pressure, the thesis's FEM pressure grid, and
//! the outputs of a run. The solver modules do no I/O; [`output`] and [`run`]
//! are the only ones that write files.

pub mod bodies;
pub mod fem;
pub mod fem_internal;
pub mod frames;
pub mod kernel;
pub mod link;
pub mod mls;
pub mod neighbours;
#[cfg(feature = "bus")]
pub mod node;
pub mod operators;
pub mod output;
pub mod particles;
pub mod pressure_fem;
pub mod pressure_sph;
pub mod projection;
pub mod replay;
pub mod run;
pub mod sampling;
pub mod scene;
pub mod simulation;
pub mod timing;
pub mod wcsph;
