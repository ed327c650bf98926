//! Size distributions of a random source: the radii are drawn first, as a
//! list, and then placed (largest first), so that the placement's
//! rejections cannot bias the sizes toward small grains.
//!
//! - `uniform` (number-weighted): pdf ∝ 1 on `radius_range`.
//! - `uniform-mass`: the mass is spread evenly over `radius_range`, i.e. the
//!   number pdf ∝ 1/m(r) (r⁻³ for spheres of one density), drawn by
//!   rejection with acceptance m(r_min)/m(r) for any mass model.
//! - `normal`: mean `radius_mean`, standard deviation `radius_std`, truncated
//!   to `radius_range` (default mean ± 3 std, which must stay positive).
//! - `lognormal`: ln r normal with median `radius_median` and standard
//!   deviation `radius_sigma`, truncated to `radius_range` (default
//!   median·e^(±3 sigma)).
//! - `discrete`: `radii` with `fractions`, by number (default) or, with
//!   `fractions_by = "mass"`, by mass (number fraction ∝ fraction / m(r)).

/// A size distribution (radii in m).
#[derive(Clone, Debug, PartialEq)]
pub enum SizeDistribution {
    /// Number-weighted uniform on `[lo, hi]`.
    Uniform {
        /// Smallest radius.
        lo: f64,
        /// Largest radius.
        hi: f64,
    },
    /// Mass-weighted uniform on `[lo, hi]`.
    UniformMass {
        /// Smallest radius.
        lo: f64,
        /// Largest radius.
        hi: f64,
    },
    /// Gaussian truncated to `[lo, hi]`.
    Normal {
        /// Mean (m).
        mean: f64,
        /// Standard deviation (m).
        std: f64,
        /// Smallest radius.
        lo: f64,
        /// Largest radius.
        hi: f64,
    },
    /// Log-normal truncated to `[lo, hi]`.
    LogNormal {
        /// Median (m): e^μ.
        median: f64,
        /// Standard deviation of ln r.
        sigma: f64,
        /// Smallest radius.
        lo: f64,
        /// Largest radius.
        hi: f64,
    },
    /// Listed radii with number fractions (normalised, cumulative).
    Discrete {
        /// The radii.
        radii: Vec<f64>,
        /// Cumulative number fractions, the last 1.
        cumulative: Vec<f64>,
    },
}

/// Most draws a truncated distribution may reject per radius before its
/// range is declared to hold almost none of it.
pub const MAX_REJECTIONS: usize = 1_000_000;

impl SizeDistribution {
    /// Listed radii drawn with probabilities ∝ `numbers` (non-negative,
    /// not all zero, one per radius).
    pub fn discrete(radii: &[f64], numbers: &[f64]) -> Self {
        let total: f64 = numbers.iter().sum();
        let mut acc = 0.0;
        let mut cumulative: Vec<f64> = numbers
            .iter()
            .map(|w| {
                acc += w / total;
                acc
            })
            .collect();
        if let Some(last) = cumulative.last_mut() {
            *last = 1.0;
        }
        Self::Discrete {
            radii: radii.to_vec(),
            cumulative,
        }
    }

    /// Smallest and largest radius it can give.
    pub fn bounds(&self) -> (f64, f64) {
        match self {
            Self::Uniform { lo, hi }
            | Self::UniformMass { lo, hi }
            | Self::Normal { lo, hi, .. }
            | Self::LogNormal { lo, hi, .. } => (*lo, *hi),
            Self::Discrete { radii, .. } => (
                radii.iter().copied().fold(f64::INFINITY, f64::min),
                radii.iter().copied().fold(0.0, f64::max),
            ),
        }
    }

    /// `n` radii drawn from `uni` (uniform on [0, 1)); `mass(r)` weighs the
    /// mass-weighted kinds. `None` when a truncated distribution rejects
    /// [`MAX_REJECTIONS`] draws in a row.
    pub fn draw(
        &self,
        n: usize,
        uni: &mut impl FnMut() -> f64,
        mass: &impl Fn(f64) -> f64,
    ) -> Option<Vec<f64>> {
        let mut out = Vec::with_capacity(n);
        let gauss = |uni: &mut dyn FnMut() -> f64| {
            // Box–Muller; 1 − u lies in (0, 1]
            let (u1, u2) = (1.0 - uni(), uni());
            (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        };
        // a draw repeated until `accept`, at most MAX_REJECTIONS times
        let until = |uni: &mut dyn FnMut() -> f64,
                     draw: &dyn Fn(&mut dyn FnMut() -> f64) -> f64,
                     accept: &dyn Fn(f64, &mut dyn FnMut() -> f64) -> bool| {
            for _ in 0..=MAX_REJECTIONS {
                let r = draw(uni);
                if accept(r, uni) {
                    return Some(r);
                }
            }
            None
        };
        for _ in 0..n {
            let r = match self {
                Self::Uniform { lo, hi } => lo + (hi - lo) * uni(),
                Self::UniformMass { lo, hi } => {
                    let m_lo = mass(*lo);
                    until(uni, &|u| lo + (hi - lo) * u(), &|r, u| {
                        u() * mass(r) <= m_lo
                    })?
                }
                Self::Normal { mean, std, lo, hi } => {
                    until(uni, &|u| mean + std * gauss(u), &|r, _| {
                        (*lo..=*hi).contains(&r)
                    })?
                }
                Self::LogNormal {
                    median,
                    sigma,
                    lo,
                    hi,
                } => until(uni, &|u| median * (sigma * gauss(u)).exp(), &|r, _| {
                    (*lo..=*hi).contains(&r)
                })?,
                Self::Discrete { radii, cumulative } => {
                    let u = uni();
                    radii[cumulative.partition_point(|&c| c <= u).min(radii.len() - 1)]
                }
            };
            out.push(r);
        }
        Some(out)
    }
}
