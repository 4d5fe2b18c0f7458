//! Stokes' first problem on the projection scheme: the lid of a closed
//! unit cavity starts at U from rest, and until the layer it drags along
//! reaches the far walls the fluid under the middle of the lid follows
//! u = U erfc(d / (2√(ν t))), d the distance from the lid (Stokes 1851;
//! Batchelor 1967, §4.3).
//! The layer is a few spacings thick, as a body's boundary layer is at the
//! spacings the drag of the starting cylinder is measured at (√(ν t) = 0.9
//! dx at t_R = 1 at Re = 3000, D/70): the viscosity the particles show
//! there, fitted to the profile, says how well the scheme resolves it.

use protocol::config::SceneConfig;
use sph::particles::Kind;
use sph::simulation::Simulation;

/// cylinder_start's solver settings (isph-fem, Adami walls, shifting A = 2,
/// density term as a relaxation time), its Re-independent part, in a cavity.
const CAVITY: &str = r#"
scene = "stokes_layer"
[solver]
scheme = "isph-fem"
shifting = true
shifting_coefficient = 2.0
cfl = 0.25
wall_velocity = "adami"
[fluid]
reynolds = 1000.0
density = 1.0
velocity_scale = 1.0
length_scale = 1.0
[domain]
size = [1.0, 1.0]
walls.top = [1.0, 0.0]
[resolution]
dx = DX
[time]
end = 1.0
[pressure]
wall_flux = true
density_relaxation = 0.0
density_relaxation_time = 0.0314
[output]
png = false
"#;

/// erfc(x) within a relative 1.2e-7 (Numerical Recipes' Chebyshev fit).
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * poly.exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

/// The viscosity ν_e, and the flow u_∞ under the layer, whose profile
/// u_∞ + (U − u_∞) erfc(d/(2√(ν_e t))) fits the fluid particles under the
/// middle of the lid (|x − ½| < 0.15, d < 8 √(ν t)) best in least squares:
/// u_∞ in closed form for each ν_e, ν_e by a golden-section search on
/// [0.2, 5] ν. u_∞ is the cavity's own return flow, which Stokes' plate in
/// unbounded fluid does not have: the layer carries Q = 2U √(ν t/π) into the
/// lid's downstream corner, and the potential flow from that corner back to
/// the upstream one runs against the lid (about −8Q/π at mid-width, −0.045 U
/// at t = 0.25 here; −0.036 U measured at the finest spacing).
fn fitted_layer(sim: &Simulation, nu: f64, t: f64) -> (f64, f64, usize) {
    let p = &sim.particles;
    let samples: Vec<(f64, f64)> = (0..p.len())
        .filter(|&i| p.kind[i] == Kind::Fluid)
        .map(|i| (1.0 - p.pos[i][1], p.pos[i][0], p.vel[i][0]))
        .filter(|&(d, x, _)| (x - 0.5).abs() < 0.15 && d < 8.0 * (nu * t).sqrt())
        .map(|(d, _, u)| (d, u))
        .collect();
    // The best u_∞ for ν_e = ratio·ν, and the misfit it leaves.
    let fit = |ratio: f64| -> (f64, f64) {
        let width = 2.0 * (ratio * nu * t).sqrt();
        let e: Vec<f64> = samples.iter().map(|&(d, _)| erfc(d / width)).collect();
        let num: f64 = samples
            .iter()
            .zip(&e)
            .map(|(&(_, u), e)| (u - e) * (1.0 - e))
            .sum();
        let den: f64 = e.iter().map(|e| (1.0 - e).powi(2)).sum();
        let outer = num / den;
        let misfit = samples
            .iter()
            .zip(&e)
            .map(|(&(_, u), e)| (u - outer - (1.0 - outer) * e).powi(2))
            .sum();
        (outer, misfit)
    };
    let (mut lo, mut hi) = (0.2_f64.ln(), 5.0_f64.ln());
    let g = (5.0_f64.sqrt() - 1.0) / 2.0;
    for _ in 0..80 {
        let (a, b) = (hi - g * (hi - lo), lo + g * (hi - lo));
        if fit(a.exp()).1 < fit(b.exp()).1 {
            hi = b;
        } else {
            lo = a;
        }
    }
    let ratio = ((lo + hi) / 2.0).exp();
    (ratio, fit(ratio).0, samples.len())
}

#[test]
fn the_viscous_layer_under_a_started_lid_converges_to_stokes_first_problem() {
    let (nu, t) = (1e-3, 0.25);
    let mut ratios = Vec::new();
    for n in [40, 80, 160] {
        let dx = 1.0 / n as f64;
        let config = SceneConfig::from_toml(&CAVITY.replace("DX", &dx.to_string()), "test", &[])
            .expect("valid scene");
        let mut sim = Simulation::new(config).expect("setup");
        while sim.time < t - 1e-12 {
            sim.step(t).expect("stable step");
        }
        let (ratio, outer, samples) = fitted_layer(&sim, nu, t);
        println!(
            "Stokes layer, dx = 1/{n}: √(ν t)/dx = {:.2}, fitted ν/ν = {ratio:.4}, \
             u_∞ = {outer:.4} U ({samples} particles)",
            (nu * t).sqrt() / dx
        );
        ratios.push(ratio);
    }
    // Measured: 0.515, 0.867, 0.948 (errors 48, 13 and 5.2 %, an order of
    // 1.4 between the two finest).
    let errors: Vec<f64> = ratios.iter().map(|r| (r - 1.0).abs()).collect();
    assert!(
        errors[0] > errors[1] && errors[1] > errors[2],
        "not converging: {ratios:?}"
    );
    let order = (errors[1] / errors[2]).log2();
    assert!(
        order > 1.0,
        "order {order:.2} between the two finest: {ratios:?}"
    );
    assert!(
        errors[2] < 0.08,
        "finest spacing off by 8 % or more: {ratios:?}"
    );
}
