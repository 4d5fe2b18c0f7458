//! The drag of each translating body: C_D(t) = −F·û / (½ ρ U² D), û the
//! direction of motion, D the frontal width (2R for a cylinder), with its
//! pressure and viscous parts, every step in `drag.csv`
//! (`t,body,t_r,cd,cd_pressure,cd_viscous`, t_r = U t / R, R = D/2) and
//! charted against t_r in `drag_coefficient.png`. A cylinder started
//! impulsively in fluid at rest at a Reynolds number U D/ν that Koumoutsakos
//! & Leonard (1995) computed is compared with their curve: the mean relative
//! error over t_r ∈ [1, 5] goes to `summary.json` `drag`.

use super::observer::{Output, OutputError, RunContext, StepDone};
use super::oscillation::{AddedMassReference, area};
use super::summary::{DragSummary, Summary};
use anyhow::Context;
use pictures::chart::{ChartSpec, Series, SeriesStyle, write_line_chart};
use protocol::bodies::{BodyConfig, Motion, Shape};
use protocol::config::{InitialFlow, SceneConfig};
use protocol::data::{DataError, DataSource, KOUMOUTSAKOS_LEONARD};
use std::path::{Path, PathBuf};

/// The window of t_r = U t / R over which a drag history is compared.
pub const COMPARED_T_R: [f64; 2] = [1.0, 5.0];

/// A published drag history C_D(t_r).
#[derive(Debug, Clone, PartialEq)]
pub struct DragReference {
    /// Where it comes from (the table's name in `data/`).
    pub source: String,
    /// (t_r, C_D), t_r increasing.
    pub points: Vec<(f64, f64)>,
}

impl DragReference {
    /// Koumoutsakos & Leonard's curve for an impulsively started cylinder at
    /// Re = U D/ν, if `data` has one for this Re (within 1 %).
    pub fn koumoutsakos_leonard(
        data: &DataSource,
        reynolds: f64,
    ) -> Result<Option<Self>, DataError> {
        let Some((_, file)) = KOUMOUTSAKOS_LEONARD
            .iter()
            .find(|(re, _)| (re - reynolds).abs() <= 0.01 * re)
        else {
            return Ok(None);
        };
        let table = data.table(file)?;
        let points = table
            .rows()
            .map(|row| Ok((row.number("t_R")?, row.number("Cd")?)))
            .collect::<Result<Vec<_>, DataError>>()?;
        if points.windows(2).any(|w| w[1].0 <= w[0].0) {
            return Err(table.error("t_R is not increasing".to_string()));
        }
        Ok(Some(Self {
            source: file.to_string(),
            points,
        }))
    }

    /// C_D at `t_r` by linear interpolation; None outside the curve.
    pub fn at(&self, t_r: f64) -> Option<f64> {
        let k = self
            .points
            .windows(2)
            .position(|w| w[0].0 <= t_r && t_r <= w[1].0)?;
        let ((t0, c0), (t1, c1)) = (self.points[k], self.points[k + 1]);
        Some(c0 + (c1 - c0) * (t_r - t0) / (t1 - t0))
    }
}

/// The reference drag curve of each body of `config` (None where there is
/// none), and a note for each translating cylinder that has no curve.
pub fn references(
    config: &SceneConfig,
) -> anyhow::Result<(Vec<Option<DragReference>>, Vec<String>)> {
    let data = DataSource::from_env();
    let mut notes = Vec::new();
    let mut references = Vec::new();
    for body in &config.bodies {
        let reference = match (impulsive_cylinder(config, body), drag_scales(body)) {
            (true, Some((u, d, _))) => {
                let re = u * d / config.fluid.viscosity();
                let found = DragReference::koumoutsakos_leonard(&data, re)
                    .context("Koumoutsakos & Leonard (1995) reference")?;
                if found.is_none() {
                    let known: Vec<String> = KOUMOUTSAKOS_LEONARD
                        .iter()
                        .map(|(re, _)| re.to_string())
                        .collect();
                    notes.push(format!(
                        "body {:?}: no Koumoutsakos & Leonard (1995) drag curve for Re = U D/ν = {re} \
                         (data/ has Re {}): no drag comparison",
                        body.name,
                        known.join(", ")
                    ));
                }
                found
            }
            _ => None,
        };
        references.push(reference);
    }
    Ok((references, notes))
}

/// A cylinder translating from t = 0 through fluid at rest: K&L's case.
fn impulsive_cylinder(config: &SceneConfig, body: &BodyConfig) -> bool {
    matches!(body.shape, Shape::Cylinder { .. })
        && matches!(body.motion, Motion::Translating { .. })
        && config.initial.flow == InitialFlow::Rest
        && !config.is_cavity()
}

/// Speed U, frontal width D and direction of motion û of a translating body
/// (None for other motions).
pub fn drag_scales(body: &BodyConfig) -> Option<(f64, f64, [f64; 2])> {
    let Motion::Translating { velocity } = body.motion else {
        return None;
    };
    let u = velocity[0].hypot(velocity[1]);
    if u == 0.0 {
        return None;
    }
    let along = [velocity[0] / u, velocity[1] / u];
    let d = match body.shape {
        Shape::Cylinder { radius } => 2.0 * radius,
        // Width across the motion of an axis-aligned rectangle.
        Shape::Block { size } => size[1] * along[0].abs() + size[0] * along[1].abs(),
        Shape::Naca {
            thickness, length, ..
        } => thickness * length,
        Shape::Leech { thickness, .. } => thickness,
    };
    Some((u, d, along))
}

/// One translating body's drag history.
struct BodyDrag {
    /// Index of the body in the scene.
    index: usize,
    name: String,
    u: f64,
    d: f64,
    along: [f64; 2],
    /// The tank's width across the motion.
    across: f64,
    reference: Option<DragReference>,
    /// m_a = C_a ρ A of potential flow at the start, if known.
    added_mass: Option<f64>,
    /// (t, C_D, pressure part, viscous part).
    history: Vec<[f64; 4]>,
}

impl BodyDrag {
    fn t_r(&self, t: f64) -> f64 {
        self.u * t / (0.5 * self.d)
    }

    /// Mean, and RMS about the running mean over one R/U, of C_D for t_r ≥ 1,
    /// relative to that mean; mean over the compared window; the mean
    /// relative error against the reference over the window, if it is covered.
    fn summary(&self, reynolds: f64, density: f64) -> DragSummary {
        let points: Vec<(f64, f64)> = self
            .history
            .iter()
            .map(|h| (self.t_r(h[0]), h[1]))
            .collect();
        let window: Vec<(f64, f64)> = points
            .iter()
            .copied()
            .filter(|(t_r, _)| (COMPARED_T_R[0]..=COMPARED_T_R[1]).contains(t_r))
            .collect();
        let mean = |v: &[(f64, f64)]| v.iter().map(|p| p.1).sum::<f64>() / v.len() as f64;
        let late: Vec<(f64, f64)> = points
            .iter()
            .copied()
            .filter(|(t_r, _)| *t_r >= COMPARED_T_R[0])
            .collect();
        let late_mean = (!late.is_empty()).then(|| mean(&late));
        // The running mean over one time unit R/U: t_r within ± 1/2.
        let scatter = late_mean.map(|m| {
            let deviations: f64 = late
                .iter()
                .map(|&(t_r, cd)| {
                    let near: Vec<(f64, f64)> = late
                        .iter()
                        .copied()
                        .filter(|(s, _)| (s - t_r).abs() <= 0.5)
                        .collect();
                    (cd - mean(&near)).powi(2)
                })
                .sum();
            (deviations / late.len() as f64).sqrt() / m.abs()
        });
        let covered = points
            .last()
            .is_some_and(|(t_r, _)| *t_r >= COMPARED_T_R[1]);
        let error = self.reference.as_ref().filter(|_| covered).map(|r| {
            let errors: Vec<f64> = window
                .iter()
                .filter_map(|&(t_r, cd)| r.at(t_r).map(|c| ((cd - c) / c).abs()))
                .collect();
            errors.iter().sum::<f64>() / errors.len().max(1) as f64
        });
        // The impulse −∫F·û dt of the first steps over the potential-flow
        // m_a U: 1 when the fluid answers the start in those steps.
        let q = 0.5 * density * self.u * self.u * self.d;
        let impulse = |steps: usize| {
            self.added_mass.map(|m_a| {
                let mut previous = 0.0;
                let mut sum = 0.0;
                for h in self.history.iter().take(steps) {
                    sum += h[1] * q * (h[0] - previous);
                    previous = h[0];
                }
                sum / (m_a * self.u)
            })
        };
        DragSummary {
            body: self.name.clone(),
            start_impulse_step_1: impulse(1),
            start_impulse_steps_1_5: impulse(5),
            reynolds,
            frontal_width: self.d,
            blockage: self.d / self.across,
            t_r_end: points.last().map_or(0.0, |p| p.0),
            cd_mean_t_r_1_5: (!window.is_empty()).then(|| mean(&window)),
            cd_mean_t_r_from_1: late_mean,
            scatter_about_running_mean: scatter,
            reference: self.reference.as_ref().map(|r| r.source.clone()),
            mean_relative_error_t_r_1_5: error,
        }
    }
}

/// The drag of every translating body.
pub struct Drag {
    scene: String,
    out_dir: PathBuf,
    density: f64,
    viscosity: f64,
    bodies: Vec<BodyDrag>,
}

impl Drag {
    /// The drag of the translating bodies of `config` (None when it has
    /// none), compared with `references` (one per body of the scene).
    pub fn new(
        config: &SceneConfig,
        out_dir: &Path,
        references: Vec<Option<DragReference>>,
        added_mass: Vec<Option<AddedMassReference>>,
    ) -> Option<Self> {
        let bodies: Vec<BodyDrag> = config
            .bodies
            .iter()
            .zip(references.into_iter().zip(added_mass))
            .enumerate()
            .filter_map(|(index, (body, (reference, added_mass)))| {
                let (u, d, along) = drag_scales(body)?;
                let size = config.domain.size;
                Some(BodyDrag {
                    index,
                    name: body.name.clone(),
                    u,
                    d,
                    along,
                    across: size[1] * along[0].abs() + size[0] * along[1].abs(),
                    added_mass: added_mass
                        .filter(|_| impulsive_cylinder(config, body))
                        .zip(area(&body.shape))
                        .map(|(r, area)| r.ca_potential * config.fluid.density * area),
                    reference,
                    history: Vec::new(),
                })
            })
            .collect();
        (!bodies.is_empty()).then(|| Self {
            scene: config.scene.clone(),
            out_dir: out_dir.to_path_buf(),
            density: config.fluid.density,
            viscosity: config.fluid.viscosity(),
            bodies,
        })
    }
}

impl Output for Drag {
    fn name(&self) -> &'static str {
        "drag"
    }

    fn after_step(&mut self, run: &mut RunContext, _step: &StepDone) -> Result<(), OutputError> {
        let sim = &run.sim;
        for body in &mut self.bodies {
            let f = &sim.body_forces[body.index];
            let q = 0.5 * self.density * body.u * body.u * body.d;
            let drag = |fx: f64, fy: f64| -(fx * body.along[0] + fy * body.along[1]) / q;
            body.history.push([
                sim.time,
                drag(f.fx, f.fy),
                drag(f.fx_pressure, f.fy_pressure),
                drag(f.fx_viscous, f.fy_viscous),
            ]);
        }
        Ok(())
    }

    fn finish(&mut self, run: &mut RunContext, summary: &mut Summary) -> Result<(), OutputError> {
        let mut rows = String::from("t,body,t_r,cd,cd_pressure,cd_viscous\n");
        for body in &self.bodies {
            for [t, cd, pressure, viscous] in &body.history {
                rows.push_str(&format!(
                    "{t:?},{},{:?},{cd:?},{pressure:?},{viscous:?}\n",
                    body.name,
                    body.t_r(*t)
                ));
            }
            summary
                .drag
                .push(body.summary(body.u * body.d / self.viscosity, self.density));
        }
        let csv = self.out_dir.join("drag.csv");
        std::fs::write(&csv, rows).with_context(|| format!("writing {}", csv.display()))?;
        run.files.push(csv);
        let mut series = Vec::new();
        for body in &self.bodies {
            let history = |part: usize| -> Vec<(f64, f64)> {
                body.history
                    .iter()
                    .map(|h| (body.t_r(h[0]), h[part]))
                    .collect()
            };
            series.push(Series::new(
                format!("{} C_D", body.name),
                history(1),
                SeriesStyle::Line,
            ));
            series.push(Series::new(
                format!("{} pressure part", body.name),
                history(2),
                SeriesStyle::Line,
            ));
            series.push(Series::new(
                format!("{} viscous part", body.name),
                history(3),
                SeriesStyle::Line,
            ));
            if let Some(reference) = &body.reference {
                series.push(Series::new(
                    format!("Koumoutsakos & Leonard 1995 ({})", reference.source),
                    reference.points.clone(),
                    SeriesStyle::Line,
                ));
            }
        }
        let png = self.out_dir.join("drag_coefficient.png");
        let chart_csv = self.out_dir.join("drag_coefficient_chart.csv");
        let mut spec = ChartSpec::new(
            format!("{}: drag coefficient C_D = -2 F·û / (ρ U² D)", self.scene),
            "t_r = U t / R",
            "C_D",
        );
        // The start's spike (the added mass times U/Δt) would flatten the
        // rest: the y axis shows t_r ≥ 1/2, the CSV keeps every point.
        let shown = series
            .iter()
            .flat_map(|s| s.points.iter())
            .filter(|(t_r, cd)| *t_r >= 0.5 && cd.is_finite())
            .map(|p| p.1);
        let (lo, hi) = shown.fold((0.0_f64, 0.0_f64), |(lo, hi), v| (lo.min(v), hi.max(v)));
        if hi > lo {
            let pad = 0.05 * (hi - lo);
            spec.y_range = Some((lo - pad, hi + pad));
        }
        write_line_chart(&png, &chart_csv, &spec, &series)?;
        run.files.extend([png, chart_csv]);
        Ok(())
    }
}
