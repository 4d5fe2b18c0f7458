//! `tisph render LOG`: the particle frames of a run log as one PNG each and an
//! animated GIF, on one colour scale for the whole run, with the bodies'
//! outlines at each frame's step. It reads nothing but the log.

use crate::BadInput;
use anyhow::{Context, Result};
use fluid_node::frames::{frame_bounds, frame_vorticity, particle_spacing, vorticity_method};
use pictures::animation::{Canvas, GifWriter};
use pictures::fields::{Arrows, Field, Figure, data_range, draw_figure};
use pictures::{ParticleView, format_number};
use protocol::wire::RunId;
use protocol::wire::{self, BodyStates, KIND_BODY, KIND_FLUID, ParticleFrame};
use recorder::Damage;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// How long the GIF shows each frame: 50 frames (a run's default) play in 5 s.
const GIF_FRAME_DELAY: Duration = Duration::from_millis(100);

/// Options of `tisph render`.
pub(crate) struct RenderArgs {
    pub(crate) log: PathBuf,
    pub(crate) out: Option<PathBuf>,
    pub(crate) field: Field,
}

/// A frame of the log and the outlines of its bodies at its step.
struct LoggedFrame {
    frame: ParticleFrame,
    /// Surface samples of each body, in order around it; empty without body states at the step.
    outlines: Vec<Vec<[f64; 2]>>,
}

/// The frames of a log, as far as it is readable.
struct LogFrames {
    frames: Vec<LoggedFrame>,
    /// Readable messages in the log.
    messages: usize,
    /// Size of the file.
    bytes: u64,
    /// Where it stops being readable.
    damage: Option<Damage>,
    /// Messages that could not be decoded, and why.
    problems: Vec<String>,
}

/// Reads every frame of `log`, each with the body states of its step.
///
/// The body states of step n are recorded before its frame (the fluid node
/// asks for them, then computes the step, then sends the frame), so only the
/// latest message of each body channel is kept, and decoded when a frame of
/// its step comes.
fn read_frames(log: &Path) -> Result<LogFrames, recorder::RecoverError> {
    let recorded = recorder::read_log(log)?;
    // The run id only fills the frames' headers; a log without one still draws.
    let run = recorded
        .run_id()
        .unwrap_or_else(|_| RunId::new("unknown").expect("a valid run id"));
    let mut latest_states: BTreeMap<&str, &recorder::LogMessage> = BTreeMap::new();
    let mut frames = Vec::new();
    let mut problems = Vec::new();
    for m in &recorded.messages {
        if m.is_body_states() {
            latest_states.insert(&m.topic, m);
            continue;
        }
        let Some(frame) = m.particle_frame(&run) else {
            continue;
        };
        let frame = match frame {
            Ok(frame) => frame,
            Err(e) => {
                problems.push(format!("the frame of step {}: {e}", m.sequence));
                continue;
            }
        };
        let mut outlines = Vec::new();
        for (topic, states) in &latest_states {
            if states.sequence != m.sequence {
                continue;
            }
            match wire::decode::<BodyStates>(&states.data) {
                Ok(states) => outlines.extend(
                    states
                        .bodies
                        .into_iter()
                        .map(|b| b.surface_positions)
                        .filter(|outline| outline.len() >= 2),
                ),
                Err(e) => problems.push(format!(
                    "the body states of step {} on {topic}: {e}",
                    states.sequence
                )),
            }
        }
        frames.push(LoggedFrame { frame, outlines });
    }
    Ok(LogFrames {
        frames,
        messages: recorded.messages.len(),
        bytes: recorded.bytes,
        damage: recorded.damage,
        problems,
    })
}

/// A frame's particles by kind, and the field drawn.
struct Snapshot {
    time: f64,
    step: u64,
    fluid: Vec<[f64; 2]>,
    velocity: Vec<[f64; 2]>,
    pressure: Vec<f64>,
    /// ω at the fluid particles; zeros unless the field drawn is the vorticity.
    vorticity: Vec<f64>,
    walls: Vec<[f64; 2]>,
    bodies: Vec<[f64; 2]>,
    outlines: Vec<Vec<[f64; 2]>>,
    /// The field drawn, at the fluid particles.
    values: Vec<f64>,
}

impl Snapshot {
    fn new(logged: LoggedFrame, field: Field, dx: f64, bounds: [[f64; 2]; 2]) -> Self {
        let frame = &logged.frame;
        let omega = (field == Field::Vorticity).then(|| frame_vorticity(frame, dx));
        let mut s = Snapshot {
            time: frame.header.time,
            step: frame.header.step,
            fluid: Vec::new(),
            velocity: Vec::new(),
            pressure: Vec::new(),
            vorticity: Vec::new(),
            walls: Vec::new(),
            bodies: Vec::new(),
            outlines: logged.outlines,
            values: Vec::new(),
        };
        for i in 0..frame.positions.len() {
            match frame.kind[i] {
                KIND_FLUID => {
                    s.fluid.push(frame.positions[i]);
                    s.velocity.push(frame.velocities[i]);
                    s.pressure.push(frame.pressure[i]);
                    s.vorticity.push(omega.as_ref().map_or(0.0, |w| w[i]));
                }
                KIND_BODY => s.bodies.push(frame.positions[i]),
                _ => s.walls.push(frame.positions[i]),
            }
        }
        s.values = field.values(&s.view(dx, bounds)).into_owned();
        s
    }

    fn view(&self, dx: f64, bounds: [[f64; 2]; 2]) -> ParticleView<'_> {
        ParticleView {
            time: self.time,
            spacing: dx,
            bounds,
            fluid_positions: &self.fluid,
            velocity: &self.velocity,
            pressure: &self.pressure,
            vorticity: &self.vorticity,
            boundary_positions: &self.walls,
        }
    }
}

/// The default output directory: `render/` beside the log.
fn default_out(log: &Path) -> PathBuf {
    log.parent().unwrap_or(Path::new("")).join("render")
}

/// File name of frame `k`.
fn frame_png(field: Field, k: usize) -> String {
    format!("{}_{k:04}.png", field.name())
}

/// Removes the frames of an earlier render of `field` in `dir` (`{field}_NNNN.png`); returns how many.
fn remove_old_frames(dir: &Path, field: Field) -> Result<usize> {
    let prefix = format!("{}_", field.name());
    let mut removed = 0;
    for entry in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let path = entry?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let is_frame = name
            .strip_prefix(&prefix)
            .and_then(|rest| rest.strip_suffix(".png"))
            .is_some_and(|digits| digits.len() >= 4 && digits.bytes().all(|b| b.is_ascii_digit()));
        if is_frame {
            std::fs::remove_file(&path).with_context(|| format!("removing {}", path.display()))?;
            removed += 1;
        }
    }
    Ok(removed)
}

/// Where a damaged log stops being readable, and what to do about it.
fn damage_note(log: &Path, bytes: u64, damage: &Damage) -> String {
    format!(
        "{} stops being readable at byte {} of {} ({}); `tisph recover {}` rewrites its \
         readable part into a complete file",
        log.display(),
        damage.offset,
        bytes,
        damage.reason,
        log.display()
    )
}

pub(crate) fn render(args: RenderArgs) -> Result<ExitCode> {
    let started = Instant::now();
    let field = args.field;
    let log = &args.log;
    let LogFrames {
        frames,
        messages,
        bytes,
        damage,
        problems,
    } = read_frames(log).map_err(|e| BadInput(e.to_string()))?;
    for problem in &problems {
        eprintln!("warning: {}: skipped {problem}", log.display());
    }
    let Some(first) = frames.first() else {
        if let Some(damage) = &damage {
            return Err(BadInput(format!(
                "no particle frame is readable before the damage: {}",
                damage_note(log, bytes, damage)
            ))
            .into());
        }
        return Err(BadInput(format!(
            "{} holds no particle frames ({} messages): a run records them only with \
             output.frames > 0 (the default is 50); run the scene again with frames, e.g. \
             `tisph run SCENE --set output.frames=50`",
            log.display(),
            messages
        ))
        .into());
    };
    let dx = particle_spacing(&first.frame).with_context(|| {
        format!(
            "the particle spacing of the first frame of {} (step {}): no two particles are near each other",
            log.display(),
            first.frame.header.step
        )
    })?;
    let bounds =
        frame_bounds(&first.frame, dx).context("the first frame has no finite particle")?;

    let count = frames.len();
    let snapshots: Vec<Snapshot> = frames
        .into_iter()
        .map(|f| Snapshot::new(f, field, dx, bounds))
        .collect();
    let prepared = started.elapsed();
    let pooled: Vec<f64> = snapshots
        .iter()
        .flat_map(|s| s.values.iter().copied())
        .collect();
    let scale = field.colour_scale(&pooled);
    let arrows: Vec<Option<Arrows>> = snapshots
        .iter()
        .map(|s| (field == Field::Speed).then(|| Arrows::of(&s.view(dx, bounds))))
        .collect();
    let longest = arrows
        .iter()
        .flatten()
        .map(Arrows::longest)
        .fold(0.0, f64::max);

    let has_bodies = snapshots.iter().any(|s| !s.bodies.is_empty());
    let out = args.out.clone().unwrap_or_else(|| default_out(log));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let removed = remove_old_frames(&out, field)?;
    let log_name = log.file_name().map_or(log.display().to_string(), |n| {
        n.to_string_lossy().into_owned()
    });
    let gif_path = out.join(format!("{}.gif", field.name()));
    let mut gif = None;
    let (mut draw_time, mut png_time, mut gif_time) =
        (Duration::ZERO, Duration::ZERO, Duration::ZERO);
    for (k, (snapshot, arrows)) in snapshots.iter().zip(arrows).enumerate() {
        let view = snapshot.view(dx, bounds);
        let mut notes = vec![
            format!(
                "Frame {} of {count} (step {}) of {log_name}; this frame's data range {}.",
                k + 1,
                snapshot.step,
                data_range(&snapshot.values)
            ),
            format!(
                "Colours fixed over all {count} frames: {}, {}.",
                field.scale_rule(),
                scale.range()
            ),
        ];
        if field == Field::Vorticity {
            notes.push(format!("ω from {}.", vorticity_method()));
        }
        // The same lines in every frame: the GIF's frames are all of one size.
        if has_bodies {
            notes.push(if snapshot.outlines.is_empty() {
                format!(
                    "No body states recorded at step {}: body particles without outlines.",
                    snapshot.step
                )
            } else {
                format!(
                    "Outlines: the surface samples of the body states of step {}.",
                    snapshot.step
                )
            });
        }
        let figure = Figure {
            field,
            values: &snapshot.values,
            scale,
            arrows: arrows.map(|a| a.with_reference(longest)),
            body_positions: &snapshot.bodies,
            outlines: &snapshot.outlines,
            notes,
        };
        let clock = Instant::now();
        let mut canvas = Canvas::new(figure.size(&view));
        canvas.draw(|root| draw_figure(root, &view, &figure))?;
        draw_time += clock.elapsed();
        let clock = Instant::now();
        canvas.write_png(&out.join(frame_png(field, k)))?;
        png_time += clock.elapsed();
        let clock = Instant::now();
        let writer = match &mut gif {
            Some(writer) => writer,
            None => gif.insert(GifWriter::create(
                &gif_path,
                canvas.size(),
                GIF_FRAME_DELAY,
            )?),
        };
        writer.add(&canvas)?;
        gif_time += clock.elapsed();
    }
    let gif_bytes = gif.expect("at least one frame").finish()?;

    let per_frame = |d: Duration| 1e3 * d.as_secs_f64() / count as f64;
    println!(
        "{}: {count} frames from t = {} to {} (steps {} to {}), dx = {}; {} coloured {}, fixed over the run ({})",
        log.display(),
        format_number(snapshots[0].time),
        format_number(snapshots[count - 1].time),
        snapshots[0].step,
        snapshots[count - 1].step,
        format_number(dx),
        field,
        scale.range(),
        field.scale_rule()
    );
    println!(
        "wrote {} … {} and {} ({:.2} MB, {} ms a frame) to {}{}",
        frame_png(field, 0),
        frame_png(field, count - 1),
        gif_path
            .file_name()
            .map_or(String::new(), |n| n.to_string_lossy().into_owned()),
        gif_bytes as f64 / 1e6,
        GIF_FRAME_DELAY.as_millis(),
        out.display(),
        if removed > 0 {
            format!(" (removed {removed} frames of an earlier render)")
        } else {
            String::new()
        }
    );
    println!(
        "{:.2} s: reading and fields {:.0} ms, drawing {:.0} ms, PNG {:.0} ms, GIF {:.0} ms per frame",
        started.elapsed().as_secs_f64(),
        per_frame(prepared),
        per_frame(draw_time),
        per_frame(png_time),
        per_frame(gif_time)
    );
    if let Some(damage) = &damage {
        eprintln!(
            "warning: rendered the {count} frames before the damage, up to t = {}: {}",
            format_number(snapshots[count - 1].time),
            damage_note(log, bytes, damage)
        );
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("tisph-render-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn render_error(log: &Path) -> String {
        render(RenderArgs {
            log: log.to_path_buf(),
            out: Some(log.with_extension("render")),
            field: Field::Speed,
        })
        .unwrap_err()
        .to_string()
    }

    #[test]
    fn a_file_that_is_no_log_or_a_log_without_frames_is_an_error_that_says_why() {
        let dir = temp_dir("errors");
        let text = dir.join("notes.mcap");
        std::fs::write(&text, "not a log").unwrap();
        let e = render_error(&text);
        assert!(e.contains("not an MCAP file"), "{e}");

        // A complete log of a run without frames.
        let empty = dir.join("no-frames.mcap");
        let run = protocol::wire::RunId::new("r").unwrap();
        let mut recorder =
            recorder::McapRecorder::create(&empty, &run, &recorder::RecorderOptions::default())
                .unwrap();
        recorder
            .record_liveliness(&protocol::wire::NodeName::new("fluid").unwrap(), true, 1)
            .unwrap();
        recorder.finish().unwrap();
        let e = render_error(&empty);
        assert!(
            e.contains("holds no particle frames (1 messages)") && e.contains("output.frames"),
            "{e}"
        );

        // The same log cut after its header: nothing readable, and where it stopped.
        let bytes = std::fs::read(&empty).unwrap();
        let cut = dir.join("cut.mcap");
        std::fs::write(&cut, &bytes[..12]).unwrap();
        let e = render_error(&cut);
        assert!(
            e.contains("no particle frame is readable") && e.contains("tisph recover"),
            "{e}"
        );
        assert!(
            !dir.join("cut.render").exists(),
            "nothing is written for an error"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn each_frame_gets_the_outlines_of_the_body_states_of_its_step() {
        use protocol::wire::{BodyStateMsg, Header, NodeName, RunId};
        let dir = temp_dir("outlines");
        let path = dir.join("run.mcap");
        let run = RunId::new("r").unwrap();
        let mut log =
            recorder::McapRecorder::create(&path, &run, &recorder::RecorderOptions::default())
                .unwrap();
        let node = NodeName::new("bodies").unwrap();
        // The body is a triangle shifted by the step.
        let states = |step: u64| BodyStates {
            header: Header::new(&run, step, step as f64),
            bodies: vec![BodyStateMsg {
                name: "fish".into(),
                positions: vec![[0.5, 0.5]],
                velocities: vec![[0.0, 0.0]],
                normals: vec![[0.0, 0.0]],
                surface_positions: vec![[0.0, step as f64], [1.0, 0.0], [0.0, 1.0]],
                surface_normals: vec![[0.0, 0.0]; 3],
                surface_weights: vec![1.0; 3],
                surface_velocities: vec![[0.0, 0.0]; 3],
                volumes: vec![1.0],
                rigid: None,
            }],
        };
        let frame = |step: u64| ParticleFrame {
            header: Header::new(&run, step, step as f64),
            positions: vec![[0.5, 0.5], [0.0, 0.0]],
            velocities: vec![[0.0, 0.0]; 2],
            pressure: vec![0.0; 2],
            kind: vec![KIND_BODY, KIND_FLUID],
        };
        // As a run records them: the states of a step, then its frame; the
        // last frame's step has no states.
        for step in 0..3 {
            log.record_body_states(&node, &states(step), 1).unwrap();
            if step != 1 {
                log.record_frame(&frame(step), 1).unwrap();
            }
        }
        log.record_frame(&frame(3), 1).unwrap();
        log.finish().unwrap();
        let read = read_frames(&path).unwrap();
        assert!(read.problems.is_empty(), "{:?}", read.problems);
        let outlines: Vec<(u64, Vec<Vec<[f64; 2]>>)> = read
            .frames
            .into_iter()
            .map(|f| (f.frame.header.step, f.outlines))
            .collect();
        assert_eq!(
            outlines,
            [
                (0, vec![states(0).bodies[0].surface_positions.clone()]),
                (2, vec![states(2).bodies[0].surface_positions.clone()]),
                (3, vec![]),
            ]
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn old_frames_of_the_field_are_removed_and_nothing_else() {
        let dir = temp_dir("old");
        for name in [
            "speed_0000.png",
            "speed_0012.png",
            "speed.gif",
            "pressure_0000.png",
            "speed_x.png",
        ] {
            std::fs::write(dir.join(name), "").unwrap();
        }
        assert_eq!(remove_old_frames(&dir, Field::Speed).unwrap(), 2);
        let mut left: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        left.sort();
        assert_eq!(left, ["pressure_0000.png", "speed.gif", "speed_x.png"]);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn default_output_is_beside_the_log() {
        assert_eq!(
            default_out(Path::new("out/a/run.mcap")),
            Path::new("out/a/render")
        );
        assert_eq!(default_out(Path::new("run.mcap")), Path::new("render"));
    }
}
