//! The force of the fluid on each body over the run: `forces.csv` (every
//! step: fx, fy, torque, power, and the pressure and viscous parts of fx and
//! fy), `forces.png` with its `forces_chart.csv`. The drag of translating
//! bodies is [`super::drag`].

use super::observer::{Output, OutputError, RunContext, StepDone};
use super::summary::Summary;
use anyhow::Context;
use pictures::chart::{ChartSpec, Series, SeriesStyle, write_line_chart};
use protocol::config::SceneConfig;
use std::path::{Path, PathBuf};

/// The forces of every step, as CSV rows and as (t, fx), (t, fy) series per body.
pub struct BodyForces {
    scene: String,
    out_dir: PathBuf,
    rows: String,
    /// fx then fy of each body, in body order.
    series: Vec<Vec<(f64, f64)>>,
}

impl BodyForces {
    /// The forces on the bodies of `config`, written into `out_dir`.
    pub fn new(config: &SceneConfig, out_dir: &Path) -> Self {
        Self {
            scene: config.scene.clone(),
            out_dir: out_dir.to_path_buf(),
            rows: String::from(
                "t,body,fx,fy,torque,power,fx_pressure,fy_pressure,fx_viscous,fy_viscous\n",
            ),
            series: vec![Vec::new(); 2 * config.bodies.len()],
        }
    }
}

impl Output for BodyForces {
    fn name(&self) -> &'static str {
        "body forces"
    }

    fn after_step(&mut self, run: &mut RunContext, _step: &StepDone) -> Result<(), OutputError> {
        let sim = &run.sim;
        for (b, f) in sim.body_forces.iter().enumerate() {
            self.rows.push_str(&format!(
                "{:?},{},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?}\n",
                sim.time,
                f.body,
                f.fx,
                f.fy,
                f.torque,
                f.power,
                f.fx_pressure,
                f.fy_pressure,
                f.fx_viscous,
                f.fy_viscous
            ));
            self.series[2 * b].push((sim.time, f.fx));
            self.series[2 * b + 1].push((sim.time, f.fy));
        }
        Ok(())
    }

    fn finish(&mut self, run: &mut RunContext, _summary: &mut Summary) -> Result<(), OutputError> {
        let csv = self.out_dir.join("forces.csv");
        std::fs::write(&csv, &self.rows).with_context(|| format!("writing {}", csv.display()))?;
        run.files.push(csv);
        let recorded = &self.series;
        let series: Vec<Series> = run
            .sim
            .body_forces
            .iter()
            .enumerate()
            .flat_map(|(b, f)| {
                ["fx", "fy"]
                    .into_iter()
                    .enumerate()
                    .map(move |(c, component)| {
                        Series::new(
                            format!("{} {component}", f.body),
                            recorded[2 * b + c].clone(),
                            SeriesStyle::Line,
                        )
                    })
            })
            .collect();
        let png = self.out_dir.join("forces.png");
        let chart_csv = self.out_dir.join("forces_chart.csv");
        let spec = ChartSpec::new(
            format!("{}: force of the fluid on the bodies", self.scene),
            "t",
            "force",
        );
        write_line_chart(&png, &chart_csv, &spec, &series)?;
        run.files.extend([png, chart_csv]);
        Ok(())
    }
}
