//! Insertion during a run (pouring): the count follows the rate and stops
//! at the total, new particles overlap nothing, the ledger counts their
//! energy, and a run resumed from any state inserts exactly the particles
//! an uninterrupted run does.

use areia::math::D2;
use areia::scenario::{AnyScenario, load_str};
use areia::sim::Simulation;

/// A 2D hopper filled from above: two plane walls at 60° to the
/// horizontal leave a 30 mm slot at the bottom, an outlet under it; an
/// inserter pours 400 discs/s (1000 in all) into the top of the box.
const POUR: &str = r#"
dimension = 2
[box]
min = [0.0, -0.02]
max = [0.2, 0.3]
[time]
dt = 1e-5
duration = 1.0
[search]
skin = 0.0008
[contact.particle]
law = "linear"
k_r = 1e4
restitution = 0.5
friction = 0.5
[body_forces]
gravity = [0.0, -9.81]
[[walls]]
kind = "box"
sides = ["x_min", "x_max"]
[[walls]]
kind = "plane"
point = [0.085, 0.0]
normal = [0.8660254037844386, 0.5]
[[walls]]
kind = "plane"
point = [0.115, 0.0]
normal = [-0.8660254037844386, 0.5]
[[outlets]]
region_min = [0.0, -0.02]
region_max = [0.2, -0.005]
[[insert]]
region_min = [0.01, 0.22]
region_max = [0.19, 0.29]
rate = 400.0
count = 1000
radius_range = [0.0018, 0.0022]
density = 2500.0
mass_model = "sphere"
velocity = [0.0, -0.5]
seed = 7
interval = 0.01
[[particles]]
source = "list"
particles = [{ pos = [0.1, 0.2] }]
radius = 0.002
density = 2500.0
mass_model = "sphere"
"#;

fn sim(text: &str) -> Simulation<D2> {
    let AnyScenario::D2(s) = load_str(text, "pour.toml", std::path::Path::new(".")).unwrap() else {
        panic!("2D expected")
    };
    s.simulation().unwrap()
}

/// The smallest gap between two particles' surfaces (m, negative for an
/// overlap) among those of `ids`, and against the others.
fn worst_gap(s: &Simulation<D2>, ids: &[u64]) -> f64 {
    let p = &s.particles;
    let mut worst = f64::INFINITY;
    for i in 0..p.len() {
        if !ids.contains(&p.id[i]) {
            continue;
        }
        for j in 0..p.len() {
            if j != i {
                let d = (p.pos[i] - p.pos[j]).length() - p.radius[i] - p.radius[j];
                worst = worst.min(d);
            }
        }
    }
    worst
}

#[test]
fn an_inserter_pours_at_its_rate_clear_of_everything() {
    let mut s = sim(POUR);
    let dt = s.params().dt;
    let e0 = s.energies().total();
    let mut seen: Vec<u64> = s.particles.id.clone();
    for k in 1..=30u64 {
        // one insertion event (every 0.01 s): 4 new discs each
        s.run((0.01 / dt).round() as u64).unwrap();
        let t = s.time();
        let expect = ((400.0 * t + 1e-9).floor() as u64).min(1000);
        assert_eq!(s.inserted(), vec![expect], "at t = {t}");
        let new: Vec<u64> = s
            .particles
            .id
            .iter()
            .copied()
            .filter(|i| !seen.contains(i))
            .collect();
        assert_eq!(new.len() as u64, 4, "event {k}");
        // placed clear of every particle (and of each other)
        let gap = worst_gap(&s, &new);
        assert!(gap >= 0.0, "event {k}: a new disc overlaps by {:e} m", -gap);
        seen.extend(new);
        if k == 4 {
            // 0.04 s: nothing has touched yet; in free fall the ledger
            // closes to round-off with 16 insertions counted (3.9e-15)
            let e = s.energies();
            let r = (e.total() - e0) / e.inserted;
            eprintln!("free fall: ledger residual {r:.1e} of the inserted energy");
            assert!(r.abs() < 1e-13, "free fall: ledger residual {r:e}");
        }
    }
    // 0.3 s: 120 poured, the first ones have landed in the hopper
    assert_eq!(s.inserted(), vec![120]);
    assert_eq!(s.particles.mobile_count(), 121 - s.escapes().len());
    let e = s.energies();
    assert!(e.inserted > 0.0);
    let residual = (e.total() - e0) / e.inserted;
    eprintln!("0.3 s: ledger residual {residual:.1e} of the inserted energy");
    // the impacts' discretisation (t_c / dt = 20): 9.2e-4 measured
    assert!(residual.abs() < 2e-3, "ledger residual {residual:e}");
}

#[test]
fn an_inserter_stops_at_its_count() {
    let text = POUR.replace("count = 1000", "count = 10");
    let mut s = sim(&text);
    for (steps, n) in [(1000, 4), (1000, 8), (1000, 10), (20_000, 10)] {
        s.run(steps).unwrap();
        assert_eq!(s.inserted(), vec![n], "at t = {}", s.time());
    }
    assert_eq!(s.particles.len() + s.escapes().len(), 11);
}

#[test]
fn an_empty_box_filled_by_its_inserter() {
    // the hopper without its first grain: the inserter's grains set the
    // contact time (the lightest of them, 6.1e-5 kg at r = 1.8 mm)
    let start = POUR.find("[[particles]]").unwrap();
    let text = &POUR[..start];
    let mut s = sim(text);
    assert_eq!(s.particles.len(), 0);
    let tc = s.estimate_contact_time();
    assert!(tc.is_finite() && tc > 0.0, "contact time {tc}");
    // with the first grain, the poured ones are still the lightest
    assert_eq!(tc, sim(POUR).estimate_contact_time());
    // the first grain alone (r = 2 mm) is heavier: a longer contact
    let (a, b) = (POUR.find("[[insert]]").unwrap(), start);
    let alone = format!("{}{}", &POUR[..a], &POUR[b..]);
    let t_alone = sim(&alone).estimate_contact_time();
    assert!(tc < t_alone, "{tc} < {t_alone}");
    s.run((0.05 / s.params().dt).round() as u64).unwrap();
    assert_eq!(s.inserted(), vec![20]);
    assert_eq!(s.particles.len(), 20);
    // no inserter and no particles: still an error naming the field
    let bare = text.replace("[[insert]]", "[[unused]]");
    let e = load_str(
        &bare[..bare.find("[[unused]]").unwrap()],
        "bare.toml",
        std::path::Path::new("."),
    )
    .err()
    .unwrap()
    .to_string();
    assert!(
        e.contains("particles") && e.contains("no particle source"),
        "{e}"
    );
}

/// Stopped at any step and continued from its state, the pour inserts the
/// same particles at the same places: positions, velocities and ids
/// bitwise equal to the uninterrupted run's.
#[test]
fn a_resumed_pour_inserts_the_same_particles() {
    let n = 25_000u64;
    let mut whole = sim(POUR);
    whole.run(n).unwrap();
    for cut in [9_999u64, 10_000, 17_321] {
        let mut a = sim(POUR);
        a.run(cut).unwrap();
        let state = a.state();
        let bytes = serde_json::to_vec(&state).unwrap();
        let state = serde_json::from_slice(&bytes).unwrap();
        let mut b = Simulation::from_state(a.params().clone(), state).unwrap();
        b.run(n - cut).unwrap();
        assert_eq!(b.inserted(), whole.inserted(), "cut at {cut}");
        assert_eq!(b.particles.id, whole.particles.id, "cut at {cut}");
        let bits = |s: &Simulation<D2>| -> Vec<u64> {
            s.particles
                .pos
                .iter()
                .chain(&s.particles.vel)
                .flat_map(|v| [v.x.to_bits(), v.y.to_bits()])
                .collect()
        };
        assert_eq!(bits(&b), bits(&whole), "cut at {cut}");
    }
}

/// Pouring into a periodic box: a new grain is clear of the grains
/// across the periodic face too (their images), not only of those in the
/// box.
#[test]
fn an_inserter_keeps_clear_of_periodic_images() {
    let text = r#"
dimension = 2
[box]
min = [0.0, 0.0]
max = [0.1, 0.1]
periodic = ["x"]
[time]
dt = 1e-5
steps = 10
[contact.particle]
law = "linear"
k_r = 1e4
[[insert]]
region_min = [0.0, 0.03]
region_max = [0.012, 0.07]
rate = 1e9
count = 8
radius = 0.004
density = 2500.0
mass_model = "sphere"
interval = 1e-5
[[particles]]
source = "list"
particles = [
  { pos = [0.0995, 0.034] }, { pos = [0.0995, 0.042] }, { pos = [0.0995, 0.05] },
  { pos = [0.0995, 0.058] }, { pos = [0.0995, 0.066] },
]
radius = 0.004
density = 2500.0
mass_model = "sphere"
"#;
    // a column of grains against the right face: their images across the
    // periodic face stand at x = -0.0005, where a new grain (x in 0.004
    // .. 0.008) placed without looking across would overlap them
    let mut s = sim(text);
    s.run(1).unwrap();
    assert!(s.inserted()[0] >= 3, "{:?}", s.inserted());
    let p = &s.particles;
    let mut worst = f64::INFINITY;
    for i in 0..p.len() {
        for j in 0..i {
            if p.id[i] < 5 && p.id[j] < 5 {
                continue; // the given grains may touch each other
            }
            let mut d = p.pos[i] - p.pos[j];
            d.x -= 0.1 * (d.x / 0.1).round();
            worst = worst.min(d.length() - p.radius[i] - p.radius[j]);
        }
    }
    assert!(
        worst >= 0.0,
        "an overlap of {:e} m across the periodic face",
        -worst
    );
}

/// A pour given in kilograms: `mass_rate` (kg/s) and `mass` (kg) become a
/// particle rate and a count through the mean mass of the radius
/// distribution (uniform radii in [r0, r1], m = c r³: the mean of r³ is
/// (r1⁴ − r0⁴)/(4 (r1 − r0))), as LIGGGHTS's `massrate` does. The rate is
/// exact in particles; the mass poured follows the radii drawn (the
/// standard deviation of the mean of 120 draws is 1.6 %): after 0.3 s
/// (120 discs) it lies within 0.33 % of mass_rate · t (measured; bound
/// 2 %), and the pour stops at the count of `mass`, whose mass it
/// reaches within 0.47 % (bound 2.5 %).
#[test]
fn a_pour_in_kilograms() {
    let (r0, r1) = (0.0018f64, 0.0022f64);
    let c = 2500.0 * 4.0 / 3.0 * std::f64::consts::PI;
    let mean = c * (r1.powi(4) - r0.powi(4)) / (4.0 * (r1 - r0));
    let (w, total) = (400.0 * mean, 200.0 * mean);
    let text = POUR.replace(
        "rate = 400.0\ncount = 1000",
        &format!("mass_rate = {w:e}\nmass = {total:e}"),
    );
    let mut s = sim(&text);
    let dt = s.params().dt;
    let ins = s.params().inserters[0].clone();
    assert!(
        (ins.rate - 400.0).abs() < 1e-9 && ins.count == 200,
        "{} {}",
        ins.rate,
        ins.count
    );
    let poured = |s: &Simulation<D2>| -> f64 {
        let p = &s.particles;
        (0..p.len())
            .filter(|&i| p.id[i] != 0)
            .map(|i| p.mass[i])
            .sum::<f64>()
            + s.escapes().iter().map(|e| e.mass).sum::<f64>()
    };
    s.run((0.3 / dt).round() as u64).unwrap();
    assert_eq!(s.inserted()[0], 120);
    let e1 = (poured(&s) / (w * s.time()) - 1.0).abs();
    s.run((0.3 / dt).round() as u64).unwrap();
    assert_eq!(s.inserted()[0], 200);
    let e2 = (poured(&s) / total - 1.0).abs();
    eprintln!(
        "mass poured by 0.3 s within {e1:.2e} of mass_rate t; in all within {e2:.2e} of mass"
    );
    assert!(e1 < 0.02 && e2 < 0.025, "{e1} {e2}");
}

/// A 2D pour of `count` discs in one event (a 1 m square region at
/// 10⁶/s, so crowding is negligible) with the given size fields.
fn one_event(count: u64, sizes: &str) -> Simulation<D2> {
    let text = format!(
        r#"
dimension = 2
[box]
min = [0.0, 0.0]
max = [1.0, 1.0]
[time]
dt = 1e-4
duration = 0.02
[contact.particle]
law = "linear"
k_r = 1e4
[[insert]]
region_min = [0.0, 0.0]
region_max = [1.0, 1.0]
rate = 1e6
count = {count}
{sizes}
density = 2500.0
mass_model = "disc"
seed = 3
interval = 0.01
[[particles]]
source = "list"
particles = [{{ pos = [0.5, 0.5] }}]
radius = 0.001
density = 2500.0
mass_model = "disc"
"#
    );
    let mut s = sim(&text);
    s.run(100).unwrap();
    assert_eq!(s.inserted(), vec![count]);
    s
}

/// An inserter draws its radii from the random source's distributions.
/// Log-normal (median 2 mm, σ = 0.2, cut at ±3σ, 3000 discs): ln r has
/// the mean ln(median) (measured 0.10 standard errors off) and the
/// truncated normal's standard deviation σ·0.98654 (1.39 standard errors
/// off; bounds 4). Two radii 1 and 2 mm with equal mass fractions: the
/// number fraction of the small ones is 4/5 (disc masses 1 : 4), measured
/// 0.8003 (bound 4 standard errors, 0.029). Placed clear of each other.
#[test]
fn an_inserter_draws_its_sizes_from_a_distribution() {
    let n = 3000;
    let s = one_event(
        n,
        "size_distribution = \"lognormal\"\nradius_median = 0.002\nradius_sigma = 0.2",
    );
    // the inserted discs (the list's disc has id 0)
    let radii = |s: &Simulation<D2>| -> Vec<f64> {
        let p = &s.particles;
        (0..p.len())
            .filter(|&i| p.id[i] != 0)
            .map(|i| p.radius[i])
            .collect()
    };
    let ln: Vec<f64> = radii(&s).iter().map(|r| r.ln()).collect();
    assert_eq!(ln.len() as u64, n);
    let mean = ln.iter().sum::<f64>() / n as f64;
    let sd = (ln.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
    let want_sd = 0.2 * 0.98654;
    let se_mean = want_sd / (n as f64).sqrt();
    let se_sd = want_sd / (2.0 * n as f64).sqrt();
    let (z_mean, z_sd) = ((mean - 0.002f64.ln()) / se_mean, (sd - want_sd) / se_sd);
    eprintln!("lognormal: ln r mean off by {z_mean:.2} standard errors, sd by {z_sd:.2}");
    assert!(z_mean.abs() < 4.0 && z_sd.abs() < 4.0, "{z_mean} {z_sd}");
    let all: Vec<u64> = s.particles.id.clone();
    assert!(worst_gap(&s, &all) >= 0.0);
    let s = one_event(
        n,
        "size_distribution = \"discrete\"\nradii = [0.001, 0.002]\nfractions = [0.5, 0.5]\nfractions_by = \"mass\"",
    );
    let small = radii(&s).iter().filter(|&&r| r == 0.001).count() as f64 / n as f64;
    let se = (0.8f64 * 0.2 / n as f64).sqrt();
    eprintln!("discrete by mass: {small:.4} small (4/5 expected, standard error {se:.4})");
    assert!((small - 0.8).abs() < 4.0 * se, "{small}");
}

/// `mass_rate` with a size distribution: the particle rate is the mass
/// rate over the distribution's mean mass. Log-normal radii cut at ±8σ
/// (the cut removes ~1e-15 of it): discs of density ρ have the mean mass
/// ρ π median² e^{2σ²}, met within 1e-9 (measured 4.6e-14).
#[test]
fn mass_rate_uses_the_distributions_mean_mass() {
    let (median, sigma) = (0.002f64, 0.3f64);
    let (lo, hi) = (median * (-8.0 * sigma).exp(), median * (8.0 * sigma).exp());
    let text = POUR
        .replace(
            "radius_range = [0.0018, 0.0022]",
            &format!(
                "size_distribution = \"lognormal\"\nradius_median = {median:e}\nradius_sigma = {sigma:e}\nradius_range = [{lo:e}, {hi:e}]"
            ),
        )
        .replace("mass_model = \"sphere\"\nvelocity", "mass_model = \"disc\"\nvelocity")
        .replace("rate = 400.0", "mass_rate = 0.01")
        .replace("region_min = [0.01, 0.22]", "region_min = [0.01, 0.1]");
    let s = sim(&text);
    let mean = 2500.0 * std::f64::consts::PI * median * median * (2.0 * sigma * sigma).exp();
    let want = 0.01 / mean;
    let got = s.params().inserters[0].rate;
    let e = (got / want - 1.0).abs();
    eprintln!("rate {got} per s, closed form {want}: within {e:.1e}");
    assert!(e < 1e-9, "{got} {want}");
}
