//! tisph recorder: the MCAP log of a run.
//!
//! [`McapRecorder`] writes `run.mcap` from the protocol messages themselves (a
//! standalone run) or from raw `(key, payload)` pairs off the bus (the
//! `recorder` binary, through [`bus::BusSubscription`] with the `bus` feature);
//! both write the same log. [`recover`] repairs a log whose writer was killed;
//! [`read_log`] reads one back, as far as it is readable.
//!
//! Channels, one per key expression, each with a JSON Schema:
//!
//! | topic | encoding | schema |
//! |---|---|---|
//! | `tisph/<run>/step/request` | cbor (the bus payload) | `tisph.StepRequest` |
//! | `tisph/<run>/step/bodies/<node>` | cbor (the bus payload) | `tisph.BodyStates` |
//! | `tisph/<run>/run_info` | cbor (the bus payload) | `tisph.RunInfo` |
//! | `tisph/<run>/frame` | json | `foxglove.PointCloud` |
//! | `tisph/<run>/forces` | json | `tisph.Forces` |
//! | `tisph/<run>/diagnostics` | json | `tisph.Diagnostics` |
//! | `tisph/<run>/alive/<node>` | json | `tisph.Liveliness` |
//! | `tisph/<run>/control/<node>` | json | `tisph.BodyCommand` |
//! | `invalid` | json | `tisph.InvalidMessage` |
//!
//! The MCAP sequence of a message is its step, the publish time its simulated
//! time in nanoseconds, the log time when it was recorded.

#[cfg(feature = "bus")]
pub mod bus;
#[cfg(feature = "bus")]
pub mod node;
pub mod read;
mod recover;
mod schemas;
mod writer;

pub use read::{LogMessage, RecordedLog, read_log};
pub use recover::{Damage, RecoverError, RecoveryReport, recover};
pub use writer::{
    ChannelCount, FILE_NAME, INVALID_TOPIC, McapRecorder, Received, Recorded, RecorderError,
    RecorderOptions, RecordingSummary, now_ns,
};
