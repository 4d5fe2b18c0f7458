//! The recorder's side of the bus: every key of a run, and every node's liveliness.

use crate::writer::{McapRecorder, Received, Recorded, RecorderError};
use protocol::bus::{BusEvent, EventStream};
use protocol::wire::{NodeName, RunId, keys};
use protocol::zenoh;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::RecvTimeoutError;
use std::time::Duration;

/// Samples waiting to be recorded before the zenoh callbacks block (as zenoh's
/// own FIFO handler does), so a slow disk holds the publishers back rather than
/// losing messages.
const QUEUE: usize = 4096;

/// How often the stop flag and the flush timer are looked at while the bus is quiet.
const POLL: Duration = Duration::from_millis(100);

/// Why recording stopped.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RunEnd {
    /// The fluid node's diagnostics said the run is over: `"finished"`, or the error.
    Ended { status: String },
    /// A node the run cannot go on without lost its liveliness token before saying so.
    NodeDied { node: NodeName },
    /// The stop flag was raised (SIGINT or SIGTERM).
    Stopped,
}

/// Subscriptions to `tisph/<run>/**` and to the liveliness tokens of the run,
/// each sample stamped with its arrival time.
pub struct BusSubscription {
    run: RunId,
    stream: EventStream,
}

impl BusSubscription {
    /// Declares the subscribers; from here on nothing published in `run` is missed.
    pub fn subscribe(session: &zenoh::Session, run: &RunId) -> Result<Self, RecorderError> {
        let stream = EventStream::subscribe(
            session,
            &[keys::all(run)],
            Some(&keys::all_liveliness(run)),
            QUEUE,
        )
        .map_err(|e| RecorderError::Bus(e.to_string()))?;
        Ok(Self {
            run: run.clone(),
            stream,
        })
    }

    /// Records every sample until the run ends, the fluid node dies or `stop`
    /// is raised; then records what is already queued and returns why it stopped.
    /// A payload that cannot be accepted is recorded as invalid and reported on
    /// stderr; it never stops the recording.
    pub fn record(
        &self,
        recorder: &mut McapRecorder,
        stop: &AtomicBool,
    ) -> Result<RunEnd, RecorderError> {
        let end = loop {
            if stop.load(Ordering::SeqCst) {
                break RunEnd::Stopped;
            }
            match self.stream.events.recv_timeout(POLL) {
                Ok(event) => {
                    if let Some(end) = self.handle(recorder, event)? {
                        break end;
                    }
                }
                Err(RecvTimeoutError::Timeout) => recorder.flush_if_due()?,
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(RecorderError::Bus(
                        "the zenoh subscribers were closed".to_string(),
                    ));
                }
            }
        };
        while let Ok(event) = self.stream.events.try_recv() {
            self.handle(recorder, event)?;
        }
        Ok(end)
    }

    fn handle(
        &self,
        recorder: &mut McapRecorder,
        event: BusEvent,
    ) -> Result<Option<RunEnd>, RecorderError> {
        match event {
            BusEvent::Sample {
                key,
                payload,
                received: log_time,
            } => match recorder.record_raw(&key, &payload, log_time)? {
                Recorded::Message(Received::Diagnostics(d)) if d.ends_run() => {
                    Ok(Some(RunEnd::Ended { status: d.status }))
                }
                Recorded::Message(_) => Ok(None),
                Recorded::Invalid { key, error } => {
                    eprintln!("recorder: invalid payload on {key}: {error}");
                    Ok(None)
                }
            },
            BusEvent::Liveliness {
                key,
                alive,
                received: log_time,
            } => {
                let Some(node) = keys::liveliness_node(&self.run, &key) else {
                    eprintln!("recorder: ignoring liveliness token {key}: not a node of the run");
                    return Ok(None);
                };
                recorder.record_liveliness(&node, alive, log_time)?;
                eprintln!(
                    "recorder: node {node} {}",
                    if alive { "is up" } else { "is gone" }
                );
                Ok((!alive && node.as_str() == keys::FLUID_NODE)
                    .then_some(RunEnd::NodeDied { node }))
            }
        }
    }
}
