//! The force on each oscillating body, x(t) = x0 + d (1 − cos ωt), against
//! the model of an inertial and a damping part, F·ê = −m_a a − c u + F0
//! (ê = d/|d|, u and a the body's velocity and acceleration along ê),
//! fitted by least squares over the whole periods after the first. The
//! fitted added-mass coefficient C_a = m_a / (ρ A) of a cylinder is compared
//! with the potential-flow value of its tank (`data/`, computed by
//! `docs/added_mass_tank.py`) plus Stokes's boundary-layer term; R² says how
//! much of the force the model explains, the residual and the largest
//! step-to-step jump how noisy the rest is. Every step goes to
//! `oscillation.csv` (`t,body,u,a,force,model`), charted in
//! `oscillation_force.png`; the fit to `summary.json` `oscillation`.

use super::observer::{Output, OutputError, RunContext, StepDone};
use super::summary::{OscillationSummary, Summary};
use anyhow::Context;
use pictures::chart::{ChartSpec, Series, SeriesStyle, write_line_chart};
use protocol::bodies::{BodyConfig, Motion, Shape};
use protocol::config::{InitialFlow, SceneConfig};
use protocol::data::{CYLINDER_ADDED_MASS_TANK, DataError, DataSource};
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

/// The potential-flow added-mass coefficient of a cylinder in its tank.
#[derive(Debug, Clone, PartialEq)]
pub struct AddedMassReference {
    /// C_a = m_a / (ρ π R²) for a translation along x.
    pub ca_potential: f64,
    /// The table it comes from.
    pub source: String,
}

/// The table's C_a for `body`, a cylinder of `config`'s tank whose path
/// along x (from its position over `stroke`) passes within one radius of a
/// tabulated centre of the same radius and tank; None for any other body.
/// C_a changes by 3 × 10⁻⁶ over such a distance in these tanks.
pub fn added_mass_reference(
    data: &DataSource,
    config: &SceneConfig,
    body: &BodyConfig,
    stroke: [f64; 2],
) -> Result<Option<AddedMassReference>, DataError> {
    let Shape::Cylinder { radius } = body.shape else {
        return Ok(None);
    };
    if stroke[1] != 0.0
        || config.is_cavity()
        || config.domain.periodic_x
        || config.domain.periodic_y
        || !config.domain.obstacles.is_empty()
        || config.bodies.len() != 1
    {
        return Ok(None);
    }
    let table = data.table(CYLINDER_ADDED_MASS_TANK)?;
    let same = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
    let [x0, y0] = body.position;
    let (lo, hi) = (x0.min(x0 + stroke[0]), x0.max(x0 + stroke[0]));
    for row in table.rows() {
        let [r, lx, ly, cx, cy] = [
            row.number("radius")?,
            row.number("tank_x")?,
            row.number("tank_y")?,
            row.number("centre_x")?,
            row.number("centre_y")?,
        ];
        if same(r, radius)
            && same(lx, config.domain.size[0])
            && same(ly, config.domain.size[1])
            && same(cy, y0)
            && (lo - radius..=hi + radius).contains(&cx)
        {
            return Ok(Some(AddedMassReference {
                ca_potential: row.number("ca_potential")?,
                source: CYLINDER_ADDED_MASS_TANK.to_string(),
            }));
        }
    }
    Ok(None)
}

/// Stokes's (1851) correction to the added mass of a cylinder oscillating at
/// small amplitude with frequency parameter β = D²/(ν T), as Wang (1968)
/// wrote it: C_a = C_a,potential + 4 (πβ)^(−1/2) + (πβ)^(−3/2).
pub fn stokes_correction(beta: f64) -> f64 {
    let pb = PI * beta;
    4.0 / pb.sqrt() + pb.powf(-1.5)
}

/// The potential-flow reference of each oscillating body of `config` and of
/// each translating one at its start (the impulse of a start from rest),
/// None elsewhere, with a note for each oscillating cylinder that has none.
pub fn references(
    config: &SceneConfig,
) -> anyhow::Result<(Vec<Option<AddedMassReference>>, Vec<String>)> {
    let data = DataSource::from_env();
    let mut notes = Vec::new();
    let mut references = Vec::new();
    for body in &config.bodies {
        let reference = match body.motion {
            Motion::Oscillating { displacement, .. } => {
                let stroke = [2.0 * displacement[0], 2.0 * displacement[1]];
                let found = added_mass_reference(&data, config, body, stroke)
                    .context("potential-flow added-mass reference")?;
                if found.is_none() && matches!(body.shape, Shape::Cylinder { .. }) {
                    notes.push(format!(
                        "body {:?}: no potential-flow added mass in {CYLINDER_ADDED_MASS_TANK} for this \
                         tank, radius and position (add a row with docs/added_mass_tank.py): C_a is fitted \
                         but not compared",
                        body.name
                    ));
                }
                found
            }
            Motion::Translating { .. } => added_mass_reference(&data, config, body, [0.0, 0.0])
                .context("potential-flow added-mass reference")?,
            _ => None,
        };
        references.push(reference);
    }
    Ok((references, notes))
}

/// The area A of a body's outline, for C_a = m_a / (ρ A) (None for a slender body).
pub(super) fn area(shape: &Shape) -> Option<f64> {
    match *shape {
        Shape::Cylinder { radius } => Some(PI * radius * radius),
        Shape::Block { size } => Some(size[0] * size[1]),
        Shape::Naca { .. } | Shape::Leech { .. } => None,
    }
}

/// The least-squares fit F = −m_a a − c u + F0 of samples (u, a, F).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Fit {
    added_mass: f64,
    damping: f64,
    offset: f64,
}

impl Fit {
    fn of(samples: &[[f64; 3]]) -> Option<Self> {
        // Normal equations of F = β0 (−a) + β1 (−u) + β2.
        let mut m = [[0.0; 3]; 3];
        let mut rhs = [0.0; 3];
        for &[u, a, f] in samples {
            let basis = [-a, -u, 1.0];
            for i in 0..3 {
                for j in 0..3 {
                    m[i][j] += basis[i] * basis[j];
                }
                rhs[i] += basis[i] * f;
            }
        }
        let [added_mass, damping, offset] = solve3(m, rhs)?;
        Some(Self {
            added_mass,
            damping,
            offset,
        })
    }

    fn at(&self, u: f64, a: f64) -> f64 {
        -self.added_mass * a - self.damping * u + self.offset
    }
}

/// The solution of a 3 × 3 system by Cramer's rule; None when it is singular.
fn solve3(m: [[f64; 3]; 3], rhs: [f64; 3]) -> Option<[f64; 3]> {
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&m);
    let scale: f64 = m.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
    if d.abs() <= 1e-12 * scale.powi(3) {
        return None;
    }
    let mut x = [0.0; 3];
    for (k, xk) in x.iter_mut().enumerate() {
        let mut mk = m;
        for i in 0..3 {
            mk[i][k] = rhs[i];
        }
        *xk = det(&mk) / d;
    }
    Some(x)
}

/// One oscillating body's force history.
struct BodyOscillation {
    index: usize,
    name: String,
    /// |d|, ê and ω.
    amplitude: f64,
    along: [f64; 2],
    omega: f64,
    period: f64,
    area: Option<f64>,
    /// D = 2R of a cylinder (for β and KC).
    diameter: Option<f64>,
    reference: Option<AddedMassReference>,
    /// (t, u, a, F·ê): u and a at the middle of the step that gave F.
    history: Vec<[f64; 4]>,
}

impl BodyOscillation {
    /// Velocity and acceleration along ê at t.
    fn motion(&self, t: f64) -> (f64, f64) {
        let (s, c) = (self.omega * t).sin_cos();
        (
            self.amplitude * self.omega * s,
            self.amplitude * self.omega * self.omega * c,
        )
    }

    /// The samples of the whole periods after the first.
    fn window(&self) -> Vec<[f64; 4]> {
        let end = self.history.last().map_or(0.0, |h| h[0]);
        let periods = (end / self.period + 1e-9).floor();
        let end = periods * self.period;
        self.history
            .iter()
            .copied()
            .filter(|h| h[0] > self.period && h[0] <= end + 1e-12)
            .collect()
    }

    fn fit(&self) -> Option<Fit> {
        let window = self.window();
        let samples: Vec<[f64; 3]> = window.iter().map(|h| [h[1], h[2], h[3]]).collect();
        Fit::of(&samples)
    }

    /// The summary of the run, with `fit` = [`Self::fit`].
    fn summary(&self, fit: Option<Fit>, density: f64, viscosity: f64) -> OscillationSummary {
        let window = self.window();
        let periods = window
            .last()
            .map_or(0.0, |h| (h[0] / self.period).round() - 1.0);
        let beta = self
            .diameter
            .map(|d| d * d / (viscosity * self.period))
            .filter(|b| b.is_finite());
        let fit = fit.filter(|_| periods >= 1.0);
        let stats = fit.map(|fit| {
            let n = window.len() as f64;
            let mean = window.iter().map(|h| h[3]).sum::<f64>() / n;
            let total: f64 = window.iter().map(|h| (h[3] - mean).powi(2)).sum();
            let residual: f64 = window
                .iter()
                .map(|h| (h[3] - fit.at(h[1], h[2])).powi(2))
                .sum();
            let jump = window
                .windows(2)
                .map(|w| (w[1][3] - w[0][3]).abs())
                .fold(0.0, f64::max);
            let model_amplitude = (fit.added_mass * self.amplitude * self.omega.powi(2))
                .hypot(fit.damping * self.amplitude * self.omega);
            (
                1.0 - residual / total,
                (residual / n).sqrt(),
                model_amplitude,
                jump,
            )
        });
        let ca = fit
            .zip(self.area)
            .map(|(f, a)| f.added_mass / (density * a));
        let correction = beta.map(stokes_correction);
        let ca_reference = self
            .reference
            .as_ref()
            .zip(correction)
            .map(|(r, c)| r.ca_potential + c);
        OscillationSummary {
            body: self.name.clone(),
            period: self.period,
            keulegan_carpenter: self
                .diameter
                .map(|d| self.amplitude * self.omega * self.period / d),
            beta,
            periods_fitted: periods.max(0.0) as usize,
            added_mass: fit.map(|f| f.added_mass),
            ca,
            damping: fit.map(|f| f.damping),
            offset: fit.map(|f| f.offset),
            r_squared: stats.map(|s| s.0),
            residual_rms: stats.map(|s| s.1),
            model_amplitude: stats.map(|s| s.2),
            max_step_jump: stats.map(|s| s.3),
            reference: self.reference.as_ref().map(|r| r.source.clone()),
            ca_potential: self.reference.as_ref().map(|r| r.ca_potential),
            ca_stokes_correction: correction,
            ca_relative_error: ca.zip(ca_reference).map(|(c, r)| (c - r) / r),
        }
    }
}

/// The force fit of every oscillating body.
pub struct Oscillation {
    scene: String,
    out_dir: PathBuf,
    density: f64,
    viscosity: f64,
    bodies: Vec<BodyOscillation>,
}

impl Oscillation {
    /// The oscillating bodies of `config` (None when it has none), compared
    /// with `references` (one per body of the scene).
    pub fn new(
        config: &SceneConfig,
        out_dir: &Path,
        references: Vec<Option<AddedMassReference>>,
    ) -> Option<Self> {
        let bodies: Vec<BodyOscillation> = config
            .bodies
            .iter()
            .zip(references)
            .enumerate()
            .filter_map(|(index, (body, reference))| {
                let Motion::Oscillating {
                    displacement,
                    period,
                } = body.motion
                else {
                    return None;
                };
                let amplitude = displacement[0].hypot(displacement[1]);
                (amplitude > 0.0).then(|| BodyOscillation {
                    index,
                    name: body.name.clone(),
                    amplitude,
                    along: [displacement[0] / amplitude, displacement[1] / amplitude],
                    omega: 2.0 * PI / period,
                    period,
                    area: area(&body.shape),
                    diameter: match body.shape {
                        Shape::Cylinder { radius } => Some(2.0 * radius),
                        _ => None,
                    },
                    reference: reference.filter(|_| config.initial.flow == InitialFlow::Rest),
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

impl Output for Oscillation {
    fn name(&self) -> &'static str {
        "oscillation"
    }

    fn after_step(&mut self, run: &mut RunContext, step: &StepDone) -> Result<(), OutputError> {
        let sim = &run.sim;
        let middle = sim.time - 0.5 * step.report.dt;
        for body in &mut self.bodies {
            let f = &sim.body_forces[body.index];
            let (u, a) = body.motion(middle);
            let force = f.fx * body.along[0] + f.fy * body.along[1];
            body.history.push([sim.time, u, a, force]);
        }
        Ok(())
    }

    fn finish(&mut self, run: &mut RunContext, summary: &mut Summary) -> Result<(), OutputError> {
        let mut rows = String::from("t,body,u,a,force,model\n");
        let mut series = Vec::new();
        for body in &self.bodies {
            let fit = body.fit();
            let model = |h: &[f64; 4]| fit.map_or(f64::NAN, |f| f.at(h[1], h[2]));
            for h in &body.history {
                rows.push_str(&format!(
                    "{:?},{},{:?},{:?},{:?},{:?}\n",
                    h[0],
                    body.name,
                    h[1],
                    h[2],
                    h[3],
                    model(h)
                ));
            }
            series.push(Series::new(
                format!("{} F·ê", body.name),
                body.history.iter().map(|h| (h[0], h[3])).collect(),
                SeriesStyle::Line,
            ));
            if fit.is_some() {
                series.push(Series::new(
                    format!("{} fit −m_a a − c u + F0", body.name),
                    body.history.iter().map(|h| (h[0], model(h))).collect(),
                    SeriesStyle::Line,
                ));
            }
            summary
                .oscillation
                .push(body.summary(fit, self.density, self.viscosity));
        }
        let csv = self.out_dir.join("oscillation.csv");
        std::fs::write(&csv, rows).with_context(|| format!("writing {}", csv.display()))?;
        run.files.push(csv);
        let png = self.out_dir.join("oscillation_force.png");
        let chart_csv = self.out_dir.join("oscillation_force_chart.csv");
        let spec = ChartSpec::new(
            format!("{}: force along the oscillation and its fit", self.scene),
            "t",
            "F·ê",
        );
        write_line_chart(&png, &chart_csv, &spec, &series)?;
        run.files.extend([png, chart_csv]);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fit_recovers_added_mass_damping_and_offset_of_a_synthetic_force() {
        let omega = 1.0;
        let samples: Vec<[f64; 3]> = (0..400)
            .map(|k| {
                let t = 0.05 * k as f64;
                let (u, a) = (0.25 * omega * t.sin(), 0.25 * omega * omega * t.cos());
                // A small disturbance orthogonal to neither basis function.
                let noise = 1e-3 * (7.3 * t).sin();
                [u, a, -3.48 * a - 0.2 * u + 0.05 + noise]
            })
            .collect();
        let fit = Fit::of(&samples).unwrap();
        assert!((fit.added_mass - 3.48).abs() < 0.01, "{fit:?}");
        assert!((fit.damping - 0.2).abs() < 0.01, "{fit:?}");
        assert!((fit.offset - 0.05).abs() < 1e-3, "{fit:?}");
    }

    #[test]
    fn a_force_with_no_motion_in_it_has_no_fit() {
        let samples = vec![[0.0, 0.0, 1.0]; 10];
        assert_eq!(Fit::of(&samples), None);
    }

    #[test]
    fn stokes_correction_is_wangs_series() {
        // β = 5093: 4 (πβ)^−½ = 0.0316.
        let c = stokes_correction(5093.0);
        assert!((c - 0.03163).abs() < 1e-4, "{c}");
    }

    #[test]
    fn the_tank_table_has_the_oscillating_cylinders_tank() {
        let config = SceneConfig::load_scene("cylinder_oscillating", &[]).unwrap();
        let body = &config.bodies[0];
        let found = added_mass_reference(&DataSource::BuiltIn, &config, body, [0.5, 0.0])
            .unwrap()
            .unwrap();
        assert!((found.ca_potential - 1.108391).abs() < 1e-6);
        let mut moved = body.clone();
        moved.position[1] += 0.5;
        assert_eq!(
            added_mass_reference(&DataSource::BuiltIn, &config, &moved, [0.5, 0.0]).unwrap(),
            None
        );
    }
}
