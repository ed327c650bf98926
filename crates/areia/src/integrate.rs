//! Time integrators (SPEC §4): explicit Euler, the report's two-step central
//! difference and velocity Verlet (the default).
//!
//! Each is written as plain loops over the particle arrays; accelerations
//! are `force · inv_mass`, so frozen particles (`inv_mass = 0`, `v = 0`)
//! never move. Every position update writes the step's displacement to
//! `disp` (for the dissipated-energy ledger) and returns whether all new
//! positions are finite.

use crate::math::Vector;

/// The time-integration scheme.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum Integrator {
    /// Explicit (forward) Euler, first order: `s += v Δt; v += a Δt`, both
    /// from the state at the start of the step.
    Euler,
    /// The report's two-step central difference, second order:
    /// `s(t+Δt) = s(t−Δt) + 2 v(t) Δt`, `v(t+Δt) = v(t−Δt) + 2 a(t) Δt`,
    /// started with one velocity-Verlet step. This is the explicit midpoint
    /// ("leapfrog") rule on the first-order system; it has a parasitic
    /// solution that grows like `e^{γt}` when there is damping (SPEC §4), so
    /// use it only without dashpots.
    CentralDifference,
    /// Velocity Verlet (LAMMPS `fix nve/sphere`):
    /// `v += a Δt/2; s += v Δt; (forces); v += a Δt/2`. Second order and
    /// symplectic for position-dependent forces; the dashpot is evaluated with
    /// the half-step velocity (as in LAMMPS and LIGGGHTS), which makes the
    /// scheme first order when there is damping (measured in the tests).
    #[default]
    VelocityVerlet,
}

impl Integrator {
    /// The scheme's order of accuracy (global error ∝ Δt^order).
    pub fn order(self) -> u32 {
        match self {
            Integrator::Euler => 1,
            Integrator::CentralDifference | Integrator::VelocityVerlet => 2,
        }
    }

    /// Name used in scenarios and output.
    pub fn name(self) -> &'static str {
        match self {
            Integrator::Euler => "euler",
            Integrator::CentralDifference => "central-difference",
            Integrator::VelocityVerlet => "velocity-verlet",
        }
    }
}

/// First half of velocity Verlet: `v += f/m Δt/2; x += v Δt`.
pub fn verlet_first_half<V: Vector>(
    x: &mut [V],
    v: &mut [V],
    disp: &mut [V],
    f: &[V],
    inv_m: &[f64],
    dt: f64,
) -> bool {
    // the same arithmetic as without the record: x += v Δt, then Δx = v Δt
    let finite = verlet_kick_drift(x, v, f, inv_m, dt);
    for (d, v) in disp.iter_mut().zip(v.iter()) {
        *d = *v * dt;
    }
    finite
}

/// First half of velocity Verlet without recording the displacement
/// (which is `v Δt` with the returned velocities).
pub fn verlet_kick_drift<V: Vector>(
    x: &mut [V],
    v: &mut [V],
    f: &[V],
    inv_m: &[f64],
    dt: f64,
) -> bool {
    let mut finite = true;
    for i in 0..x.len() {
        v[i] += f[i] * (0.5 * dt * inv_m[i]);
        x[i] += v[i] * dt;
        finite &= x[i].is_finite();
    }
    finite
}

/// Second half of velocity Verlet: `v += f/m Δt/2` with the new forces.
pub fn verlet_second_half<V: Vector>(v: &mut [V], f: &[V], inv_m: &[f64], dt: f64) {
    for i in 0..v.len() {
        v[i] += f[i] * (0.5 * dt * inv_m[i]);
    }
}

/// Explicit Euler: `x += v Δt; v += f/m Δt` (old `v` and `f`).
pub fn euler_step<V: Vector>(
    x: &mut [V],
    v: &mut [V],
    disp: &mut [V],
    f: &[V],
    inv_m: &[f64],
    dt: f64,
) -> bool {
    let mut finite = true;
    for i in 0..x.len() {
        disp[i] = v[i] * dt;
        x[i] += disp[i];
        v[i] += f[i] * (dt * inv_m[i]);
        finite &= x[i].is_finite() && v[i].is_finite();
    }
    finite
}

/// Central difference: `(x_prev, x) ← (x, x_prev + 2 v Δt)` and
/// `(v_prev, v) ← (v, v_prev + 2 f/m Δt)`.
#[allow(clippy::too_many_arguments)]
pub fn central_difference_step<V: Vector>(
    x: &mut [V],
    v: &mut [V],
    x_prev: &mut [V],
    v_prev: &mut [V],
    disp: &mut [V],
    f: &[V],
    inv_m: &[f64],
    dt: f64,
) -> bool {
    let mut finite = true;
    for i in 0..x.len() {
        let xn = x_prev[i] + v[i] * (2.0 * dt);
        let vn = v_prev[i] + f[i] * (2.0 * dt * inv_m[i]);
        disp[i] = xn - x[i];
        x_prev[i] = x[i];
        v_prev[i] = v[i];
        x[i] = xn;
        v[i] = vn;
        finite &= xn.is_finite() && vn.is_finite();
    }
    finite
}

#[cfg(test)]
mod tests {
    //! The schemes on the oscillator `x'' = −x − c x'` (unit mass), exact
    //! solution known; the DEM-level versions of these checks live in
    //! `tests/integrators.rs`.
    use super::*;
    use glam::DVec2;

    fn run(scheme: Integrator, c: f64, dt: f64, t_end: f64) -> f64 {
        let force = |x: DVec2, v: DVec2| -x - v * c;
        let (mut x, mut v) = (vec![DVec2::new(1.0, 0.0)], vec![DVec2::ZERO]);
        let inv_m = [1.0];
        let mut f = vec![force(x[0], v[0])];
        let (mut xp, mut vp) = (x.clone(), v.clone());
        let mut d = vec![DVec2::ZERO];
        let n = (t_end / dt).round() as usize;
        for k in 0..n {
            match scheme {
                Integrator::Euler => {
                    euler_step(&mut x, &mut v, &mut d, &f, &inv_m, dt);
                    f[0] = force(x[0], v[0]);
                }
                Integrator::VelocityVerlet => {
                    verlet_first_half(&mut x, &mut v, &mut d, &f, &inv_m, dt);
                    f[0] = force(x[0], v[0]);
                    verlet_second_half(&mut v, &f, &inv_m, dt);
                }
                Integrator::CentralDifference => {
                    if k == 0 {
                        xp = x.clone();
                        vp = v.clone();
                        verlet_first_half(&mut x, &mut v, &mut d, &f, &inv_m, dt);
                        f[0] = force(x[0], v[0]);
                        verlet_second_half(&mut v, &f, &inv_m, dt);
                    } else {
                        central_difference_step(
                            &mut x, &mut v, &mut xp, &mut vp, &mut d, &f, &inv_m, dt,
                        );
                        f[0] = force(x[0], v[0]);
                    }
                }
            }
        }
        x[0].x
    }

    fn exact(c: f64, t: f64) -> f64 {
        // x(0) = 1, x'(0) = 0, under-damped
        let g = c / 2.0;
        let w = (1.0 - g * g).sqrt();
        (-g * t).exp() * ((w * t).cos() + g / w * (w * t).sin())
    }

    fn order(scheme: Integrator, c: f64) -> f64 {
        let t = 5.0;
        let e1 = (run(scheme, c, 0.01, t) - exact(c, t)).abs();
        let e2 = (run(scheme, c, 0.005, t) - exact(c, t)).abs();
        (e1 / e2).log2()
    }

    #[test]
    fn measured_orders_on_the_oscillator() {
        let eu = order(Integrator::Euler, 0.0);
        let cd = order(Integrator::CentralDifference, 0.0);
        let vv = order(Integrator::VelocityVerlet, 0.0);
        let vvd = order(Integrator::VelocityVerlet, 0.2);
        assert!((eu - 1.0).abs() < 0.1, "euler {eu}");
        assert!((cd - 2.0).abs() < 0.1, "central difference {cd}");
        assert!((vv - 2.0).abs() < 0.1, "verlet {vv}");
        // with a velocity-dependent force evaluated at the half-step velocity
        // (as LAMMPS does), velocity Verlet is only first order
        assert!((vvd - 1.0).abs() < 0.1, "verlet damped {vvd}");
    }

    #[test]
    fn central_difference_parasitic_growth_with_damping() {
        // SPEC §4: x'' = -x - 0.2 x', dt = 0.01: |x| ~ 1e4 at t = 200 while the
        // exact solution is ~ 1e-9.
        let x = run(Integrator::CentralDifference, 0.2, 0.01, 200.0);
        assert!(exact(0.2, 200.0).abs() < 1e-8);
        assert!(x.abs() > 1e3, "central difference |x| = {}", x.abs());
        let xv = run(Integrator::VelocityVerlet, 0.2, 0.01, 200.0);
        assert!(xv.abs() < 1e-8);
    }
}
