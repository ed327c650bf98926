//! Size distributions of a random source and of an inserter. A random
//! source draws its radii first, as a list, and then places them (largest
//! first); an inserter draws each particle's radius once and then tries
//! positions for it; so the placement's rejections cannot bias the sizes
//! toward small grains.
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
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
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
        (0..n).map(|_| self.draw_one(uni, mass)).collect()
    }

    /// One radius drawn from `uni` (see [`Self::draw`]).
    pub fn draw_one(
        &self,
        uni: &mut impl FnMut() -> f64,
        mass: &impl Fn(f64) -> f64,
    ) -> Option<f64> {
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
        Some(match self {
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
        })
    }

    /// The mean of `g(r)` over the distribution (`mass` weighs the
    /// mass-weighted kinds, as in [`Self::draw`]): a sum for listed radii,
    /// otherwise the composite Simpson rule on 20 000 intervals of the
    /// truncated density (relative error below 1e-12 for these smooth
    /// densities). Used for the mean mass of an inserter's grains
    /// (`mass_rate`, `mass`).
    pub fn mean_of(&self, g: &impl Fn(f64) -> f64, mass: &impl Fn(f64) -> f64) -> f64 {
        let pdf: Box<dyn Fn(f64) -> f64 + '_> = match self {
            Self::Uniform { .. } => Box::new(|_| 1.0),
            Self::UniformMass { .. } => Box::new(|r| 1.0 / mass(r)),
            Self::Normal { mean, std, .. } => {
                Box::new(move |r| (-0.5 * ((r - mean) / std).powi(2)).exp())
            }
            Self::LogNormal { median, sigma, .. } => {
                Box::new(move |r| (-0.5 * ((r / median).ln() / sigma).powi(2)).exp() / r)
            }
            Self::Discrete { radii, cumulative } => {
                let mut prev = 0.0;
                return radii
                    .iter()
                    .zip(cumulative)
                    .map(|(&r, &c)| {
                        let w = c - prev;
                        prev = c;
                        w * g(r)
                    })
                    .sum();
            }
        };
        let (lo, hi) = self.bounds();
        if hi <= lo {
            return g(lo);
        }
        let n = 20_000;
        let h = (hi - lo) / n as f64;
        let (mut num, mut den) = (0.0, 0.0);
        for k in 0..=n {
            let r = if k == n { hi } else { lo + k as f64 * h };
            let w = if k == 0 || k == n {
                1.0
            } else if k % 2 == 1 {
                4.0
            } else {
                2.0
            };
            let p = pdf(r);
            num += w * p * g(r);
            den += w * p;
        }
        num / den
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `mean_of` against closed forms: uniform moments, the truncated
    /// normal's variance (±3σ: σ² (1 − 6 φ(3)/(2Φ(3) − 1))), the
    /// log-normal's mean (untruncated to ±8σ: median e^{σ²/2}), the
    /// uniform-mass mean mass ((hi − lo) / ∫ r⁻³ dr for m = r³) and listed
    /// radii.
    #[test]
    fn means_match_closed_forms() {
        let one = |_: f64| 1.0;
        let u = SizeDistribution::Uniform { lo: 1.0, hi: 3.0 };
        assert!((u.mean_of(&|r| r * r * r, &one) - 10.0).abs() < 1e-12);
        let n = SizeDistribution::Normal {
            mean: 2.0,
            std: 0.1,
            lo: 1.7,
            hi: 2.3,
        };
        let phi3 = (-4.5f64).exp() / (2.0 * std::f64::consts::PI).sqrt();
        let var = 0.01 * (1.0 - 6.0 * phi3 / 0.997_300_203_936_739_8);
        assert!((n.mean_of(&|r| r, &one) - 2.0).abs() < 1e-12);
        let got = n.mean_of(&|r| (r - 2.0) * (r - 2.0), &one);
        assert!((got / var - 1.0).abs() < 1e-10, "{got} {var}");
        let (median, sigma) = (1e-3, 0.25);
        let l = SizeDistribution::LogNormal {
            median,
            sigma,
            lo: median * (-8.0 * sigma).exp(),
            hi: median * (8.0 * sigma).exp(),
        };
        let want = median * (sigma * sigma / 2.0).exp();
        assert!((l.mean_of(&|r| r, &one) / want - 1.0).abs() < 1e-10);
        let m = SizeDistribution::UniformMass { lo: 1.0, hi: 2.0 };
        let cube = |r: f64| r * r * r;
        // ∫₁² r⁻³ dr = 3/8
        assert!((m.mean_of(&cube, &cube) - 1.0 / 0.375).abs() < 1e-10);
        let d = SizeDistribution::discrete(&[1.0, 2.0], &[3.0, 1.0]);
        assert!((d.mean_of(&|r| r, &one) - 1.25).abs() < 1e-15);
    }
}
