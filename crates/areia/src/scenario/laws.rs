//! The contact laws of a scenario: `[contact.particle]`, `[contact.wall]`
//! and `[[materials]]`, turned into the law table by material pair.
//!
//! Without `[[materials]]`, material 0 is every grain and material 1 every
//! wall and frozen particle ([`LawTable::two`]): `[contact.particle]` acts
//! between grains, `[contact.wall]` (default: the particle law, with a rigid
//! wall's moduli) against walls. With `[[materials]]`, each grain and wall
//! names its material, `[contact.particle]` chooses the model, and each
//! pair's numbers come from its two materials: `E*` and `G*` by the contact
//! mechanics formulas, restitution, friction and rolling friction by their
//! geometric mean (LAMMPS `pair granular`).

use super::raw::*;
use super::{Cx, R};
use crate::contact::{
    ContactLaw, Damping, LawTable, Lever, Material, NormalLaw, RollingLaw, SlipRule, Stiffness,
    TangentialDamping, TangentialLaw, TangentialModel, TwistingLaw, damping_ratio_from_restitution,
    restitution_coefficient,
};

/// The laws of a scenario and the material names (empty without
/// `[[materials]]`), with the materials' densities.
pub(super) struct Laws {
    pub table: LawTable,
    pub names: Vec<String>,
    pub densities: Vec<Option<f64>>,
    pub warnings: Vec<String>,
}

impl Laws {
    /// The index of material `name` (sources and walls name theirs).
    pub fn material(&self, cx: &Cx, name: &Option<S<String>>, field: &str, wall: bool) -> R<u16> {
        match name {
            None if self.names.is_empty() => Ok(u16::from(wall)),
            None => Ok(0),
            Some(n) if self.names.is_empty() => Err(cx.err(
                n.span(),
                field,
                "no [[materials]] are declared: add them, or leave the material out",
            )),
            Some(n) => match self.names.iter().position(|m| m == n.get_ref()) {
                Some(k) => Ok(k as u16),
                None => Err(cx.err(
                    n.span(),
                    field,
                    format!(
                        "unknown material \"{}\", expected one of: {}",
                        n.get_ref(),
                        self.names.join(", ")
                    ),
                )),
            },
        }
    }
}

/// The material numbers a pair law takes from `[[materials]]`.
#[derive(Clone, Copy)]
struct Pair {
    e_star: Option<f64>,
    g_star: Option<f64>,
    restitution: Option<f64>,
    friction: Option<f64>,
    rolling_friction: Option<f64>,
}

/// Reads the law table. `v_ref` is the impact speed at which a velocity-
/// dependent restitution is matched (Kuwabara–Kono).
pub(super) fn laws(cx: &Cx, raw: &Raw, v_ref: f64) -> R<Laws> {
    let c = raw.contact.get_ref();
    let mut warnings = Vec::new();
    if raw.materials.is_empty() {
        let particle = contact_law(
            cx,
            &c.particle,
            "contact.particle",
            None,
            false,
            v_ref,
            &mut warnings,
        )?;
        let wall = match &c.wall {
            Some(w) => contact_law(cx, w, "contact.wall", None, true, v_ref, &mut warnings)?,
            None => contact_law(
                cx,
                &c.particle,
                "contact.particle",
                None,
                true,
                v_ref,
                &mut warnings,
            )?,
        };
        return Ok(Laws {
            table: LawTable::two(particle, wall),
            names: Vec::new(),
            densities: Vec::new(),
            warnings,
        });
    }
    if let Some(w) = &c.wall {
        return Err(cx.err(
            w.span(),
            "contact.wall",
            "with [[materials]] the walls have materials too: give each wall a `material`",
        ));
    }
    let p = c.particle.get_ref();
    for (name, v) in [
        ("youngs_modulus", &p.youngs_modulus),
        ("poisson_ratio", &p.poisson_ratio),
        ("restitution", &p.restitution),
        ("friction", &p.friction),
        ("rolling_friction", &p.rolling_friction),
    ] {
        cx.absent(
            v,
            &format!("contact.particle.{name}"),
            "with [[materials]] it comes from the two materials of each pair",
        )?;
    }
    let mut mats = Vec::new();
    let mut names: Vec<String> = Vec::new();
    let mut densities = Vec::new();
    for (k, m) in raw.materials.iter().enumerate() {
        let f = |n: &str| format!("materials[{k}].{n}");
        let r = m.get_ref();
        let name = r.name.get_ref().clone();
        if names.contains(&name) {
            return Err(cx.err(
                r.name.span(),
                &f("name"),
                format!("material \"{name}\" is declared twice"),
            ));
        }
        if names.len() >= u16::MAX as usize - 1 {
            return Err(cx.err(m.span(), "materials", "too many materials"));
        }
        names.push(name);
        let e = match &r.youngs_modulus {
            Some(v) => cx.positive(v, &f("youngs_modulus"))?,
            None => f64::NAN,
        };
        let nu = match &r.poisson_ratio {
            Some(v) => poisson(cx, v, &f("poisson_ratio"))?,
            None => f64::NAN,
        };
        if r.youngs_modulus.is_some() != r.poisson_ratio.is_some() {
            return Err(cx.err(
                m.span(),
                &f("poisson_ratio"),
                "youngs_modulus and poisson_ratio go together",
            ));
        }
        let restitution = match &r.restitution {
            Some(v) => restitution(cx, v, &f("restitution"))?,
            None => f64::NAN,
        };
        let friction = match &r.friction {
            Some(v) => cx.non_negative(v, &f("friction"))?,
            None => 0.0,
        };
        let rolling_friction = match &r.rolling_friction {
            Some(v) => cx.non_negative(v, &f("rolling_friction"))?,
            None => 0.0,
        };
        densities.push(match &r.density {
            Some(v) => Some(cx.positive(v, &f("density"))?),
            None => None,
        });
        mats.push(Material {
            youngs_modulus: e,
            poisson_ratio: nu,
            restitution,
            friction,
            rolling_friction,
        });
    }
    let n = mats.len();
    let mut err = None;
    let table = LawTable::from_fn(n, |a, b| {
        if err.is_some() {
            return ContactLaw::normal_only(NormalLaw::linear(0.0, Damping::None));
        }
        let (ma, mb) = (&mats[a], &mats[b]);
        let (e, mu, mu_r) = ma.mixed(mb);
        let moduli = ma.youngs_modulus.is_finite() && mb.youngs_modulus.is_finite();
        let pair = Pair {
            e_star: moduli.then(|| ma.effective_modulus(mb)),
            g_star: moduli.then(|| ma.effective_shear_modulus(mb)),
            restitution: e.is_finite().then_some(e),
            friction: Some(mu),
            rolling_friction: Some(mu_r),
        };
        let field = format!("contact.particle (materials {} and {})", names[a], names[b]);
        match contact_law(
            cx,
            &c.particle,
            &field,
            Some(pair),
            false,
            v_ref,
            &mut warnings,
        ) {
            Ok(l) => l,
            Err(e) => {
                err = Some(e);
                ContactLaw::normal_only(NormalLaw::linear(0.0, Damping::None))
            }
        }
    });
    if let Some(e) = err {
        return Err(e);
    }
    Ok(Laws {
        table,
        names,
        densities,
        warnings,
    })
}

fn poisson(cx: &Cx, v: &S<f64>, field: &str) -> R<f64> {
    let x = *v.get_ref();
    if -1.0 < x && x < 0.5 {
        Ok(x)
    } else {
        Err(cx.err(v.span(), field, format!("must lie in (-1, 0.5), got {x}")))
    }
}

fn restitution(cx: &Cx, v: &S<f64>, field: &str) -> R<f64> {
    let x = *v.get_ref();
    if x > 0.0 && x <= 1.0 {
        Ok(x)
    } else {
        Err(cx.err(v.span(), field, format!("must lie in (0, 1], got {x}")))
    }
}

/// LIGGGHTS's damping constant `β = ln e / √(ln² e + π²)` (negative).
fn liggghts_beta(e: f64) -> f64 {
    let l = e.ln();
    l / (l * l + std::f64::consts::PI.powi(2)).sqrt()
}

/// One contact law: the normal law (the report's), friction, rolling and
/// twisting resistance. `pair` holds the numbers that come from two
/// materials; `wall` marks the legacy wall law (a rigid wall's moduli).
#[allow(clippy::too_many_arguments)]
fn contact_law(
    cx: &Cx,
    l: &S<RawLaw>,
    field: &str,
    pair: Option<Pair>,
    wall: bool,
    v_ref: f64,
    warnings: &mut Vec<String>,
) -> R<ContactLaw> {
    let r = l.get_ref();
    let f = |name: &str| format!("{field}.{name}");
    let kind = cx.choice(
        &r.law,
        &f("law"),
        &["linear", "hertz", "kuwabara-kono", "custom"],
    )?;
    let convention = match &r.convention {
        None => "lammps",
        Some(c) => cx.choice(c, &f("convention"), &["lammps", "liggghts"])?,
    };
    let liggghts = convention == "liggghts";
    let (mut alpha, beta) = match kind {
        "linear" => (0.0, 1.0),
        "hertz" => (0.0, 1.5),
        "kuwabara-kono" => (0.5, 1.5),
        _ => {
            let (Some(a), Some(b)) = (&r.alpha, &r.beta) else {
                return Err(cx.err(l.span(), field, "law = \"custom\" needs `alpha` and `beta`"));
            };
            (
                cx.non_negative(a, &f("alpha"))?,
                cx.positive(b, &f("beta"))?,
            )
        }
    };
    if kind != "custom" {
        cx.absent(
            &r.alpha,
            &f("alpha"),
            "alpha is fixed by the preset; use law = \"custom\"",
        )?;
        cx.absent(
            &r.beta,
            &f("beta"),
            "beta is fixed by the preset; use law = \"custom\"",
        )?;
    }
    // the moduli: E* for Hertz stiffness, G* for Mindlin
    let mut g_star = pair.and_then(|p| p.g_star);
    let stiffness = match (&r.k_r, &r.youngs_modulus) {
        (Some(k), None) => {
            cx.absent(
                &r.poisson_ratio,
                &f("poisson_ratio"),
                "goes with youngs_modulus",
            )?;
            Stiffness::Constant(cx.positive(k, &f("k_r"))?)
        }
        (None, Some(e)) => {
            if beta != 1.5 {
                return Err(cx.err(
                    e.span(),
                    &f("youngs_modulus"),
                    "a modulus sets Hertz stiffness: needs beta = 3/2 (hertz, kuwabara-kono)",
                ));
            }
            let e_mod = cx.positive(e, &f("youngs_modulus"))?;
            let nu = match &r.poisson_ratio {
                Some(n) => poisson(cx, n, &f("poisson_ratio"))?,
                None => {
                    return Err(cx.err(
                        e.span(),
                        &f("poisson_ratio"),
                        "youngs_modulus needs poisson_ratio",
                    ));
                }
            };
            // two equal materials: E* = E / (2(1 - nu^2)), G* = E / (4(2 - nu)(1 + nu));
            // against a rigid wall: E / (1 - nu^2), E / (2(2 - nu)(1 + nu))
            let (e_star, g) = if wall {
                (
                    e_mod / (1.0 - nu * nu),
                    e_mod / (2.0 * (2.0 - nu) * (1.0 + nu)),
                )
            } else {
                (
                    e_mod / (2.0 * (1.0 - nu * nu)),
                    e_mod / (4.0 * (2.0 - nu) * (1.0 + nu)),
                )
            };
            g_star = Some(g);
            Stiffness::Hertz { e_star }
        }
        (Some(_), Some(e)) => {
            return Err(cx.err(
                e.span(),
                &f("youngs_modulus"),
                "give k_r or youngs_modulus, not both",
            ));
        }
        (None, None) => match pair.and_then(|p| p.e_star) {
            Some(e_star) if beta == 1.5 => Stiffness::Hertz { e_star },
            _ => {
                return Err(cx.err(
                    l.span(),
                    &f("k_r"),
                    "missing: give k_r (or youngs_modulus and poisson_ratio, here or in [[materials]])",
                ));
            }
        },
    };
    let repulsive_only = r.repulsive_only.unwrap_or(false);
    let given: Vec<(&str, &S<f64>)> = [
        ("k_v", &r.k_v),
        ("gamma_n", &r.gamma_n),
        ("restitution", &r.restitution),
        ("damping_ratio", &r.damping_ratio),
    ]
    .into_iter()
    .filter_map(|(n, v)| v.as_ref().map(|v| (n, v)))
    .collect();
    let pair_e = pair.and_then(|p| p.restitution);
    let mut e_used = None;
    let damping = match (given.as_slice(), pair_e) {
        ([], None) => Damping::None,
        ([], Some(e)) => {
            e_used = Some(e);
            restitution_damping(
                cx,
                l,
                field,
                kind,
                &mut alpha,
                beta,
                e,
                liggghts,
                repulsive_only,
                v_ref,
            )?
        }
        ([(name, v)], _) => {
            let fld = f(name);
            match *name {
                "k_v" => Damping::Viscous(cx.non_negative(v, &fld)?),
                "gamma_n" => Damping::MassScaled(cx.non_negative(v, &fld)?),
                "restitution" => {
                    let e = restitution(cx, v, &fld)?;
                    e_used = Some(e);
                    restitution_damping(
                        cx,
                        l,
                        field,
                        kind,
                        &mut alpha,
                        beta,
                        e,
                        liggghts,
                        repulsive_only,
                        v_ref,
                    )?
                }
                _ => {
                    let x = *v.get_ref();
                    if kind != "linear" {
                        return Err(cx.err(
                            v.span(),
                            &fld,
                            "a damping ratio is defined for the linear law; give restitution",
                        ));
                    }
                    if !(0.0..1.0).contains(&x) {
                        return Err(cx.err(
                            v.span(),
                            &fld,
                            format!("must lie in [0, 1) (under-damped), got {x}"),
                        ));
                    }
                    Damping::Ratio(x)
                }
            }
        }
        ([_, (name, v), ..], _) => {
            return Err(cx.err(
                v.span(),
                &f(name),
                "give one of k_v, gamma_n, restitution, damping_ratio",
            ));
        }
    };
    let normal = NormalLaw {
        stiffness,
        alpha,
        beta,
        damping,
        repulsive_only,
    };

    // friction
    let friction = match (&r.friction, pair.and_then(|p| p.friction)) {
        (Some(m), _) => Some(cx.non_negative(m, &f("friction"))?),
        (None, m) => m,
    };
    let mut tangential = TangentialLaw::NONE;
    let tmodel = match &r.tangential {
        Some(t) => Some(cx.choice(t, &f("tangential"), &["linear", "mindlin", "none"])?),
        None => None,
    };
    let wants_friction = friction.is_some_and(|m| m > 0.0) && tmodel != Some("none");
    if !wants_friction {
        for (name, v) in [("k_t", &r.k_t), ("gamma_t", &r.gamma_t)] {
            cx.absent(v, &f(name), "a tangential spring needs friction > 0")?;
        }
    } else {
        let mu = friction.unwrap_or(0.0);
        let model = match tmodel {
            Some("linear") => "linear",
            Some("mindlin") => "mindlin",
            _ if matches!(stiffness, Stiffness::Hertz { .. }) => "mindlin",
            _ => "linear",
        };
        tangential.friction = mu;
        tangential.model = if model == "linear" {
            let k_t = match (&r.k_t, stiffness) {
                (Some(k), _) => cx.positive(k, &f("k_t"))?,
                // LAMMPS gran/hooke/history's default (Kt = NULL)
                (None, Stiffness::Constant(k)) if beta == 1.0 => 2.0 / 7.0 * k,
                (None, _) => {
                    return Err(cx.err(
                        l.span(),
                        &f("k_t"),
                        "a linear tangential spring on a nonlinear law needs k_t (N/m)",
                    ));
                }
            };
            TangentialModel::Linear { k_t }
        } else {
            cx.absent(
                &r.k_t,
                &f("k_t"),
                "the Mindlin stiffness is 8 G* sqrt(R* xi): from the moduli",
            )?;
            let Some(g) = g_star else {
                return Err(cx.err(
                    l.span(),
                    &f("tangential"),
                    "Mindlin's stiffness needs the moduli: youngs_modulus and poisson_ratio (here or in [[materials]])",
                ));
            };
            TangentialModel::Mindlin { g_star: g }
        };
        tangential.damping = match (&r.gamma_t, e_used) {
            (Some(g), _) => TangentialDamping::MassScaled(cx.non_negative(g, &f("gamma_t"))?),
            // LIGGGHTS: gamma_t = 2 sqrt(5/6) |beta| sqrt(S_t m*), S_t = k_t
            (None, Some(e)) if liggghts => {
                TangentialDamping::Sqrt(2.0 * (5.0_f64 / 6.0).sqrt() * liggghts_beta(e).abs())
            }
            _ => TangentialDamping::None,
        };
        tangential.lever = match &r.lever {
            Some(v) => match cx.choice(v, &f("lever"), &["radius", "contact-point"])? {
                "radius" => Lever::Radius,
                _ => Lever::ContactPoint,
            },
            None if liggghts => Lever::ContactPoint,
            None => Lever::Radius,
        };
        tangential.keep_open_history = match &r.history {
            Some(v) => {
                cx.choice(
                    v,
                    &f("history"),
                    &["reset-on-separation", "keep-while-listed"],
                )? == "keep-while-listed"
            }
            None => liggghts,
        };
        tangential.slip = match &r.slip {
            Some(v) => match cx.choice(v, &f("slip"), &["lammps", "liggghts"])? {
                "lammps" => SlipRule::Lammps,
                _ => SlipRule::Liggghts,
            },
            None if liggghts => SlipRule::Liggghts,
            None => SlipRule::Lammps,
        };
    }
    if !wants_friction {
        for (name, v) in [
            ("lever", &r.lever),
            ("slip", &r.slip),
            ("history", &r.history),
        ] {
            cx.absent(v, &f(name), "goes with a tangential spring (friction > 0)")?;
        }
    }

    // rolling resistance
    let mu_r = match (&r.rolling_friction, pair.and_then(|p| p.rolling_friction)) {
        (Some(m), _) => Some(cx.non_negative(m, &f("rolling_friction"))?),
        (None, m) => m,
    };
    let rolling = match &r.rolling {
        None => {
            for (name, v) in [("k_roll", &r.k_roll), ("gamma_roll", &r.gamma_roll)] {
                cx.absent(v, &f(name), "goes with rolling = \"sds\"")?;
            }
            if r.rolling_friction.is_some() {
                return Err(cx.err(
                    r.rolling_friction.as_ref().map_or(l.span(), |v| v.span()),
                    &f("rolling"),
                    "rolling_friction needs a rolling model: rolling = \"sds\" or \"constant-torque\"",
                ));
            }
            RollingLaw::None
        }
        Some(m) => {
            let mu = mu_r.unwrap_or(0.0);
            match cx.choice(m, &f("rolling"), &["sds", "constant-torque", "none"])? {
                "sds" => {
                    let Some(k) = &r.k_roll else {
                        return Err(cx.err(
                            m.span(),
                            &f("k_roll"),
                            "rolling = \"sds\" needs k_roll (N/m)",
                        ));
                    };
                    RollingLaw::Sds {
                        k: cx.positive(k, &f("k_roll"))?,
                        gamma: match &r.gamma_roll {
                            Some(g) => cx.non_negative(g, &f("gamma_roll"))?,
                            None => 0.0,
                        },
                        mu,
                    }
                }
                "constant-torque" => {
                    for (name, v) in [("k_roll", &r.k_roll), ("gamma_roll", &r.gamma_roll)] {
                        cx.absent(v, &f(name), "goes with rolling = \"sds\"")?;
                    }
                    RollingLaw::ConstantTorque { mu }
                }
                _ => RollingLaw::None,
            }
        }
    };

    // twisting resistance
    let twisting = match &r.twisting {
        None => {
            for (name, v) in [
                ("k_twist", &r.k_twist),
                ("gamma_twist", &r.gamma_twist),
                ("twisting_friction", &r.twisting_friction),
            ] {
                cx.absent(v, &f(name), "goes with twisting = \"sds\"")?;
            }
            TwistingLaw::None
        }
        Some(m) => match cx.choice(m, &f("twisting"), &["sds", "marshall", "none"])? {
            "sds" => {
                let (Some(k), Some(mu)) = (&r.k_twist, &r.twisting_friction) else {
                    return Err(cx.err(
                        m.span(),
                        &f("k_twist"),
                        "twisting = \"sds\" needs k_twist (N m/rad) and twisting_friction (m)",
                    ));
                };
                TwistingLaw::Sds {
                    k: cx.positive(k, &f("k_twist"))?,
                    gamma: match &r.gamma_twist {
                        Some(g) => cx.non_negative(g, &f("gamma_twist"))?,
                        None => 0.0,
                    },
                    mu: cx.non_negative(mu, &f("twisting_friction"))?,
                }
            }
            "marshall" => {
                if !tangential.is_active() {
                    return Err(cx.err(
                        m.span(),
                        &f("twisting"),
                        "Marshall's twisting follows the tangential law: needs friction > 0",
                    ));
                }
                TwistingLaw::Marshall
            }
            _ => TwistingLaw::None,
        },
    };
    if r.restitution_speed.is_some() && !matches!(damping, Damping::Restitution { .. }) {
        warnings.push(format!(
            "{field}.restitution_speed is unused: the restitution of this law does not depend on the speed"
        ));
    }
    Ok(ContactLaw {
        normal,
        tangential,
        rolling,
        twisting,
    })
}

/// The normal damping that gives restitution `e`: the linear law's damping
/// ratio; for Hertz, the ξ^{1/4} dashpot (Tsuji; `α` is set to 1/4) with
/// its coefficient matched to `e` exactly, or LIGGGHTS's formula; else the
/// damping matched to `e` at the impact speed.
#[allow(clippy::too_many_arguments)]
fn restitution_damping(
    cx: &Cx,
    l: &S<RawLaw>,
    field: &str,
    kind: &str,
    alpha: &mut f64,
    beta: f64,
    e: f64,
    liggghts: bool,
    repulsive_only: bool,
    v_ref: f64,
) -> R<Damping> {
    let r = l.get_ref();
    if kind == "linear" && !repulsive_only {
        return Ok(Damping::Ratio(damping_ratio_from_restitution(e)));
    }
    if kind == "hertz" {
        *alpha = 0.25;
        if liggghts {
            return Ok(Damping::Sqrt(5.0_f64.sqrt() * liggghts_beta(e).abs()));
        }
    }
    let gamma = restitution_coefficient(*alpha, beta, e, repulsive_only).ok_or_else(|| {
        cx.err(
            l.span(),
            &format!("{field}.restitution"),
            format!("no damping of this law gives restitution {e}"),
        )
    })?;
    // speed-independent when beta - alpha = (beta + 1)/2 (linear; Hertz with alpha = 1/4)
    if (beta - *alpha - (beta + 1.0) / 2.0).abs() < 1e-12 {
        return Ok(Damping::Sqrt(gamma));
    }
    let v = match &r.restitution_speed {
        Some(v) => cx.positive(v, &format!("{field}.restitution_speed"))?,
        None => v_ref,
    };
    Ok(Damping::Restitution { gamma, v_ref: v })
}
