//! S1 of `../shared/peers` against LAMMPS: the shipped `scenarios/s1_block2d.toml`
//! (the LAMMPS deck `lammps/s1_block2d.in` at N = 500, same physics) must
//! reproduce the LAMMPS reference observables. The reference trace
//! (`tests/data/s1_obs_N500_lammps.txt`, every 100 steps) and summary
//! (`tests/data/s1_observables.txt`) are copied from `shared/peers/logs/`.

use std::path::Path;

use areia::prelude::*;
use areia::scenario::{AnyScenario, load_file};

/// What the peers' `s1_observables.py` measures, per step.
#[derive(Debug, Default, Clone, Copy)]
struct Obs {
    ke: f64,
    ycm: f64,
    ytop: f64,
    wall_overlap: f64,
    pp_overlap: f64,
}

fn observe(sim: &Simulation<D2>) -> Obs {
    let p = &sim.particles;
    let n = p.len() as f64;
    let r = 0.005;
    let ke = sim.energies().kinetic;
    let ycm = p.pos.iter().map(|x| x.y).sum::<f64>() / n;
    let ymax = p.pos.iter().map(|x| x.y).fold(f64::MIN, f64::max);
    let ymin = p.pos.iter().map(|x| x.y).fold(f64::MAX, f64::min);
    let mut dmin = f64::MAX;
    for [i, j] in sim.pairs() {
        dmin = dmin.min((p.pos[j as usize] - p.pos[i as usize]).length());
    }
    Obs {
        ke,
        ycm,
        ytop: ymax + r,
        wall_overlap: r - ymin,
        pp_overlap: if dmin == f64::MAX {
            0.0
        } else {
            2.0 * r - dmin
        },
    }
}

fn reference(text: &str) -> Vec<(u64, Obs)> {
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            (
                v[0] as u64,
                Obs {
                    ke: v[2],
                    ycm: v[3],
                    ytop: v[4],
                    wall_overlap: v[5],
                    pp_overlap: v[6],
                },
            )
        })
        .collect()
}

/// The peers' observables over a run: first floor contact, peak KE (value,
/// step), max overlaps, and the trace every 100 steps. `observed(step)` says
/// at which steps the maxima are sampled (the trace steps always are).
struct Run {
    first_contact: Option<u64>,
    max_ke: (f64, u64),
    max_wall: f64,
    max_pp: f64,
    traj: Vec<(u64, Obs)>,
}

fn run_s1(setup: &areia::scenario::Setup<D2>, observed: impl Fn(u64) -> bool) -> Run {
    let mut sim = setup.simulation().unwrap();
    let mut r = Run {
        first_contact: None,
        max_ke: (0.0, 0),
        max_wall: 0.0,
        max_pp: 0.0,
        traj: vec![(0, observe(&sim))],
    };
    for step in 1..=setup.steps {
        sim.step().unwrap();
        if step % 100 != 0 && !observed(step) {
            continue;
        }
        let o = observe(&sim);
        if r.first_contact.is_none() && o.wall_overlap > 0.0 {
            r.first_contact = Some(step);
        }
        if o.ke > r.max_ke.0 {
            r.max_ke = (o.ke, step);
        }
        r.max_wall = r.max_wall.max(o.wall_overlap);
        r.max_pp = r.max_pp.max(o.pp_overlap);
        if step % 100 == 0 {
            r.traj.push((step, o));
        }
    }
    r
}

#[test]
fn s1_matches_lammps() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/s1_block2d.toml");
    let AnyScenario::D2(setup) = load_file(&path).unwrap() else {
        panic!("S1 is 2D")
    };
    assert_eq!(setup.particles.len(), 500);
    let reference = reference(include_str!("data/s1_obs_N500_lammps.txt"));
    let Run {
        first_contact,
        max_ke,
        max_wall,
        max_pp,
        traj,
    } = run_s1(&setup, |_| true);
    // LAMMPS: first wall contact step 4516; max KE 6.419958e-02 J at t = 0.04515 s;
    // max disc-wall overlap 5.437118e-05 m; max disc-disc overlap 5.418994e-05 m;
    // final KE 1.772033e-06 J, ycm 9.998112386e-02 m, ytop 1.999723513e-01 m
    // (tests/data/s1_observables.txt)
    let last = traj.last().unwrap().1;
    let rel = |a: f64, b: f64| (a / b - 1.0).abs();
    println!("first contact step {first_contact:?} (LAMMPS 4516)");
    println!(
        "max KE {:.7e} J at step {} (LAMMPS 6.419958e-02 at 4515)",
        max_ke.0, max_ke.1
    );
    println!(
        "max wall overlap {max_wall:.7e} (LAMMPS 5.437118e-05), rel {:.2e}",
        rel(max_wall, 5.437118e-05)
    );
    println!(
        "max pp overlap {max_pp:.7e} (LAMMPS 5.418994e-05), rel {:.2e}",
        rel(max_pp, 5.418994e-05)
    );
    println!(
        "final KE {:.7e} (LAMMPS 1.772033e-06) ycm {:.10e} (9.998112386e-02) ytop {:.10e} (1.999723513e-01)",
        last.ke, last.ycm, last.ytop
    );
    assert_eq!(first_contact, Some(4516));
    assert_eq!(max_ke.1, 4515);
    assert!(rel(max_ke.0, 6.419958e-02) < 1e-6);
    // the reference values carry 7 significant digits (10 for positions)
    assert!(rel(max_wall, 5.437118e-05) < 1e-6);
    assert!(rel(max_pp, 5.418994e-05) < 1e-6);
    assert!(
        (last.ycm - 9.998112386e-02).abs() < 1e-11,
        "bed centre of mass"
    );
    assert!((last.ytop - 1.999723513e-01).abs() < 1e-10, "bed height");
    // the final kinetic energy is a residual rattle 3e-5 of the peak, the
    // most sensitive observable; it still agrees to the printed digits
    assert!(rel(last.ke, 1.772033e-06) < 1e-6, "final KE {}", last.ke);
    // the whole trajectory, every 100 steps
    let (mut dke, mut dy, mut dtop) = (0.0f64, 0.0f64, 0.0f64);
    for ((s1, a), (s2, b)) in traj.iter().zip(&reference) {
        assert_eq!(s1, s2);
        dke = dke.max((a.ke - b.ke).abs());
        dy = dy.max((a.ycm - b.ycm).abs());
        dtop = dtop.max((a.ytop - b.ytop).abs());
    }
    println!("trace: max |dKE| = {dke:.3e} J, max |dycm| = {dy:.3e} m, max |dytop| = {dtop:.3e} m");
    assert_eq!(traj.len(), reference.len());
    // the trace is printed with 10 significant digits
    assert!(dke < 1e-10, "KE trace");
    assert!(dy < 1e-10, "ycm trace");
    assert!(dtop < 1e-10, "ytop trace");
}

/// S1 at N = 10 000 (100 x 100, box 126 d): the shipped scenario with the
/// deck's N = 10000 geometry, against the LAMMPS trace.
#[test]
fn s1_n10000_matches_lammps() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/s1_block2d.toml");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("max = [0.33, 0.33]", "max = [1.26, 1.26]")
        .replace("origin = [0.04, 0.01]", "origin = [0.13, 0.01]")
        .replace("counts = [25, 20]", "counts = [100, 100]");
    let AnyScenario::D2(setup) =
        areia::scenario::load_str(&text, "s1 N=10000", Path::new(".")).unwrap()
    else {
        panic!()
    };
    assert_eq!(setup.particles.len(), 10_000);
    let reference = reference(include_str!("data/s1_obs_N10000_lammps.txt"));
    // every step near the impact, every 10 after
    let Run {
        first_contact,
        max_ke,
        max_wall,
        max_pp,
        traj,
    } = run_s1(&setup, |step| {
        step % 10 == 0 || (4400..=7000).contains(&step)
    });
    let last = traj.last().unwrap().1;
    let rel = |a: f64, b: f64| (a / b - 1.0).abs();
    // LAMMPS (tests/data/s1_observables.txt): first wall contact 4516, max KE
    // 1.283992e+00 J at 0.04515 s, max overlaps 7.340611e-05 (wall) and
    // 7.324584e-05 m (disc), final KE 1.165435e-03 J, ycm 4.996707568e-01 m,
    // ytop 9.995237864e-01 m
    println!(
        "first contact {first_contact:?}, max KE {:.7e} at {}",
        max_ke.0, max_ke.1
    );
    println!(
        "max wall overlap {max_wall:.7e} ({:.2e}), max pp overlap {max_pp:.7e} ({:.2e})",
        rel(max_wall, 7.340611e-05),
        rel(max_pp, 7.324584e-05)
    );
    println!(
        "final KE {:.7e} ({:.2e}), ycm {:.10e}, ytop {:.10e}",
        last.ke,
        rel(last.ke, 1.165435e-03),
        last.ycm,
        last.ytop
    );
    let (mut dke, mut dy) = (0.0f64, 0.0f64);
    for ((s1, a), (s2, b)) in traj.iter().zip(&reference) {
        assert_eq!(s1, s2);
        dke = dke.max((a.ke - b.ke).abs());
        dy = dy.max((a.ycm - b.ycm).abs());
    }
    println!("trace: max |dKE| = {dke:.3e} J, max |dycm| = {dy:.3e} m");
    assert_eq!(first_contact, Some(4516));
    assert_eq!(max_ke.1, 4515);
    assert!(rel(max_ke.0, 1.283992) < 1e-6);
    assert!(rel(max_wall, 7.340611e-05) < 1e-5);
    assert!(rel(max_pp, 7.324584e-05) < 1e-5);
    assert!((last.ycm - 4.996707568e-01).abs() < 1e-10);
    assert!((last.ytop - 9.995237864e-01).abs() < 1e-10);
    assert!(rel(last.ke, 1.165435e-03) < 1e-6, "final KE");
    assert!(dke < 1e-8, "KE trace");
    assert!(dy < 1e-10, "ycm trace");
}
