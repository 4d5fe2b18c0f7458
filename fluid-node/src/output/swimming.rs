//! What every undulating body does over a run, from the body states and the
//! forces of each step: for free swimmers the rigid motion, `body_motion.csv`
//! (every step) and `body_motion.png`; for every undulating body the force
//! along and across its swimming direction, the power it spends and its
//! tail's lateral position, every step (`body_motion.csv` for free swimmers,
//! `swimming.csv` for prescribed bodies), per period (`swimming_periods.csv`)
//! and over the whole periods after the first two (`summary.json`
//! `swimming`: mean and RMS thrust, RMS lateral force, mean power, Froude
//! efficiency, Strouhal number, cost of transport).
//!
//! The swimming speed is the period mean Ū(t) = |X(t) − X(t − T)| / T of the
//! centre of mass X, which filters out the oscillation at the undulation's
//! frequency (and twice it). Means over time are those of the piecewise-linear
//! signal through the steps (the trapezoidal rule), so that a window's
//! bounds need not fall on a step.

use super::observer::{Output, OutputError, RunContext, StepDone};
use super::summary::{Summary, SwimmerSummary};
use anyhow::{Context, Result};
use pictures::chart::{ChartSpec, Series, SeriesStyle, write_panel_chart};
use protocol::bodies::{BodyConfig, Motion, Shape};
use protocol::config::SceneConfig;
use protocol::state::BodyState;
use protocol::wire::{BodyForce, RigidMotion};
use sph::particles::Kind;
use sph::simulation::Simulation;
use std::path::{Path, PathBuf};

/// Periods left out at the start of a run (the ramp and the start from rest).
const TRANSIENT_PERIODS: usize = 2;

/// One step of an undulating body: the force of the fluid along its
/// swimming direction ê (head-ward: −x rotated by the heading, the rest
/// chord running head → tail along +x) and across it (n̂ = ẑ × ê rotated by
/// a half turn, +y at rest), the power it spends and where its tail is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SwimSample {
    pub t: f64,
    /// The rigid motion of a free swimmer.
    pub rigid: Option<RigidMotion>,
    /// T = F·ê.
    pub thrust: f64,
    /// T_p = F_p·ê, the pressure part.
    pub thrust_pressure: f64,
    /// F·n̂.
    pub lateral: f64,
    /// The power the body spends on the fluid.
    pub power: f64,
    /// (x_tail − X)·n̂, X the centre of mass of a free swimmer (the origin
    /// for a prescribed body).
    pub tail_lateral: f64,
}

impl SwimSample {
    /// The sample of a body in `state` under `force` at time t, its tail tip at `tail`.
    pub fn of(t: f64, state: &BodyState, force: &BodyForce, tail: [f64; 2]) -> Self {
        let heading = state.rigid.map_or(0.0, |r| r.heading);
        let (s, c) = heading.sin_cos();
        let (ahead, across) = ([-c, -s], [-s, c]);
        let dot = |a: [f64; 2], b: [f64; 2]| a[0] * b[0] + a[1] * b[1];
        let origin = state.rigid.map_or([0.0; 2], |r| r.position);
        let x = tail;
        Self {
            t,
            rigid: state.rigid,
            thrust: dot([force.fx, force.fy], ahead),
            thrust_pressure: dot([force.fx_pressure, force.fy_pressure], ahead),
            lateral: dot([force.fx, force.fy], across),
            power: force.power,
            tail_lateral: dot([x[0] - origin[0], x[1] - origin[1]], across),
        }
    }
}

/// Where a body's tail tip is, from its outline samples: the stations of
/// the outline nearest the tail along the rest chord (a station: the mirror
/// pair of samples at one rest coordinate a, or the samples of an open
/// trailing edge's tail face), their means m_i at a₁ > a₂ > a₃, and the
/// tip extrapolated along the midline to the trailing edge a_TE by the
/// quadratic through the three, Σ m_i Π_{j≠i} (a_TE − a_j)/(a_i − a_j)
/// (a tail face lies at a_TE itself). The outline's samples sit at the
/// middle of cells of rest arc length ≈ dx, so the last pair lies half a
/// cell short of a closed tip: taken as the tip, its excursion is 2.5 % short
/// at dx = 0.05 L on the linear envelope, and a straight line through two
/// stations overshoots by 3 % (it misses the wave's curvature); the
/// quadratic is 0.8 % over there (`fish_single`, measured), its error
/// falling as dx³.
#[derive(Debug, Clone, PartialEq)]
pub struct Tail {
    /// The samples of each station used and its weight.
    stations: Vec<(Vec<usize>, f64)>,
}

impl Tail {
    /// The tail of a body whose trailing edge is at `trailing_edge` along
    /// the rest chord (+x rotated by the heading) in `state`, in which the
    /// chord is straight (the state at t = 0 of a ramped undulation; the
    /// undulation moves the outline across the chord only).
    pub fn of(state: &BodyState, trailing_edge: f64, length: f64) -> Self {
        let heading = state.rigid.map_or(0.0, |r| r.heading);
        let (s, c) = heading.sin_cos();
        let along: Vec<f64> = state
            .surface
            .positions
            .iter()
            .map(|p| p[0] * c + p[1] * s)
            .collect();
        let tolerance = 1e-9 * length.max(1.0);
        let mut stations: Vec<(f64, Vec<usize>)> = Vec::new();
        let mut below = f64::INFINITY;
        while stations.len() < 3 {
            let a = along
                .iter()
                .copied()
                .filter(|a| *a < below - tolerance)
                .fold(f64::NEG_INFINITY, f64::max);
            if a == f64::NEG_INFINITY {
                break;
            }
            let members = (0..along.len())
                .filter(|&k| (along[k] - a).abs() <= tolerance)
                .collect();
            stations.push((a, members));
            below = a;
        }
        if trailing_edge - stations[0].0 <= tolerance {
            stations.truncate(1);
        }
        let weights: Vec<f64> = (0..stations.len())
            .map(|i| {
                (0..stations.len())
                    .filter(|&j| j != i)
                    .map(|j| (trailing_edge - stations[j].0) / (stations[i].0 - stations[j].0))
                    .product()
            })
            .collect();
        Self {
            stations: stations
                .into_iter()
                .zip(weights)
                .map(|((_, members), w)| (members, w))
                .collect(),
        }
    }

    /// The tip in `state`.
    pub fn point(&self, state: &BodyState) -> [f64; 2] {
        let mut tip = [0.0; 2];
        for (members, w) in &self.stations {
            let n = members.len() as f64;
            for &k in members {
                let p = state.surface.positions[k];
                tip[0] += w * p[0] / n;
                tip[1] += w * p[1] / n;
            }
        }
        tip
    }
}

/// The value at t of the piecewise-linear signal through `s` (t ascending),
/// held constant beyond its ends.
fn interpolate(s: &[(f64, f64)], t: f64) -> f64 {
    let k = s.partition_point(|(u, _)| *u < t);
    if k == 0 {
        return s[0].1;
    }
    if k == s.len() {
        return s[k - 1].1;
    }
    let ((t0, a), (t1, b)) = (s[k - 1], s[k]);
    let w = if t1 > t0 { (t - t0) / (t1 - t0) } else { 1.0 };
    a + w * (b - a)
}

/// The points of the piecewise-linear signal through `s` on [a, b]: the
/// interpolated ends and the samples between.
fn clip(s: &[(f64, f64)], a: f64, b: f64) -> Vec<(f64, f64)> {
    let mut points = vec![(a, interpolate(s, a))];
    points.extend(s.iter().copied().filter(|(t, _)| *t > a && *t < b));
    points.push((b, interpolate(s, b)));
    points
}

/// The time mean over [a, b] (a < b) of the piecewise-linear signal through `s`.
fn time_mean(s: &[(f64, f64)], a: f64, b: f64) -> f64 {
    let points = clip(s, a, b);
    let integral: f64 = points
        .windows(2)
        .map(|w| 0.5 * (w[1].0 - w[0].0) * (w[0].1 + w[1].1))
        .sum();
    integral / (b - a)
}

/// max − min over [a, b] of the piecewise-linear signal through `s`.
fn peak_to_peak(s: &[(f64, f64)], a: f64, b: f64) -> f64 {
    let points = clip(s, a, b);
    let (lo, hi) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (_, v)| {
            (lo.min(*v), hi.max(*v))
        });
    hi - lo
}

/// What one whole period [kT, (k+1)T] of an undulating body gave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodStats {
    /// k.
    pub index: usize,
    pub start: f64,
    pub end: f64,
    /// |X(end) − X(start)| / T (free swimmers).
    pub speed: Option<f64>,
    pub thrust_mean: f64,
    /// ⟨T²⟩ over the period.
    pub thrust_mean_square: f64,
    pub thrust_pressure_mean: f64,
    /// ⟨(F·n̂)²⟩ over the period.
    pub lateral_mean_square: f64,
    pub power_mean: f64,
    /// Peak-to-peak of the tail's lateral position.
    pub tail_excursion: f64,
}

/// One undulating body's steps.
struct Track {
    name: String,
    wave_speed: f64,
    period: f64,
    length: f64,
    /// ρ_b/ρ of a free swimmer, 1 for a prescribed body.
    density_ratio: f64,
    /// The trailing edge along the rest chord at t = 0 (leading edge + L).
    trailing_edge: f64,
    /// ρ Σ V_j of its particles (set at the start).
    fluid_mass: f64,
    /// The tail tip (set at the start).
    tail: Option<Tail>,
    rows: Vec<SwimSample>,
}

impl Track {
    fn free(&self) -> bool {
        self.rows.first().is_some_and(|r| r.rigid.is_some())
    }

    fn series(&self, value: impl Fn(&SwimSample) -> f64) -> Vec<(f64, f64)> {
        self.rows.iter().map(|r| (r.t, value(r))).collect()
    }

    /// X of a free swimmer at time t (None for a prescribed body).
    fn position_at(&self, t: f64) -> Option<[f64; 2]> {
        if !self.free() {
            return None;
        }
        let x = self.series(|r| r.rigid.map_or(f64::NAN, |m| m.position[0]));
        let y = self.series(|r| r.rigid.map_or(f64::NAN, |m| m.position[1]));
        Some([interpolate(&x, t), interpolate(&y, t)])
    }

    /// Ū at each recorded time t ≥ T (free swimmers).
    fn period_mean_speeds(&self) -> Vec<(f64, f64)> {
        let Some(t0) = self.rows.first().map(|r| r.t) else {
            return Vec::new();
        };
        if !self.free() {
            return Vec::new();
        }
        let x = self.series(|r| r.rigid.map_or(f64::NAN, |m| m.position[0]));
        let y = self.series(|r| r.rigid.map_or(f64::NAN, |m| m.position[1]));
        self.rows
            .iter()
            .filter(|r| r.t >= t0 + self.period - 1e-12)
            .map(|r| {
                let t = r.t - self.period;
                let p = r.rigid.map_or([f64::NAN; 2], |m| m.position);
                let d = [p[0] - interpolate(&x, t), p[1] - interpolate(&y, t)];
                (r.t, d[0].hypot(d[1]) / self.period)
            })
            .collect()
    }

    /// Every whole period [kT, (k+1)T] within the recorded steps.
    fn periods(&self) -> Vec<PeriodStats> {
        let (Some(first), Some(last)) = (self.rows.first(), self.rows.last()) else {
            return Vec::new();
        };
        let k0 = (first.t / self.period - 1e-9).ceil().max(0.0) as usize;
        let k1 = (last.t / self.period + 1e-9).floor() as usize;
        let thrust = self.series(|r| r.thrust);
        let thrust2 = self.series(|r| r.thrust * r.thrust);
        let pressure = self.series(|r| r.thrust_pressure);
        let lateral2 = self.series(|r| r.lateral * r.lateral);
        let power = self.series(|r| r.power);
        let tail = self.series(|r| r.tail_lateral);
        (k0..k1)
            .map(|k| {
                let (a, b) = (k as f64 * self.period, (k + 1) as f64 * self.period);
                let speed = self
                    .position_at(a)
                    .zip(self.position_at(b))
                    .map(|(xa, xb)| (xb[0] - xa[0]).hypot(xb[1] - xa[1]) / self.period);
                PeriodStats {
                    index: k,
                    start: a,
                    end: b,
                    speed,
                    thrust_mean: time_mean(&thrust, a, b),
                    thrust_mean_square: time_mean(&thrust2, a, b),
                    thrust_pressure_mean: time_mean(&pressure, a, b),
                    lateral_mean_square: time_mean(&lateral2, a, b),
                    power_mean: time_mean(&power, a, b),
                    tail_excursion: peak_to_peak(&tail, a, b),
                }
            })
            .collect()
    }

    fn summary(&self, nu: f64) -> SwimmerSummary {
        let free = self.free();
        let mass = self.density_ratio * self.fluid_mass;
        let speeds = self.period_mean_speeds();
        let mean_speed = speeds.last().map(|&(_, u)| u);
        let t_end = self.rows.last().map_or(0.0, |r| r.t);
        let earlier = speeds
            .iter()
            .rev()
            .find(|(t, _)| *t <= t_end - self.period + 1e-12)
            .map(|&(_, u)| u);
        let first = self.rows.first().and_then(|r| r.rigid);
        let end = self.rows.last().and_then(|r| r.rigid);
        let window: Vec<PeriodStats> = self
            .periods()
            .into_iter()
            .filter(|p| p.index >= TRANSIENT_PERIODS)
            .collect();
        let n = window.len() as f64;
        let mean = |value: fn(&PeriodStats) -> f64| {
            (!window.is_empty()).then(|| window.iter().map(value).sum::<f64>() / n)
        };
        let bounds = window
            .first()
            .zip(window.last())
            .map(|(a, b)| [a.start, b.end]);
        let speed_mean = bounds.and_then(|[a, b]| {
            let (xa, xb) = (self.position_at(a)?, self.position_at(b)?);
            Some((xb[0] - xa[0]).hypot(xb[1] - xa[1]) / (b - a))
        });
        let power_mean = mean(|p| p.power_mean);
        let thrust_mean = mean(|p| p.thrust_mean);
        let thrust_pressure_mean = mean(|p| p.thrust_pressure_mean);
        let tail_excursion = mean(|p| p.tail_excursion);
        // Quantities divided by the swimming speed or the power are left
        // null where those vanish (a body held in place, no power spent).
        let moving = speed_mean.filter(|u| *u > 0.0);
        let spending = power_mean.filter(|p| *p > 0.0);
        SwimmerSummary {
            body: self.name.clone(),
            free,
            wave_speed: self.wave_speed,
            period: self.period,
            mass,
            end,
            distance: first
                .zip(end)
                .map(|(a, b)| (b.position[0] - a.position[0]).hypot(b.position[1] - a.position[1])),
            mean_speed,
            speed_over_wave_speed: mean_speed.map(|u| u / self.wave_speed),
            reynolds: mean_speed.map(|u| u * self.length / nu),
            change_over_last_period: mean_speed
                .zip(earlier)
                .map(|(now, before)| (now - before) / now),
            time_to_95_percent: mean_speed
                .and_then(|u| speeds.iter().find(|(_, s)| *s >= 0.95 * u).map(|&(t, _)| t)),
            max_speed: free.then(|| {
                self.rows
                    .iter()
                    .filter_map(|r| r.rigid)
                    .map(|r| r.velocity[0].hypot(r.velocity[1]))
                    .fold(0.0, f64::max)
            }),
            window: bounds,
            periods: window.len(),
            speed_mean,
            thrust_mean,
            thrust_rms: mean(|p| p.thrust_mean_square).map(f64::sqrt),
            thrust_pressure_mean,
            lateral_rms: mean(|p| p.lateral_mean_square).map(f64::sqrt),
            power_mean,
            tail_excursion,
            froude_efficiency: thrust_pressure_mean
                .zip(moving)
                .zip(spending)
                .map(|((t, u), p)| t * u / p),
            strouhal: tail_excursion
                .zip(moving)
                .map(|(a, u)| a / (self.period * u)),
            cost_of_transport: spending.zip(moving).map(|(p, u)| p / (mass * u)),
            thrust_per_power: if free {
                None
            } else {
                thrust_mean.zip(spending).map(|(t, p)| t / p)
            },
        }
    }
}

/// The undulating bodies' steps over a run.
pub struct SwimmingLog {
    /// One entry per body of the scene; None for a body without undulation.
    tracks: Vec<Option<Track>>,
    nu: f64,
}

impl SwimmingLog {
    /// A log for the undulating bodies of a scene of kinematic viscosity `nu`.
    pub fn new(bodies: &[BodyConfig], nu: f64) -> Self {
        let tracks = bodies
            .iter()
            .map(|b| {
                let Motion::Undulating(u) = b.motion else {
                    return None;
                };
                let length = match b.shape {
                    Shape::Naca { length, .. } | Shape::Leech { length, .. } => length,
                    Shape::Cylinder { .. } | Shape::Block { .. } => return None,
                };
                Some(Track {
                    name: b.name.clone(),
                    wave_speed: u.wavelength / u.period,
                    period: u.period,
                    length,
                    density_ratio: b.swimming.map_or(1.0, |s| s.density_ratio),
                    trailing_edge: b.position[0] + length,
                    fluid_mass: f64::NAN,
                    tail: None,
                    rows: Vec::new(),
                })
            })
            .collect();
        Self { tracks, nu }
    }

    /// Takes each body's tail from its first state and ρ Σ V_j of its particles.
    pub fn begin(&mut self, states: &[BodyState], fluid_masses: &[f64]) {
        for ((track, state), m) in self.tracks.iter_mut().zip(states).zip(fluid_masses) {
            if let Some(track) = track {
                track.tail = Some(Tail::of(state, track.trailing_edge, track.length));
                track.fluid_mass = *m;
            }
        }
    }

    /// Records each body's state and force at time t (bodies in scene order).
    pub fn record(&mut self, t: f64, states: &[BodyState], forces: &[BodyForce]) {
        for ((track, state), force) in self.tracks.iter_mut().zip(states).zip(forces) {
            if let Some(track) = track {
                let tail = track
                    .tail
                    .get_or_insert_with(|| Tail::of(state, track.trailing_edge, track.length));
                let tip = tail.point(state);
                track.rows.push(SwimSample::of(t, state, force, tip));
            }
        }
    }

    fn recorded(&self) -> impl Iterator<Item = &Track> {
        self.tracks.iter().flatten().filter(|t| !t.rows.is_empty())
    }

    /// True when no undulating body was recorded.
    pub fn is_empty(&self) -> bool {
        self.recorded().next().is_none()
    }

    /// What each undulating body did.
    pub fn summary(&self) -> Vec<SwimmerSummary> {
        self.recorded()
            .map(|track| track.summary(self.nu))
            .collect()
    }

    /// Writes `body_motion.csv` (free swimmers: `t,body,x,y,u,v,heading,
    /// angular_velocity,thrust,thrust_pressure,lateral,power,tail_lateral`,
    /// every step), `body_motion.png` and its data `body_motion_chart.csv`;
    /// `swimming.csv` (prescribed bodies: `t,body,thrust,thrust_pressure,
    /// lateral,power,tail_lateral`, every step); `swimming_periods.csv`
    /// (every undulating body, one row per whole period).
    pub fn write(&self, out_dir: &Path, scene: &str) -> Result<Vec<PathBuf>> {
        let mut files = Vec::new();
        let write = |name: &str, text: String, files: &mut Vec<PathBuf>| -> Result<()> {
            let path = out_dir.join(name);
            std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
            files.push(path);
            Ok(())
        };
        let forces = |r: &SwimSample| {
            format!(
                "{:?},{:?},{:?},{:?},{:?}",
                r.thrust, r.thrust_pressure, r.lateral, r.power, r.tail_lateral
            )
        };
        let free: Vec<&Track> = self.recorded().filter(|t| t.free()).collect();
        let prescribed: Vec<&Track> = self.recorded().filter(|t| !t.free()).collect();
        if !free.is_empty() {
            let mut csv = String::from(
                "t,body,x,y,u,v,heading,angular_velocity,thrust,thrust_pressure,lateral,power,tail_lateral\n",
            );
            for track in &free {
                for r in &track.rows {
                    let m = r.rigid.unwrap_or_default();
                    csv.push_str(&format!(
                        "{:?},{},{:?},{:?},{:?},{:?},{:?},{:?},{}\n",
                        r.t,
                        track.name,
                        m.position[0],
                        m.position[1],
                        m.velocity[0],
                        m.velocity[1],
                        m.heading,
                        m.angular_velocity,
                        forces(r)
                    ));
                }
            }
            write("body_motion.csv", csv, &mut files)?;
            files.extend(write_motion_chart(&free, out_dir, scene)?);
        }
        if !prescribed.is_empty() {
            let mut csv =
                String::from("t,body,thrust,thrust_pressure,lateral,power,tail_lateral\n");
            for track in &prescribed {
                for r in &track.rows {
                    csv.push_str(&format!("{:?},{},{}\n", r.t, track.name, forces(r)));
                }
            }
            write("swimming.csv", csv, &mut files)?;
        }
        let mut csv = String::from(
            "body,period,t_start,t_end,speed,thrust_mean,thrust_rms,thrust_pressure_mean,lateral_rms,power_mean,tail_excursion\n",
        );
        for track in self.recorded() {
            for p in track.periods() {
                csv.push_str(&format!(
                    "{},{},{:?},{:?},{},{:?},{:?},{:?},{:?},{:?},{:?}\n",
                    track.name,
                    p.index,
                    p.start,
                    p.end,
                    p.speed.map_or(String::new(), |u| format!("{u:?}")),
                    p.thrust_mean,
                    p.thrust_mean_square.sqrt(),
                    p.thrust_pressure_mean,
                    p.lateral_mean_square.sqrt(),
                    p.power_mean,
                    p.tail_excursion
                ));
            }
        }
        write("swimming_periods.csv", csv, &mut files)?;
        Ok(files)
    }
}

/// `body_motion.png` (|U|/V and Ū/V; sway and heading) and its data.
fn write_motion_chart(free: &[&Track], out_dir: &Path, scene: &str) -> Result<Vec<PathBuf>> {
    let mut speeds = Vec::new();
    let mut sideways = Vec::new();
    for track in free {
        let v = track.wave_speed;
        let rigid: Vec<(f64, RigidMotion)> = track
            .rows
            .iter()
            .filter_map(|r| r.rigid.map(|m| (r.t, m)))
            .collect();
        speeds.push(Series::new(
            format!("{} |U|/V", track.name),
            rigid
                .iter()
                .map(|(t, r)| (*t, r.velocity[0].hypot(r.velocity[1]) / v))
                .collect(),
            SeriesStyle::Line,
        ));
        speeds.push(Series::new(
            format!("{} period mean/V", track.name),
            track
                .period_mean_speeds()
                .into_iter()
                .map(|(t, u)| (t, u / v))
                .collect(),
            SeriesStyle::Line,
        ));
        let y0 = rigid.first().map_or(0.0, |(_, r)| r.position[1]);
        sideways.push(Series::new(
            format!("{} y - y(0)", track.name),
            rigid
                .iter()
                .map(|(t, r)| (*t, r.position[1] - y0))
                .collect(),
            SeriesStyle::Line,
        ));
        sideways.push(Series::new(
            format!("{} heading", track.name),
            rigid.iter().map(|(t, r)| (*t, r.heading)).collect(),
            SeriesStyle::Line,
        ));
    }
    let png = out_dir.join("body_motion.png");
    let chart = out_dir.join("body_motion_chart.csv");
    let speed_spec = ChartSpec::new("swimming speed over the wave speed V = λ/T", "t", "U/V");
    let side_spec = ChartSpec::new("sway and yaw", "t", "y - y(0), heading (rad)");
    write_panel_chart(
        &png,
        &chart,
        &format!("{scene}: free swimming"),
        &[(&speed_spec, &speeds), (&side_spec, &sideways)],
    )?;
    Ok(vec![png, chart])
}

/// The undulating bodies of a run as one of its outputs: `body_motion.*`,
/// `swimming.csv`, `swimming_periods.csv` and the summary's `swimming`.
pub struct Swimming {
    log: SwimmingLog,
    scene: String,
    out_dir: PathBuf,
}

impl Swimming {
    /// The undulating bodies of `config`, written into `out_dir`.
    pub fn new(config: &SceneConfig, out_dir: &Path) -> Self {
        Self {
            log: SwimmingLog::new(&config.bodies, config.fluid.viscosity()),
            scene: config.scene.clone(),
            out_dir: out_dir.to_path_buf(),
        }
    }

    fn record(&mut self, sim: &Simulation) {
        self.log
            .record(sim.time, &sim.bodies.states, &sim.body_forces);
    }
}

/// ρ Σ V_j of each body's particles, in body order.
fn body_fluid_masses(sim: &Simulation) -> Vec<f64> {
    let p = &sim.particles;
    let mut masses = vec![0.0; sim.bodies.states.len()];
    for j in 0..p.len() {
        if p.kind[j] == Kind::Body
            && let Some((b, _)) = sim.bodies.owner(p.id[j])
        {
            masses[b] += p.mass[j];
        }
    }
    masses
}

impl Output for Swimming {
    fn name(&self) -> &'static str {
        "swimming"
    }

    fn start(&mut self, run: &mut RunContext) -> Result<(), OutputError> {
        self.log
            .begin(&run.sim.bodies.states, &body_fluid_masses(run.sim));
        self.record(run.sim);
        Ok(())
    }

    fn after_step(&mut self, run: &mut RunContext, _step: &StepDone) -> Result<(), OutputError> {
        self.record(run.sim);
        Ok(())
    }

    fn finish(&mut self, run: &mut RunContext, summary: &mut Summary) -> Result<(), OutputError> {
        summary.swimming = self.log.summary();
        if !self.log.is_empty() {
            run.files
                .extend(self.log.write(&self.out_dir, &self.scene)?);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::state::SurfaceSamples;
    use std::f64::consts::TAU;

    fn track(period: f64, rows: Vec<SwimSample>) -> Track {
        Track {
            name: "eel".into(),
            wave_speed: 1.0,
            period,
            length: 1.0,
            density_ratio: 1.0,
            trailing_edge: 1.0,
            fluid_mass: 0.08,
            tail: None,
            rows,
        }
    }

    /// Samples every `dt` to `end` of a synthetic swimmer: thrust, pressure
    /// thrust, lateral force, power and tail position as functions of t, at
    /// X(t) = [x(t), 0.5] when `x` is given (a free swimmer).
    #[allow(clippy::type_complexity)]
    fn synthetic(
        dt: f64,
        end: f64,
        x: Option<&dyn Fn(f64) -> f64>,
        f: &dyn Fn(f64) -> [f64; 5],
    ) -> Vec<SwimSample> {
        let n = (end / dt).round() as usize;
        (0..=n)
            .map(|k| {
                let t = k as f64 * dt;
                let [thrust, thrust_pressure, lateral, power, tail_lateral] = f(t);
                SwimSample {
                    t,
                    rigid: x.map(|x| RigidMotion {
                        position: [x(t), 0.5],
                        ..RigidMotion::default()
                    }),
                    thrust,
                    thrust_pressure,
                    lateral,
                    power,
                    tail_lateral,
                }
            })
            .collect()
    }

    #[test]
    fn period_mean_speed_filters_the_oscillation_of_a_steady_swimmer() {
        // X(t) = −U t + a sin(2π t / T): the period mean is U exactly.
        let (u, a, period) = (0.7, 0.05, 1.0);
        let x = move |t: f64| -u * t + a * (TAU * t / period).sin();
        let t = track(period, synthetic(1e-3, 3.0, Some(&x), &|_| [0.0; 5]));
        let speeds = t.period_mean_speeds();
        assert_eq!(speeds[0].0, 1.0);
        for (t, s) in speeds {
            assert!((s - u).abs() < 1e-9, "t = {t}: {s}");
        }
    }

    #[test]
    fn time_mean_is_exact_for_piecewise_linear_signals_between_steps() {
        // Uneven steps, window bounds between them: the trapezoidal mean of a
        // linear signal is exact wherever the bounds fall.
        let s: Vec<(f64, f64)> = [0.0, 0.3, 0.35, 1.1, 1.9, 2.0, 2.7]
            .iter()
            .map(|&t| (t, 2.0 - 3.0 * t))
            .collect();
        let (a, b) = (0.2, 2.45);
        let exact = 2.0 - 1.5 * (a + b);
        assert!((time_mean(&s, a, b) - exact).abs() < 1e-12);
        assert!((peak_to_peak(&s, a, b) - 3.0 * (b - a)).abs() < 1e-12);
    }

    #[test]
    fn metrics_of_a_synthetic_free_swimmer_match_their_formulas() {
        // A swimmer at U = 0.6 (towards −x), its thrust T = 0.3 sin(4πt)
        // (zero mean), pressure thrust 0.02 + 0.1 sin(4πt), lateral force
        // 0.2 sin(2πt + 1), power 0.05 + 0.04 cos(4πt), tail y = 0.11 sin(2πt),
        // over 7 periods: the window is t ∈ [2, 7].
        let (u, period) = (0.6, 1.0);
        let x = move |t: f64| 5.0 - u * t + 0.01 * (TAU * t).sin();
        let f = |t: f64| {
            let w = TAU * t;
            [
                0.3 * (2.0 * w).sin(),
                0.02 + 0.1 * (2.0 * w).sin(),
                0.2 * (w + 1.0).sin(),
                0.05 + 0.04 * (2.0 * w).cos(),
                0.11 * w.sin(),
            ]
        };
        let t = track(period, synthetic(1e-3, 7.0, Some(&x), &f));
        let s = t.summary(1e-3);
        assert!(s.free);
        assert_eq!(s.window, Some([2.0, 7.0]));
        assert_eq!(s.periods, 5);
        let close = |v: Option<f64>, exact: f64, what: &str| {
            let v = v.unwrap_or_else(|| panic!("{what} is null"));
            assert!((v - exact).abs() < 1e-5, "{what}: {v} against {exact}");
        };
        close(s.speed_mean, u, "speed");
        close(s.thrust_mean, 0.0, "thrust mean");
        close(s.thrust_rms, 0.3 / 2f64.sqrt(), "thrust rms");
        close(s.thrust_pressure_mean, 0.02, "pressure thrust");
        close(s.lateral_rms, 0.2 / 2f64.sqrt(), "lateral rms");
        close(s.power_mean, 0.05, "power");
        close(s.tail_excursion, 0.22, "tail excursion");
        close(s.froude_efficiency, 0.02 * u / 0.05, "Froude efficiency");
        close(s.strouhal, 0.22 / u, "Strouhal");
        close(s.cost_of_transport, 0.05 / (0.08 * u), "cost of transport");
        assert_eq!(s.thrust_per_power, None);
        close(s.mean_speed, u, "last period's speed");
    }

    #[test]
    fn a_fish_held_in_place_has_no_speed_efficiency_strouhal_or_cost_of_transport() {
        // A prescribed (held) fish with a net thrust 0.04 and power 0.1 over
        // 4 periods of T = 0.8: its means are defined, the quantities that
        // divide by a swimming speed are null.
        let f = |t: f64| {
            let w = TAU * t / 0.8;
            [0.04 + 0.1 * w.sin(), 0.05, 0.0, 0.1, 0.08 * w.cos()]
        };
        let t = track(0.8, synthetic(1e-3, 3.2, None, &f));
        let s = t.summary(1e-3);
        assert!(!s.free);
        assert_eq!(s.periods, 2);
        let w = s.window.unwrap();
        assert!(
            (w[0] - 1.6).abs() < 1e-12 && (w[1] - 3.2).abs() < 1e-12,
            "{w:?}"
        );
        assert!((s.thrust_mean.unwrap() - 0.04).abs() < 1e-6);
        assert!((s.thrust_per_power.unwrap() - 0.4).abs() < 1e-5);
        assert!((s.tail_excursion.unwrap() - 0.16).abs() < 1e-6);
        for (what, v) in [
            ("speed", s.speed_mean),
            ("Froude efficiency", s.froude_efficiency),
            ("Strouhal", s.strouhal),
            ("cost of transport", s.cost_of_transport),
            ("max speed", s.max_speed),
        ] {
            assert_eq!(v, None, "{what}");
        }
    }

    #[test]
    fn a_run_shorter_than_three_periods_has_no_window() {
        let t = track(1.0, synthetic(1e-2, 2.9, None, &|_| [1.0; 5]));
        let s = t.summary(1e-3);
        assert_eq!((s.window, s.periods, s.thrust_mean), (None, 0, None));
        assert_eq!(t.periods().len(), 2);
    }

    #[test]
    fn a_sample_projects_the_force_on_the_swimming_direction_of_its_heading() {
        // A body turned by 90°: its head points to −y, so thrust is −fy and
        // the lateral direction is +x rotated likewise (n̂ = (−1, 0)).
        let state = BodyState {
            time: 0.0,
            positions: vec![],
            velocities: vec![],
            normals: vec![],
            surface: SurfaceSamples {
                positions: vec![[1.0, 1.0], [1.3, 2.5], [0.9, 1.9]],
                normals: vec![[0.0; 2]; 3],
                weights: vec![0.0; 3],
                velocities: vec![[0.0; 2]; 3],
            },
            rigid: Some(RigidMotion {
                position: [1.0, 1.5],
                heading: std::f64::consts::FRAC_PI_2,
                ..RigidMotion::default()
            }),
        };
        let force = BodyForce {
            fx: 0.2,
            fy: -0.5,
            fx_pressure: 0.1,
            fy_pressure: -0.7,
            power: 0.3,
            ..BodyForce::default()
        };
        let s = SwimSample::of(0.5, &state, &force, [1.3, 2.5]);
        let near = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(near(s.thrust, 0.5), "{s:?}");
        assert!(near(s.thrust_pressure, 0.7), "{s:?}");
        assert!(near(s.lateral, -0.2), "{s:?}");
        assert!(near(s.tail_lateral, -0.3), "{s:?}");
        assert_eq!(s.power, 0.3);
    }

    /// The outline of a straight slender body along +x from x = 0 to 1, as
    /// the body node samples it (cells of `cell` rest arc length, samples at
    /// their middles; lower side head → tail, a tail face of `face` samples
    /// at x = 1, upper side tail → head), turned by `heading` about the
    /// origin and shifted by `shift`.
    fn outline(cell: f64, face: usize, heading: f64, shift: [f64; 2]) -> BodyState {
        let half = |x: f64| 0.06 * (1.0 - x) + 0.02 * x;
        let n = (1.0 / cell).round() as usize;
        let mut rest = Vec::new();
        for k in 0..n {
            let x = (k as f64 + 0.5) * cell;
            rest.push([x, -half(x)]);
        }
        for k in 0..face {
            rest.push([1.0, -0.02 + (k as f64 + 0.5) * 0.04 / face as f64]);
        }
        for k in (0..n).rev() {
            let x = (k as f64 + 0.5) * cell;
            rest.push([x, half(x)]);
        }
        let (s, c) = heading.sin_cos();
        let positions: Vec<[f64; 2]> = rest
            .iter()
            .map(|p| {
                [
                    shift[0] + c * p[0] - s * p[1],
                    shift[1] + s * p[0] + c * p[1],
                ]
            })
            .collect();
        let m = positions.len();
        BodyState {
            time: 0.0,
            positions: vec![],
            velocities: vec![],
            normals: vec![],
            surface: SurfaceSamples {
                positions,
                normals: vec![[0.0; 2]; m],
                weights: vec![0.0; m],
                velocities: vec![[0.0; 2]; m],
            },
            rigid: (heading != 0.0).then_some(RigidMotion {
                heading,
                ..RigidMotion::default()
            }),
        }
    }

    #[test]
    fn the_tail_tip_is_extrapolated_to_a_closed_trailing_edge_and_is_the_face_of_an_open_one() {
        let near = |p: [f64; 2], q: [f64; 2]| (p[0] - q[0]).hypot(p[1] - q[1]) < 1e-12;
        // Closed: the last pair is half a cell short of x = 1.
        let closed = outline(0.05, 0, 0.0, [2.0, 1.0]);
        let tail = Tail::of(&closed, 3.0, 1.0);
        let weights: Vec<f64> = tail.stations.iter().map(|s| s.1).collect();
        // Quadratic extrapolation by half a cell from stations one cell apart.
        let exact = [1.875, -1.25, 0.375];
        assert!(
            weights.iter().zip(exact).all(|(w, e)| (w - e).abs() < 1e-9),
            "{weights:?}"
        );
        assert!(
            near(tail.point(&closed), [3.0, 1.0]),
            "{:?}",
            tail.point(&closed)
        );
        // Open: the tail face lies at the trailing edge.
        let open = outline(0.05, 3, 0.0, [2.0, 1.0]);
        let tail = Tail::of(&open, 3.0, 1.0);
        assert_eq!(tail.stations, vec![(vec![20, 21, 22], 1.0)]);
        assert!(near(tail.point(&open), [3.0, 1.0]));
        // Turned by 90° about the leading edge: the tip is 1 L along +y.
        let turned = outline(0.04, 0, std::f64::consts::FRAC_PI_2, [0.0, 0.0]);
        let tail = Tail::of(&turned, 1.0, 1.0);
        assert!(
            near(tail.point(&turned), [0.0, 1.0]),
            "{:?}",
            tail.point(&turned)
        );
        // Bent later (a quadratic midline y = 0.1 x² on top of the straight
        // body): the extrapolated tip follows it to x = 1 exactly.
        let mut bent = closed.clone();
        for p in &mut bent.surface.positions {
            p[1] += 0.1 * (p[0] - 2.0).powi(2);
        }
        let tail = Tail::of(&closed, 3.0, 1.0);
        assert!(
            near(tail.point(&bent), [3.0, 1.1]),
            "{:?}",
            tail.point(&bent)
        );
    }
}
