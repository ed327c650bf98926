//! The cell grid finds exactly the pairs the brute force finds, and the
//! forces agree, on random polydisperse configurations with frozen
//! particles, in 2D and 3D (property test, one generic body).

mod common;
use areia::neighbor::{CellGrid, brute_force};
use areia::prelude::*;
use common::*;
use proptest::prelude::*;

fn config<D: Dim>(seed: u64, n: usize, rmax: f64, frozen_frac: f64) -> Particles<D> {
    let mut s = seed.wrapping_mul(0x9E3779B97F4A7C15) | 1;
    let mut rnd = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut p = Particles::<D>::new();
    for _ in 0..n {
        let mut x = D::Vector::ZERO;
        let mut v = D::Vector::ZERO;
        for k in 0..D::DIM {
            x.set(k, rnd() - 0.5);
            v.set(k, rnd() - 0.5);
        }
        let r = rmax * (0.2 + 0.8 * rnd());
        let mut q = ParticleInit::new(x, r, 1.0 + rnd()).with_vel(v);
        if rnd() < frozen_frac {
            q = q.frozen();
        }
        p.push(q);
    }
    p
}

fn same<D: Dim>(
    seed: u64,
    n: usize,
    rmax: f64,
    frozen: f64,
    cell_factor: f64,
    skin: f64,
) -> Result<(), TestCaseError> {
    let p = config::<D>(seed, n, rmax, frozen);
    let mut a = Vec::new();
    let mut b = Vec::new();
    brute_force(&p, skin, &mut a);
    let cell = cell_factor * (2.0 * p.max_radius() + skin);
    let mut g = CellGrid::<D>::new(D::Vector::splat(-0.5), D::Vector::splat(0.5), cell).unwrap();
    g.pairs(&p, skin, &mut b);
    a.sort();
    b.sort();
    prop_assert_eq!(&a, &b);
    // forces through whole simulations with either search
    let law = NormalLaw::kuwabara_kono(Stiffness::Constant(1e3), Damping::Viscous(0.5));
    let mut prm = params::<D>(1.0, 1e-6, law);
    prm.overlap_limit = f64::INFINITY;
    prm.skin = skin;
    prm.search = SearchKind::BruteForce;
    let sa = Simulation::new(prm.clone(), p.clone()).unwrap();
    prm.search = SearchKind::CellGrid {
        cell_size: Some(cell),
    };
    let sb = Simulation::new(prm, p).unwrap();
    // with a skin the grid run sorts the particles by cell: match them by id
    let mut slot_b = vec![0; sb.particles.len()];
    for (k, &id) in sb.particles.id.iter().enumerate() {
        slot_b[id as usize] = k;
    }
    for i in 0..sa.particles.len() {
        let id = sa.particles.id[i] as usize;
        let (fa, fb) = (sa.particles.force[i], sb.particles.force[slot_b[id]]);
        prop_assert!(
            (fa - fb).length() <= 1e-12 * (1.0 + fa.length()),
            "force {} differs: {:?} vs {:?}",
            i,
            fa,
            fb
        );
    }
    let (ea, eb) = (sa.energies().elastic, sb.energies().elastic);
    prop_assert!(
        (ea - eb).abs() <= 1e-12 * ea,
        "elastic energy {} vs {}",
        ea,
        eb
    );
    prop_assert_eq!(sa.pairs().count(), sb.pairs().count());
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn grid_equals_brute_force_2d(seed in any::<u64>(), n in 1usize..400, rmax in 0.005f64..0.08, frozen in 0.0f64..0.5, cf in 1.0f64..2.5, skin in 0.0f64..0.02) {
        same::<D2>(seed, n, rmax, frozen, cf, skin)?;
    }

    #[test]
    fn grid_equals_brute_force_3d(seed in any::<u64>(), n in 1usize..400, rmax in 0.01f64..0.15, frozen in 0.0f64..0.5, cf in 1.0f64..2.5, skin in 0.0f64..0.03) {
        same::<D3>(seed, n, rmax, frozen, cf, skin)?;
    }
}

/// Particles on cell boundaries and on the box faces.
#[test]
fn boundaries_and_faces() {
    let mut p = Particles::<D2>::new();
    for (x, y) in [
        (-0.5, -0.5),
        (-0.45, -0.5),
        (0.5, 0.5),
        (0.5, 0.45),
        (0.0, 0.0),
        (0.0, 0.099),
        (0.1, 0.0),
    ] {
        p.push(ParticleInit::new(glam::DVec2::new(x, y), 0.05, 1.0));
    }
    let mut a = Vec::new();
    let mut b = Vec::new();
    brute_force(&p, 0.0, &mut a);
    CellGrid::<D2>::new(glam::DVec2::splat(-0.5), glam::DVec2::splat(0.5), 0.1)
        .unwrap()
        .pairs(&p, 0.0, &mut b);
    a.sort();
    b.sort();
    assert_eq!(a, b);
    assert_eq!(a, vec![[0, 1], [2, 3], [4, 5]]);
}
