//! Restitution as input for every law, and a time step that delivers it.
//!
//! * The damping matched to a requested e (linear: the damping ratio;
//!   Hertz: the ξ^{1/4} dashpot of Tsuji with its coefficient found
//!   numerically; Kuwabara–Kono: matched at the impact speed) gives that e
//!   in the continuous collision (Chung & Ooi 2011, test 3: e from 0.2 to
//!   1.0 for Hertz); for Hertz the coefficient found agrees with
//!   LIGGGHTS's closed form `√5 |β|`.
//! * `recommended_dt` gives a step at which the collision integrated as
//!   the simulation does it (velocity Verlet, dashpot at the half-step
//!   velocity) rebounds with e within 1 % at the worst contact-onset phase,
//!   for every law and damping; t_c/50 does not (13 % off at ζ = 0.6).

use areia::contact::{
    Damping, NormalLaw, Stiffness, damping_ratio_from_restitution, restitution_coefficient,
};

const M: f64 = 1.3e-3;
const R: f64 = 0.005;
const V: f64 = 0.5;

fn worst_at(law: &NormalLaw, m: f64, r: f64, dt: f64, e: f64) -> f64 {
    (0..16)
        .map(|k| {
            let d = law.discrete_restitution(m, r, V, dt, (k as f64 + 0.5) / 16.0);
            (d - e).abs() / e
        })
        .fold(0.0, f64::max)
}

fn laws(e: f64) -> Vec<(String, NormalLaw)> {
    let hertz = Stiffness::Hertz { e_star: 3e8 };
    let mut out = vec![(
        format!("linear e={e}"),
        NormalLaw::linear(1e5, Damping::Ratio(damping_ratio_from_restitution(e))),
    )];
    if let Some(c) = restitution_coefficient(0.25, 1.5, e, false) {
        out.push((
            format!("hertz (xi^1/4 dashpot) e={e}"),
            NormalLaw {
                alpha: 0.25,
                ..NormalLaw::hertz(hertz, Damping::Sqrt(c))
            },
        ));
    }
    if let Some(g) = restitution_coefficient(0.5, 1.5, e, false) {
        out.push((
            format!("kuwabara-kono e={e}"),
            NormalLaw::kuwabara_kono(hertz, Damping::Restitution { gamma: g, v_ref: V }),
        ));
    }
    if let Some(c) = restitution_coefficient(0.0, 1.0, e, true) {
        let mut l = NormalLaw::linear(1e5, Damping::Sqrt(c));
        l.repulsive_only = true;
        out.push((format!("linear, repulsive only, e={e}"), l));
    }
    out
}

#[test]
fn requested_restitution_is_the_continuous_restitution() {
    let mut worst: f64 = 0.0;
    for e in [0.2, 0.3, 0.5, 0.7, 0.9, 0.98, 1.0] {
        for (name, law) in laws(e) {
            for (m, r) in [(M / 2.0, R / 2.0), (M, R), (5.0 * M, 3.0 * R)] {
                let c = law.collision(m, r, V);
                let err = (c.restitution - e).abs();
                worst = worst.max(err);
                // measured: at most 1.0e-10 (the collision integrator's
                // resolution)
                assert!(err < 1e-9, "{name} m {m} r {r}: e {}", c.restitution);
            }
        }
    }
    println!("largest |e - requested| of the continuous collisions: {worst:.1e}");
    // LIGGGHTS's closed form for Hertz, 2 sqrt(5/6) |beta| sqrt(S_n m*)
    // with S_n = 2 E* sqrt(R* xi), is the coefficient found numerically
    for e in [0.2_f64, 0.5, 0.9] {
        let l = e.ln();
        let beta = l / (l * l + std::f64::consts::PI.powi(2)).sqrt();
        let law = NormalLaw {
            alpha: 0.25,
            ..NormalLaw::hertz(
                Stiffness::Hertz { e_star: 3e8 },
                Damping::Sqrt(5.0_f64.sqrt() * beta.abs()),
            )
        };
        let got = law.collision(M, R, V).restitution;
        let c = restitution_coefficient(0.25, 1.5, e, false).unwrap();
        println!(
            "LIGGGHTS hertz formula: requested {e}, continuous {got:.8}; coefficient {:.8} vs {c:.8}",
            5.0_f64.sqrt() * beta.abs()
        );
        // measured: within 5.4e-7 (the numerical collision's resolution)
        assert!((got - e).abs() < 1e-6, "{e}: {got}");
        // measured: the coefficients agree within 1.3e-6
        assert!((c / (5.0_f64.sqrt() * beta.abs()) - 1.0).abs() < 5e-6);
    }
}

#[test]
fn recommended_dt_delivers_the_restitution_at_every_phase() {
    for e in [0.2, 0.5, 0.9, 0.98] {
        for (name, law) in laws(e) {
            for (m, r) in [(M / 2.0, R / 2.0), (M, R)] {
                let rec = law.recommended_dt(m, r, V, 0.01).unwrap();
                let got = worst_at(&law, m, r, rec.dt, rec.restitution);
                println!(
                    "{name}: t_c = {:.3e} s, dt = t_c/{:.0}: worst error {got:.2e} (t_c/50: {:.2e})",
                    rec.contact_time,
                    rec.steps_per_contact,
                    worst_at(&law, m, r, rec.contact_time / 50.0, rec.restitution)
                );
                assert!(got <= 0.01, "{name}: {got}");
                assert_eq!(got, rec.worst_error);
            }
        }
    }
    // the report's case: zeta = 0.6 at t_c/50 is far off, the
    // recommendation is not
    let law = NormalLaw::linear(1e5, Damping::Ratio(0.6));
    let rec = law.recommended_dt(M, R, V, 0.01).unwrap();
    let at50 = worst_at(&law, M, R, rec.contact_time / 50.0, rec.restitution);
    println!(
        "zeta 0.6: t_c/50 error {at50:.3}, recommended t_c/{:.0}",
        rec.steps_per_contact
    );
    assert!(at50 > 0.1);
    assert!(rec.steps_per_contact > 50.0);
}

#[test]
fn overdamped_contacts_are_reported_not_nan() {
    // zeta = 1.5: the pair creeps back and never rebounds
    let law = NormalLaw::linear(1e5, Damping::Ratio(1.5));
    let c = law.collision(M, R, V);
    assert!(c.duration.is_infinite() && c.restitution == 0.0, "{c:?}");
    assert!(law.recommended_dt(M, R, V, 0.01).is_none());
}
