//! Coarse-grained fields (`areia::cg`, MercuryCG's method): their
//! integrals over the grid are the totals they smooth (mass, momentum,
//! the kinetic tensor and the contact virial), with and without a
//! periodic wrap, in 2D and 3D, for both kernels; in a bed at rest under
//! gravity the stress balances the weight point by point
//! (`∂σ_yy/∂y = ρ g_y`, `σ_xy = 0` across a periodic layer); a run writes
//! them as VTK image data that VTK reads back.

use areia::cg::{CgSpec, Kernel, fields};
use areia::contact::{Damping, NormalLaw};
use areia::math::{D2, D3, Dim, Vector};
use areia::particles::{ParticleInit, Particles};
use areia::scenario::{AnyScenario, load_str};
use areia::sim::{SimParams, Simulation};

/// A deterministic number in [−1, 1) (a 64-bit LCG).
fn noise(state: &mut u64) -> f64 {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (*state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

/// A cluster of `per_side^D` overlapping particles (radius 1 mm, centres
/// 1.9 mm apart on a square/cubic lattice with jitter) moving at random,
/// centred on `centre` in a box of side 0.04 m (periodic along x when
/// `periodic`), with damped linear contacts: the state has contacts with
/// forces in every direction and a kinetic tensor.
fn cluster<D: Dim>(centre: f64, periodic: bool) -> Simulation<D> {
    let law = NormalLaw::linear(1e3, Damping::MassScaled(30.0));
    let mut prm = SimParams::<D>::new(
        D::Vector::splat(-0.02),
        D::Vector::splat(0.02),
        1e-6,
        law.into(),
    );
    prm.periodic[0] = periodic;
    prm.overlap_limit = 0.9;
    let per_side: usize = if D::DIM == 2 { 9 } else { 5 };
    let mut p = Particles::new();
    let mut s = 7u64;
    let total = per_side.pow(D::DIM as u32);
    for k in 0..total {
        let mut x = D::Vector::ZERO;
        let mut v = D::Vector::ZERO;
        let mut rest = k;
        for d in 0..D::DIM {
            let i = rest % per_side;
            rest /= per_side;
            let c = if d == 0 { centre } else { 0.0 };
            x.set(
                d,
                c + (i as f64 - (per_side - 1) as f64 / 2.0) * 1.9e-3 + 1e-4 * noise(&mut s),
            );
            v.set(d, 0.3 * noise(&mut s));
        }
        if periodic && x.get(0) >= 0.02 {
            x.set(0, x.get(0) - 0.04);
        }
        let r = 1e-3 * (1.0 + 0.05 * noise(&mut s));
        p.push(ParticleInit::new(x, r, 1e-5 * (1.0 + 0.3 * noise(&mut s))).with_vel(v));
    }
    Simulation::new(prm, p).unwrap()
}

/// Largest relative error of the grid integrals of density, momentum,
/// `σᵏ + ρ V ⊗ V` and `σᶜ` against the totals `M`, `Σ m v`, `Σ m v ⊗ v`
/// and `Σ_c f ⊗ l`, each scaled by the size of its total.
fn sum_rule_error<D: Dim>(sim: &Simulation<D>, spec: &CgSpec) -> f64 {
    let f = fields(sim, spec).unwrap();
    let dv = f.grid.cell_volume(D::DIM);
    let p = &sim.particles;
    let mass: f64 = p.mass.iter().sum();
    let mut mom = [0.0; 3];
    let mut mvv = [[0.0; 3]; 3];
    for i in 0..p.len() {
        let v = p.vel[i].to_array3();
        for a in 0..3 {
            mom[a] += p.mass[i] * v[a];
            for b in 0..3 {
                mvv[a][b] += p.mass[i] * v[a] * v[b];
            }
        }
    }
    let contacts = sim.contacts();
    assert!(contacts.len() > p.len(), "{} contacts", contacts.len());
    let mut virial = [[0.0; 3]; 3];
    for c in &contacts {
        let (fo, l) = (c.force.to_array3(), (c.xa - c.xb).to_array3());
        for a in 0..3 {
            for b in 0..3 {
                virial[a][b] += fo[a] * l[b];
            }
        }
    }
    let (mut g_mass, mut g_mom, mut g_mvv, mut g_vir) =
        (0.0, [0.0; 3], [[0.0; 3]; 3], [[0.0; 3]; 3]);
    for k in 0..f.grid.len() {
        g_mass += f.density[k] * dv;
        for a in 0..3 {
            g_mom[a] += f.density[k] * f.velocity[k][a] * dv;
            for b in 0..3 {
                g_mvv[a][b] +=
                    (f.kinetic[k][a][b] + f.density[k] * f.velocity[k][a] * f.velocity[k][b]) * dv;
                g_vir[a][b] += f.contact[k][a][b] * dv;
            }
        }
    }
    let norm = |m: &[[f64; 3]; 3]| m.iter().flatten().map(|x| x.abs()).fold(0.0, f64::max);
    let pn = mom.iter().map(|x| x.abs()).fold(0.0, f64::max).max(1e-300);
    let mut e = (g_mass - mass).abs() / mass;
    for a in 0..3 {
        e = e.max((g_mom[a] - mom[a]).abs() / pn);
        for b in 0..3 {
            e = e.max((g_mvv[a][b] - mvv[a][b]).abs() / norm(&mvv));
            e = e.max((g_vir[a][b] - virial[a][b]).abs() / norm(&virial));
        }
    }
    e
}

/// The grid integrals equal the totals to the error of a grid sum of the
/// kernel (the fields are sums of kernels). Measured with 6 grid points
/// per cutoff: Lucy (cutoff 2 diameters) 2D 1.77e-5, 3D 6.2e-6; Gaussian
/// (width c/3) 2D 5.8e-4, 3D 5.6e-4 (cut at 3w, it jumps by 1.1 % of its
/// peak there, so its grid sums converge only linearly in the spacing);
/// the same when the cluster straddles a periodic face, whose kernels
/// wrap around (bounds: 3× those). Without the wrap the straddling
/// cluster's integrals miss by 0.21 (measured, Lucy 2D).
#[test]
fn the_fields_integrate_to_the_totals() {
    fn run<D: Dim>(kernel: Kernel, width: f64, bound: f64) {
        let spec = CgSpec {
            kernel,
            width,
            spacing: kernel.cutoff(width) / 6.0,
        };
        let inside = sum_rule_error(&cluster::<D>(0.0, false), &spec);
        // the same cluster across the periodic face x = ±0.02
        let wrapped = sum_rule_error(&cluster::<D>(0.02, true), &spec);
        eprintln!(
            "{kernel:?} {}D: inside {inside:.2e}, across a periodic face {wrapped:.2e}",
            D::DIM
        );
        assert!(inside < bound, "{inside}");
        assert!(wrapped < bound, "{wrapped}");
    }
    run::<D2>(Kernel::Lucy, 4e-3, 5.3e-5);
    run::<D3>(Kernel::Lucy, 4e-3, 1.9e-5);
    run::<D2>(Kernel::Gaussian, 4e-3 / 3.0, 1.7e-3);
    run::<D3>(Kernel::Gaussian, 4e-3 / 3.0, 1.7e-3);
}

/// A frictional 2D bed, periodic along x, settled on a floor under
/// gravity (each particle's contacts carry its weight within 9.0e-4):
/// at every height more than one cutoff above the floor the x-averaged
/// fields satisfy the momentum balance at rest, `dσ̄_yy/dy = −g ρ̄`, within
/// 1.65e-3 of `g ρ` in the bed (central differences, 16 grid points per
/// cutoff; 6.8e-3 with 8: the difference's O(h²) error), and `σ̄_xy = 0`
/// within 5.0e-4 of the base stress (bounds 4e-3, 1.5e-3). Spreading each
/// force at its contact point instead of along the branch (MercuryCG's
/// line integral) misses the balance by 0.25; an undamped tangential
/// spring, which leaves the bed rocking on its floor, by 3e-3 in σ_xy.
#[test]
fn a_bed_at_rest_balances_its_weight_point_by_point() {
    let text = r#"
dimension = 2
[box]
min = [0.0, 0.0]
max = [0.06, 0.2]
periodic = ["x"]
[time]
dt = 2e-6
duration = 0.6
[contact.particle]
law = "linear"
k_r = 1e5
restitution = 0.3
friction = 0.4
gamma_t = 5000.0
[body_forces]
gravity = [0.0, -9.81]
[[walls]]
kind = "box"
sides = ["y_min"]
[[particles]]
source = "random"
region_min = [0.0, 0.002]
region_max = [0.06, 0.19]
count = 300
radius_range = [0.0016, 0.0024]
density = 2500.0
mass_model = "sphere"
seed = 11
"#;
    let AnyScenario::D2(s) = load_str(text, "bed.toml", std::path::Path::new(".")).unwrap() else {
        panic!("2D")
    };
    let mut sim = s.simulation().unwrap();
    sim.run((0.6 / sim.params().dt).round() as u64).unwrap();
    let e = sim.energies();
    let weight: f64 = sim.particles.mass.iter().sum::<f64>() * 9.81;
    // the premise: every particle's contact forces carry its weight
    let p = &sim.particles;
    let mut net = vec![[0.0f64; 2]; p.len()];
    for c in sim.contacts() {
        let f = c.force.to_array();
        for d in 0..2 {
            net[c.a][d] += f[d];
            if let areia::sim::Touching::Particle(b) = c.b {
                net[b][d] -= f[d];
            }
        }
    }
    let residual = (0..p.len())
        .map(|i| net[i][0].abs().max((net[i][1] - p.mass[i] * 9.81).abs()) / (p.mass[i] * 9.81))
        .fold(0.0, f64::max);
    eprintln!(
        "kinetic {:.2e} J, largest force residual {residual:.2e} of m g",
        e.kinetic
    );
    assert!(residual < 3e-3, "{residual}");
    let c = 8e-3;
    let spec = CgSpec {
        kernel: Kernel::Lucy,
        width: c,
        spacing: c / 16.0,
    };
    let f = fields(&sim, &spec).unwrap();
    let [nx, ny, _] = f.grid.dims;
    let h = f.grid.spacing[1];
    let mean = |j: usize, v: &dyn Fn(usize) -> f64| {
        (0..nx).map(|i| v(i + nx * j)).sum::<f64>() / nx as f64
    };
    let syy: Vec<f64> = (0..ny).map(|j| mean(j, &|k| f.stress(k)[1][1])).collect();
    let sxy: Vec<f64> = (0..ny).map(|j| mean(j, &|k| f.stress(k)[0][1])).collect();
    let rho: Vec<f64> = (0..ny).map(|j| mean(j, &|k| f.density[k])).collect();
    // the base stress is the weight over the width
    let base = weight / 0.06;
    let (mut e_balance, mut e_shear) = (0.0f64, 0.0f64);
    let mut rows = 0;
    for j in 1..ny - 1 {
        let y = f.grid.origin[1] + j as f64 * h;
        if y < c + h {
            continue;
        }
        let d = (syy[j + 1] - syy[j - 1]) / (2.0 * h);
        // relative to the largest weight density (ρ g of the bed)
        e_balance = e_balance.max((d + 9.81 * rho[j]).abs());
        e_shear = e_shear.max(sxy[j].abs() / base);
        rows += 1;
    }
    let rho_max = rho.iter().copied().fold(0.0, f64::max);
    let e_balance = e_balance / (9.81 * rho_max);
    eprintln!(
        "{rows} rows: dσ_yy/dy + g ρ within {e_balance:.2e} of g ρ_max, σ_xy within {e_shear:.2e} of the base stress"
    );
    assert!(rows > 40, "{rows}");
    assert!(e_balance < 4e-3, "{e_balance}");
    assert!(e_shear < 1.5e-3, "{e_shear}");
}
