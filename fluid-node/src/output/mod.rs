//! The outputs of a run, as observers of its loop: each a small type that
//! watches the run step by step, may ask the loop to stop exactly at a time
//! it needs, and writes what it has at the end. The loop (`run::run_scene`)
//! steps the solver and hands each step to the link and to every output of
//! [`for_scene`]; adding an output is adding a type to that list.
//!
//! Once the run has started, an output that fails costs nothing but itself:
//! its failure is named in `summary.json`'s `notes`, the other outputs and the
//! summary are still written (and what it can still write, it writes), the
//! steps are those of a run where it succeeded, and the run exits 1. Only
//! the log is different:
//! a particle frame that cannot be sent is a failure of the link, which ends
//! the run as every other link failure does.
//!
//! [`observer`] says what an output is and sees, [`summary`] what
//! `summary.json` holds (each output fills its part). Besides the observers,
//! what they write that is not a picture (pictures come from the `pictures`
//! crate): centreline profiles and the Ghia et al. comparison, the stream
//! function and vortex centres, what the swimmers did, ParaView time
//! series (VTU + PVD).

pub mod cavity;
pub mod centerlines;
pub mod drag;
pub mod forces;
pub mod ghia;
pub mod history;
pub mod observer;
pub mod oscillation;
pub mod particle_frames;
pub mod snapshots;
pub mod stream;
pub mod summary;
pub mod swimming;
pub mod time_steps;
pub mod vtk;

pub use observer::{Output, OutputError, Outputs, RunContext, StepDone};

use ghia::GhiaReference;
use protocol::config::SceneConfig;
use std::path::Path;

/// The references a run compares with, loaded before its first step.
#[derive(Debug, Clone, Default)]
pub struct References {
    /// Ghia et al.'s tables for a single-lid cavity.
    pub ghia: Option<GhiaReference>,
    /// A drag history for each body of the scene (Koumoutsakos & Leonard
    /// for an impulsively started cylinder), None where there is none.
    pub drag: Vec<Option<drag::DragReference>>,
    /// The potential-flow added mass of each oscillating cylinder, and of
    /// each translating one at its start, None where there is none.
    pub added_mass: Vec<Option<oscillation::AddedMassReference>>,
}

/// The outputs of a run of `config` into `out_dir`, in the order of their
/// files in `summary.json`, comparing with `references`.
pub fn for_scene(config: &SceneConfig, out_dir: &Path, references: References) -> Outputs {
    let mut list: Vec<Box<dyn Output>> = vec![
        Box::new(time_steps::TimeSteps::default()),
        Box::new(history::KineticEnergy::new(config, out_dir)),
    ];
    if !config.bodies.is_empty() {
        list.push(Box::new(forces::BodyForces::new(config, out_dir)));
        if let Some(drag) = drag::Drag::new(
            config,
            out_dir,
            references.drag,
            references.added_mass.clone(),
        ) {
            list.push(Box::new(drag));
        }
        if let Some(fit) = oscillation::Oscillation::new(config, out_dir, references.added_mass) {
            list.push(Box::new(fit));
        }
        list.push(Box::new(swimming::Swimming::new(config, out_dir)));
    }
    list.push(Box::new(snapshots::Snapshots::new(config, out_dir)));
    if config.is_cavity() {
        list.push(Box::new(cavity::Cavity::new(out_dir, references.ghia)));
    }
    if config.output.vtk_interval > 0.0 {
        list.push(Box::new(vtk::VtkFrames::new(config, out_dir)));
    }
    // Last: its final frame follows every other output, just before the final status.
    list.push(Box::new(particle_frames::ParticleFrames::new(config)));
    Outputs::new(list)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use pictures::ParticleView;
    use pictures::fields;
    use pictures::testing::{TempDir, png_size};

    /// A lid-driven-cavity-like field on an n × n lattice in the unit square with 3 wall layers:
    /// ψ = −sin²(πx) sin²(πy)/π (one clockwise vortex), plus pressure and vorticity spikes at
    /// the two lid corners as a real cavity has.
    pub(crate) struct SyntheticCavity {
        pub(crate) spacing: f64,
        pub(crate) fluid: Vec<[f64; 2]>,
        pub(crate) velocity: Vec<[f64; 2]>,
        pub(crate) pressure: Vec<f64>,
        pub(crate) vorticity: Vec<f64>,
        pub(crate) walls: Vec<[f64; 2]>,
    }

    impl SyntheticCavity {
        pub(crate) fn new(n: usize) -> Self {
            use std::f64::consts::PI;
            let dx = 1.0 / n as f64;
            let layers = 3;
            let side = n + 2 * layers;
            let lattice = |k: usize| {
                let (i, j) = ((k % side) as f64, (k / side) as f64);
                [
                    (i - layers as f64 + 0.5) * dx,
                    (j - layers as f64 + 0.5) * dx,
                ]
            };
            let inside = |r: &[f64; 2]| (0.0..1.0).contains(&r[0]) && (0.0..1.0).contains(&r[1]);
            let all: Vec<[f64; 2]> = (0..side * side).map(lattice).collect();
            let fluid: Vec<[f64; 2]> = all.iter().copied().filter(inside).collect();
            let walls = all.into_iter().filter(|r| !inside(r)).collect();
            let corner_spike = |r: &[f64; 2], sign: f64| {
                let d0 = r[0].hypot(1.0 - r[1]).max(dx);
                let d1 = (1.0 - r[0]).hypot(1.0 - r[1]).max(dx);
                sign * 0.02 / d0 + 0.02 / d1
            };
            let velocity = fluid
                .iter()
                .map(|&[x, y]| {
                    [
                        -(PI * x).sin().powi(2) * (2.0 * PI * y).sin(),
                        (2.0 * PI * x).sin() * (PI * y).sin().powi(2),
                    ]
                })
                .collect();
            let pressure = fluid
                .iter()
                .map(|r| {
                    0.1 * ((2.0 * PI * r[0]).cos() + (2.0 * PI * r[1]).cos())
                        + corner_spike(r, -1.0)
                })
                .collect();
            let vorticity = fluid
                .iter()
                .map(|&[x, y]| {
                    2.0 * PI
                        * ((2.0 * PI * x).cos() * (PI * y).sin().powi(2)
                            + (PI * x).sin().powi(2) * (2.0 * PI * y).cos())
                        - 5.0 * corner_spike(&[x, y], 1.0)
                })
                .collect();
            Self {
                spacing: dx,
                fluid,
                velocity,
                pressure,
                vorticity,
                walls,
            }
        }

        pub(crate) fn view(&self, time: f64) -> ParticleView<'_> {
            let pad = 3.0 * self.spacing;
            ParticleView {
                time,
                spacing: self.spacing,
                bounds: [[-pad, -pad], [1.0 + pad, 1.0 + pad]],
                fluid_positions: &self.fluid,
                velocity: &self.velocity,
                pressure: &self.pressure,
                vorticity: &self.vorticity,
                boundary_positions: &self.walls,
            }
        }
    }

    /// The example invocation: every output of one cavity snapshot, as a run would write it.
    /// `TISPH_KEEP_TEST_OUTPUT=1` keeps the directory (its path is printed) to look at the figures.
    #[test]
    fn example_cavity_snapshot_writes_every_output() {
        use std::f64::consts::PI;
        let cavity = SyntheticCavity::new(50);
        let view = cavity.view(12.5);
        let dir = TempDir::new("example");
        eprintln!("example outputs in {}", dir.0.display());

        let pngs = fields::write_field_pngs(&dir.0, "cavity", &view).unwrap();
        assert_eq!(pngs.len(), 3);
        for png in &pngs {
            let (width, height) = png_size(png);
            assert_eq!(width, 900);
            assert!((800..1000).contains(&height), "{height}");
        }

        // Centrelines of the analytic field, against Ghia at Re 100.
        let u_at_y = |y: f64| -(PI * 0.5).sin().powi(2) * (2.0 * PI * y).sin();
        let v_at_x = |x: f64| (2.0 * PI * x).sin() * (PI * 0.5).sin().powi(2);
        let samples: Vec<f64> = (0..=64).map(|k| f64::from(k) / 64.0).collect();
        let u_profile: Vec<(f64, f64)> = samples.iter().map(|&y| (y, u_at_y(y))).collect();
        let v_profile: Vec<(f64, f64)> = samples.iter().map(|&x| (x, v_at_x(x))).collect();
        let reference = ghia::GhiaReference::load(&protocol::data::DataSource::BuiltIn, 100.0)
            .unwrap()
            .unwrap();
        let errors = reference.errors(u_at_y, v_at_x, 1.0);
        assert!(
            errors.u_max > 0.1,
            "a synthetic field is not Ghia's flow: {errors:?}"
        );
        centerlines::write_centerlines_csv(&dir.0.join("centerlines.csv"), &u_profile, &v_profile)
            .unwrap();
        let title = format!(
            "Synthetic cavity vs Ghia et al. (1982), Re 100:  u max err {:.3}, v max err {:.3}",
            errors.u_max, errors.v_max
        );
        let (chart_png, chart_csv) = (
            dir.0.join("centerlines.png"),
            dir.0.join("centerlines_chart.csv"),
        );
        centerlines::write_centerline_chart(
            &chart_png,
            &chart_csv,
            &u_profile,
            &v_profile,
            Some(&reference),
            &title,
        )
        .unwrap();
        assert_eq!(png_size(&chart_png).0, 1400);

        // Stream function on a 51 × 51 grid and its vortex centre.
        let n = 51;
        let h = 1.0 / (n - 1) as f64;
        let grid = |k: usize| ((k % n) as f64 * h, (k / n) as f64 * h);
        let u: Vec<f64> = (0..n * n)
            .map(grid)
            .map(|(x, y)| -(PI * x).sin().powi(2) * (2.0 * PI * y).sin())
            .collect();
        let v: Vec<f64> = (0..n * n)
            .map(grid)
            .map(|(x, y)| (2.0 * PI * x).sin() * (PI * y).sin().powi(2))
            .collect();
        let psi = stream::stream_function(&u, &v, n, n, h, h);
        let centres = stream::vortex_centres(&psi, n, n, [0.0, 0.0], h, h, 0.05);
        assert_eq!(centres.len(), 1);
        assert_eq!(centres[0].rotation, stream::Rotation::Clockwise);
        let summary = serde_json::json!({ "ghia_errors": errors, "vortices": centres });
        std::fs::write(dir.0.join("summary.json"), summary.to_string()).unwrap();

        let mut series = vtk::VtkSeries::new(&dir.0, "cavity");
        let vtu = series.write_frame(&view).unwrap();
        assert!(std::fs::metadata(vtu).unwrap().len() > 10_000);
        assert!(series.pvd_path().is_file());
    }
}
