//! tisph recorder: the MCAP log of a run.
//!
//! [`McapRecorder`] writes `run.mcap` from the protocol messages themselves (a
//! standalone run) or from raw `(key, payload)` pairs off the bus (the
//! `recorder` binary, through [`bus::BusSubscription`] with the `bus` feature);
//! both write the same log. [`read_log`] reads a log back as far as it is
//! readable, and [`recover`] repairs a log whose writer was killed.
//!
//! Channels, one per key expression, each with a JSON Schema:
//!
//! | topic | encoding | schema |
//! |---|---|---|
//! | `tisph/<run>/step/request` | cbor (the bus payload) | `tisph.StepRequest` |
//! | `tisph/<run>/step/bodies/<node>` | cbor (the bus payload) | `tisph.BodyStates` |
//! | `tisph/<run>/frame` | json | `foxglove.PointCloud` |
//! | `tisph/<run>/forces` | json | `tisph.Forces` |
//! | `tisph/<run>/diagnostics` | json | `tisph.Diagnostics` |
//! | `tisph/<run>/alive/<node>` | json | `tisph.Liveliness` |
//! | `invalid` | json | `tisph.InvalidMessage` |
//!
//! The MCAP sequence of a message is its step, the publish time its simulated
//! time in nanoseconds, the log time when it was recorded.

#[cfg(feature = "bus")]
pub mod bus;
#[cfg(feature = "bus")]
pub mod node;
mod read;
mod recover;
mod schemas;
mod writer;

pub use read::{Damage, LogError, LogMessage, ReadReport, read_log};
pub use recover::{RecoverError, RecoveryReport, recover};
pub use writer::{
    ChannelCount, FILE_NAME, INVALID_TOPIC, McapRecorder, Received, Recorded, RecorderError,
    RecorderOptions, RecordingSummary, now_ns,
};
