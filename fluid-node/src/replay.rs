//! The body states of a recorded run, served step by step to a fresh fluid
//! node (`tisph replay --fluid`) in place of a body node.
//!
//! The log keeps the exact CBOR of every step request and body-states
//! message, so a replayed fluid node that makes the same requests gets the
//! same body states bit for bit, and ends in the same state. Each request is
//! compared with the recorded one before it is answered: the first request
//! that differs (another time step, other forces) stops the replay with the
//! step and the difference, and a log that ends early stops it at its last
//! recorded step with the damage the reader found.

use crate::link::LinkError;
use protocol::wire::{self, BodyStates, Header, RunId, RunInfo, StepRequest, keys};
use recorder::RecordedLog;
use std::collections::BTreeMap;

/// The recorded coupling messages of one run, by step.
#[derive(Debug)]
pub struct RecordedSteps {
    /// The recorded step requests.
    requests: BTreeMap<u64, StepRequest>,
    /// Every recorded body-states message of each step, in log order.
    states: BTreeMap<u64, Vec<BodyStates>>,
    /// What the reader said about the end of the file; `None` when complete.
    damage: Option<String>,
}

impl RecordedSteps {
    /// The step requests and body states of `log`; an error names a message
    /// that does not decode.
    pub fn from_log(log: &RecordedLog) -> Result<Self, String> {
        let run = log.run_id()?;
        let mut requests = BTreeMap::new();
        let mut states: BTreeMap<u64, Vec<BodyStates>> = BTreeMap::new();
        for m in &log.messages {
            let what = |e: wire::DecodeError| {
                format!(
                    "{}: message {} on {}: {e}",
                    log.path.display(),
                    m.sequence,
                    m.topic
                )
            };
            match keys::Topic::parse(&run, &m.topic) {
                Some(keys::Topic::StepRequest) => {
                    let r: StepRequest = wire::decode(&m.data).map_err(what)?;
                    // The first request of a step is the one answered (step 0 may be re-sent).
                    requests.entry(r.header.step).or_insert(r);
                }
                Some(keys::Topic::BodyStates(_)) => {
                    let s: BodyStates = wire::decode(&m.data).map_err(what)?;
                    states.entry(s.header.step).or_default().push(s);
                }
                _ => {}
            }
        }
        Ok(Self {
            requests,
            states,
            damage: log.damage.as_ref().map(|d| {
                format!(
                    "the log is cut at byte {} of {} ({})",
                    d.offset, log.bytes, d.reason
                )
            }),
        })
    }

    /// The last step with a recorded request, and the time its states were asked for.
    pub fn last_step(&self) -> Option<(u64, f64)> {
        self.requests
            .last_key_value()
            .map(|(&n, r)| (n, r.next_time))
    }

    /// How the log ends, for messages.
    pub fn ending(&self) -> String {
        let last = match self.last_step() {
            Some((n, t)) => format!("its last step request is step {n} (t = {t})"),
            None => "it holds no step request".to_string(),
        };
        match &self.damage {
            Some(d) => format!("{d}; {last}"),
            None => last,
        }
    }

    /// The recorded body states answering `request` (re-headed for `run`),
    /// one per body of `bodies`: for each body the first recorded one of the
    /// step at the requested time, as the fluid node accepted them. An error
    /// when the request differs from the recorded one or the log has none.
    pub fn answer(
        &self,
        request: &StepRequest,
        run: &RunId,
        bodies: &[String],
    ) -> Result<BodyStates, LinkError> {
        let n = request.header.step;
        let recorded = self.requests.get(&n).ok_or_else(|| {
            LinkError::Protocol(format!(
                "the replay asked for step {n} (t = {}), which the log does not hold: {}",
                request.next_time,
                self.ending()
            ))
        })?;
        if let Some(difference) = difference(recorded, request) {
            return Err(LinkError::Protocol(format!(
                "the replay diverged from the recording at step {n}: {difference} \
                 (another scene setting or solver build than the recorded run's)"
            )));
        }
        let mut answer = BodyStates {
            header: Header::new(run, n, request.next_time),
            bodies: Vec::with_capacity(bodies.len()),
        };
        let recorded_states = self.states.get(&n).map_or(&[][..], Vec::as_slice);
        for name in bodies {
            let state = recorded_states
                .iter()
                .filter(|s| s.header.time.to_bits() == request.next_time.to_bits())
                .flat_map(|s| &s.bodies)
                .find(|b| &b.name == name)
                .ok_or_else(|| {
                    LinkError::Protocol(format!(
                        "the log has the request of step {n} but no state of body {name:?} \
                         at t = {}: {}",
                        request.next_time,
                        self.ending()
                    ))
                })?;
            answer.bodies.push(state.clone());
        }
        Ok(answer)
    }
}

/// The first way `replayed` differs from `recorded` (run ids aside), if any.
fn difference(recorded: &StepRequest, replayed: &StepRequest) -> Option<String> {
    let bits = |x: f64| x.to_bits();
    let field = |name: &str, a: f64, b: f64| {
        (bits(a) != bits(b)).then(|| format!("{name} = {b:e} where the recording has {a:e}"))
    };
    if let Some(d) = field("time", recorded.header.time, replayed.header.time)
        .or_else(|| field("next_time", recorded.next_time, replayed.next_time))
        .or_else(|| field("dt", recorded.dt, replayed.dt))
    {
        return Some(d);
    }
    if recorded.forces.len() != replayed.forces.len() {
        return Some(format!(
            "{} bodies' forces where the recording has {}",
            replayed.forces.len(),
            recorded.forces.len()
        ));
    }
    for (a, b) in recorded.forces.iter().zip(&replayed.forces) {
        if a.body != b.body {
            return Some(format!(
                "forces of body {:?} where the recording has {:?}",
                b.body, a.body
            ));
        }
        let force = |name: &str, x: f64, y: f64| field(&format!("{} {name}", b.body), x, y);
        if let Some(d) = force("fx", a.fx, b.fx)
            .or_else(|| force("fy", a.fy, b.fy))
            .or_else(|| force("torque", a.torque, b.torque))
            .or_else(|| force("power", a.power, b.power))
            .or_else(|| force("fx_pressure", a.fx_pressure, b.fx_pressure))
            .or_else(|| force("fy_pressure", a.fy_pressure, b.fy_pressure))
            .or_else(|| force("fx_viscous", a.fx_viscous, b.fx_viscous))
            .or_else(|| force("fy_viscous", a.fy_viscous, b.fy_viscous))
        {
            return Some(d);
        }
    }
    None
}

/// The run info a log recorded, if it has one.
pub fn recorded_run_info(log: &RecordedLog) -> Result<Option<RunInfo>, String> {
    let run = log.run_id()?;
    log.messages
        .iter()
        .find(|m| keys::Topic::parse(&run, &m.topic) == Some(keys::Topic::RunInfo))
        .map(|m| {
            wire::decode(&m.data).map_err(|e| format!("{}: the run info: {e}", log.path.display()))
        })
        .transpose()
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::wire::BodyForce;

    fn request(step: u64, t: f64, dt: f64, fx: f64) -> StepRequest {
        StepRequest {
            header: Header::new(&RunId::new("r").unwrap(), step, t),
            dt,
            next_time: t + dt,
            forces: vec![BodyForce {
                body: "fish".into(),
                fx,
                ..BodyForce::default()
            }],
        }
    }

    #[test]
    fn a_request_that_differs_by_one_bit_is_named() {
        let a = request(3, 0.5, 0.01, 1.0);
        assert_eq!(difference(&a, &a.clone()), None);
        let mut b = a.clone();
        b.header.run_id = "other".into();
        assert_eq!(difference(&a, &b), None, "run ids do not count");
        let b = request(3, 0.5, 0.01, f64::from_bits(1.0f64.to_bits() + 1));
        let d = difference(&a, &b).unwrap();
        assert!(d.starts_with("fish fx = "), "{d}");
        let b = request(3, 0.5, 0.02, 1.0);
        assert!(difference(&a, &b).unwrap().starts_with("next_time"));
    }
}
