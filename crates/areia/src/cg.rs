//! Coarse-grained continuum fields on a grid: density, solid fraction,
//! velocity, granular temperature and the stress tensor, smoothed with a
//! Lucy or Gaussian kernel of chosen width (the method of MercuryCG:
//! Goldhirsch 2010, Weinhart et al. 2012, 2016).
//!
//! With `φ` the kernel (normalised, `∫φ dV = 1`), the mobile particles `i`
//! (mass `m_i`, volume `V_i`, centre `x_i`, velocity `v_i`) and the
//! touching contacts `c` ([`crate::sim::Simulation::contacts`]: force `f`
//! on particle `a`, branch `l = x_a − x_b` from the partner's centre or
//! the foot on a wall), the fields at a point `r` are
//!
//! - density `ρ(r) = Σ_i m_i φ(r − x_i)` (kg/m³; kg/m² in 2D),
//! - solid fraction `ν(r) = Σ_i V_i φ(r − x_i)`,
//! - velocity `V(r) = Σ_i m_i v_i φ(r − x_i) / ρ(r)` (m/s; 0 where ρ = 0),
//! - kinetic stress `σᵏ(r) = Σ_i m_i v'_i ⊗ v'_i φ(r − x_i)`, `v'_i = v_i − V(r)`,
//! - contact stress `σᶜ(r) = Σ_c f ⊗ l ∫₀¹ φ(r − x_b − s l) ds`,
//! - granular temperature `T(r) = tr σᵏ / (D ρ)` (m²/s², D the dimension),
//!
//! the stresses positive in compression (the sign of
//! [`crate::measure::slab_stress`], LAMMPS's pressure tensor and
//! MercuryCG), in Pa (N/m in 2D). The contact stress spreads each force
//! along its branch, so that it satisfies the momentum balance exactly:
//! `∂_b σᶜ_ab = −Σ_i F_ia φ(r − x_i)` away from walls, `F_i` the contact
//! force on particle `i`; in static equilibrium under gravity
//! `∂_b σ_ab = ρ g_a`. The branch integral is a midpoint rule on equal
//! parts no longer than half the grid spacing (its weights sum to one, so
//! the field's integral is the contact virial `Σ_c f ⊗ l` whatever the
//! number of parts).
//!
//! The grid covers the box: along each axis `n = ⌈L / spacing⌉` points at
//! the centres of `n` equal cells. Along a periodic axis the kernel wraps
//! around; elsewhere the part of a kernel outside the box is lost (the
//! fields fall off within one cutoff of a box face that particles touch).

use crate::math::{Dim, Vector};
use crate::sim::Simulation;

/// Parts of a branch per grid spacing in the midpoint rule of the contact
/// stress (each part at most half a spacing long).
const PARTS_PER_H: f64 = 2.0;

/// The smoothing kernel `φ(r)` of [`fields`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Kernel {
    /// Lucy's polynomial `φ = A (1 + 3r/c)(1 − r/c)³` for `r < c`, the
    /// width `c` its cutoff; `A = 5/(π c²)` in 2D, `105/(16 π c³)` in 3D.
    /// Its standard deviation along an axis is `c/√12` in 3D and
    /// `c √(5/56)` in 2D (about 0.29 c: a Lucy kernel of cutoff `c`
    /// smooths about as a Gaussian of width `0.29 c`).
    Lucy,
    /// The Gaussian `φ ∝ exp(−r²/(2w²))`, the width `w` its standard
    /// deviation, cut at `3w` and normalised over the sphere (disc) of
    /// radius `3w`, as MercuryCG does. It jumps by 1.1 % of its peak at
    /// the cutoff, so its grid sums converge more slowly than Lucy's.
    Gaussian,
}

impl Kernel {
    /// The radius beyond which `φ = 0`, for the width `width` (m).
    pub fn cutoff(self, width: f64) -> f64 {
        match self {
            Kernel::Lucy => width,
            Kernel::Gaussian => 3.0 * width,
        }
    }

    /// The normalising factor `A` of `φ(r) = A g(r)` in `dim` dimensions.
    fn norm(self, width: f64, dim: usize) -> f64 {
        use std::f64::consts::PI;
        match (self, dim) {
            (Kernel::Lucy, 2) => 5.0 / (PI * width * width),
            (Kernel::Lucy, _) => 105.0 / (16.0 * PI * width.powi(3)),
            // ∫_{r<3w} exp(−r²/2w²) dA = 2π w² (1 − e^{−9/2})
            (Kernel::Gaussian, 2) => 1.0 / (2.0 * PI * width * width * (1.0 - (-4.5f64).exp())),
            // ∫_{r<3w} exp(−r²/2w²) dV = (2π)^{3/2} w³ (erf(3/√2) − 3√(2/π) e^{−9/2})
            (Kernel::Gaussian, _) => {
                const ERF_3_SQRT2: f64 = 0.997_300_203_936_739_8;
                let inside = ERF_3_SQRT2 - 3.0 * (2.0 / PI).sqrt() * (-4.5f64).exp();
                1.0 / ((2.0 * PI).powf(1.5) * width.powi(3) * inside)
            }
        }
    }

    /// `φ(r)` in `dim` dimensions (1/m², 1/m³) at squared distance `r2`.
    pub fn value(self, width: f64, dim: usize, r2: f64) -> f64 {
        let c = self.cutoff(width);
        if r2 >= c * c {
            return 0.0;
        }
        self.norm(width, dim) * self.shape(width, r2)
    }

    /// The unnormalised `g(r)`, inside the cutoff.
    #[inline]
    fn shape(self, width: f64, r2: f64) -> f64 {
        match self {
            Kernel::Lucy => {
                let x = r2.sqrt() / width;
                let y = 1.0 - x;
                (1.0 + 3.0 * x) * y * y * y
            }
            Kernel::Gaussian => (-0.5 * r2 / (width * width)).exp(),
        }
    }
}

/// What [`fields`] computes and where: the kernel, its width (m; Lucy's
/// cutoff, the Gaussian's standard deviation) and the grid spacing (m, at
/// most; the cells are `L / ⌈L / spacing⌉` along an axis of length `L`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CgSpec {
    /// The kernel.
    pub kernel: Kernel,
    /// Its width (m).
    pub width: f64,
    /// The largest grid spacing (m).
    pub spacing: f64,
}

/// A regular grid of points (VTK image data): point `(i, j, k)` lies at
/// `origin + (i, j, k) ∘ spacing` and is stored at `i + n_x (j + n_y k)`.
/// 2D grids have `n_z = 1` (and a z spacing of 1, for VTK).
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    /// The first point (m).
    pub origin: [f64; 3],
    /// Distances between neighbouring points (m).
    pub spacing: [f64; 3],
    /// Points along each axis.
    pub dims: [usize; 3],
}

impl Grid {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.dims.iter().product()
    }

    /// True when the grid has no point.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The volume (area in 2D) each point stands for (m³; m²).
    pub fn cell_volume(&self, dim: usize) -> f64 {
        self.spacing[..dim].iter().product()
    }
}

/// The grid [`fields`] uses for a box `lo..hi` in `dim` dimensions:
/// `⌈L / spacing⌉` points per axis at cell centres. `None` when an axis has
/// no finite positive length or the spacing is not finite and positive.
pub fn grid_for(lo: [f64; 3], hi: [f64; 3], dim: usize, spacing: f64) -> Option<Grid> {
    if !(spacing.is_finite() && spacing > 0.0) {
        return None;
    }
    let mut g = Grid {
        origin: [0.0; 3],
        spacing: [1.0; 3],
        dims: [1; 3],
    };
    for d in 0..dim {
        let len = hi[d] - lo[d];
        if !(len.is_finite() && len > 0.0) {
            return None;
        }
        let n = (len / spacing).ceil().max(1.0);
        if n > 1e9 {
            return None;
        }
        g.dims[d] = n as usize;
        g.spacing[d] = len / n;
        g.origin[d] = lo[d] + 0.5 * g.spacing[d];
    }
    Some(g)
}

/// The coarse-grained fields of [`fields`], one value per grid point.
#[derive(Clone, Debug, PartialEq)]
pub struct Fields {
    /// Where the values are.
    pub grid: Grid,
    /// Mass density ρ (kg/m³; kg/m² in 2D).
    pub density: Vec<f64>,
    /// Solid fraction ν.
    pub solid_fraction: Vec<f64>,
    /// Velocity V = momentum density / ρ (m/s), padded to 3; 0 where ρ = 0.
    pub velocity: Vec<[f64; 3]>,
    /// Granular temperature T = tr σᵏ / (D ρ) (m²/s²); 0 where ρ = 0.
    pub temperature: Vec<f64>,
    /// Contact stress σᶜ (Pa; N/m in 2D), row `a`, column `b`, padded to 3 × 3.
    pub contact: Vec<[[f64; 3]; 3]>,
    /// Kinetic stress σᵏ (Pa; N/m in 2D), padded to 3 × 3.
    pub kinetic: Vec<[[f64; 3]; 3]>,
}

impl Fields {
    /// The total stress `σᶜ + σᵏ` at point `k`.
    pub fn stress(&self, k: usize) -> [[f64; 3]; 3] {
        std::array::from_fn(|a| {
            std::array::from_fn(|b| self.contact[k][a][b] + self.kinetic[k][a][b])
        })
    }
}

/// Calls `f(point, φ)` for every grid point within the kernel's cutoff of
/// `x`, wrapping along periodic axes.
struct Splat<'a> {
    grid: &'a Grid,
    kernel: Kernel,
    width: f64,
    norm: f64,
    cutoff: f64,
    dim: usize,
    periodic: [bool; 3],
}

impl Splat<'_> {
    fn each(&self, x: [f64; 3], mut f: impl FnMut(usize, f64)) {
        let g = self.grid;
        let mut range = [(0i64, 0i64); 3];
        for d in 0..self.dim {
            let lo = ((x[d] - self.cutoff - g.origin[d]) / g.spacing[d]).ceil();
            let hi = ((x[d] + self.cutoff - g.origin[d]) / g.spacing[d]).floor();
            let n = g.dims[d] as f64;
            let (mut lo, mut hi) = (lo, hi);
            if self.periodic[d] {
                // at most one full period (a kernel wider than the box
                // would count a point twice)
                if hi - lo + 1.0 > n {
                    hi = lo + n - 1.0;
                }
            } else {
                lo = lo.max(0.0);
                hi = hi.min(n - 1.0);
            }
            if lo.is_nan() || hi.is_nan() || lo > hi {
                return;
            }
            range[d] = (lo as i64, hi as i64);
        }
        let c2 = self.cutoff * self.cutoff;
        let wrap = |d: usize, i: i64| -> usize { i.rem_euclid(g.dims[d] as i64) as usize };
        for k in range[2].0..=range[2].1 {
            let dz = if self.dim == 3 {
                g.origin[2] + k as f64 * g.spacing[2] - x[2]
            } else {
                0.0
            };
            let kz = wrap(2, k);
            for j in range[1].0..=range[1].1 {
                let dy = g.origin[1] + j as f64 * g.spacing[1] - x[1];
                let r2yz = dy * dy + dz * dz;
                if r2yz >= c2 {
                    continue;
                }
                let row = g.dims[0] * (wrap(1, j) + g.dims[1] * kz);
                for i in range[0].0..=range[0].1 {
                    let dx = g.origin[0] + i as f64 * g.spacing[0] - x[0];
                    let r2 = dx * dx + r2yz;
                    if r2 < c2 {
                        f(
                            row + wrap(0, i),
                            self.norm * self.kernel.shape(self.width, r2),
                        );
                    }
                }
            }
        }
    }
}

/// The coarse-grained fields of the current state on the grid of
/// [`grid_for`] over the simulation's box (see the module docs). `None`
/// when the spec's width or spacing is not finite and positive.
pub fn fields<D: Dim>(sim: &Simulation<D>, spec: &CgSpec) -> Option<Fields> {
    fields_of(sim.params(), &sim.particles, &sim.contacts(), spec)
}

/// [`fields`] of the particles `p` and their touching `contacts` (slots
/// into `p`) in the box of `prm`, summed in the order given: a decomposed
/// run's rank 0 passes the gathered particles in id order and contacts in
/// id order ([`crate::domain::Rank::gather_contacts`]), so the fields do
/// not depend on the number of processes.
pub fn fields_of<D: Dim>(
    prm: &crate::sim::SimParams<D>,
    p: &crate::particles::Particles<D>,
    contacts: &[crate::sim::ContactForce<D::Vector>],
    spec: &CgSpec,
) -> Option<Fields> {
    if !(spec.width.is_finite() && spec.width > 0.0) {
        return None;
    }
    let dim = D::DIM;
    let grid = grid_for(
        prm.box_min.to_array3(),
        prm.box_max.to_array3(),
        dim,
        spec.spacing,
    )?;
    let n = grid.len();
    let splat = Splat {
        grid: &grid,
        kernel: spec.kernel,
        width: spec.width,
        norm: spec.kernel.norm(spec.width, dim),
        cutoff: spec.kernel.cutoff(spec.width),
        dim,
        periodic: prm.periodic,
    };
    let mut density = vec![0.0; n];
    let mut solid = vec![0.0; n];
    let mut momentum = vec![[0.0; 3]; n];
    let mut mvv = vec![[[0.0; 3]; 3]; n];
    let unit = |r: f64| {
        if dim == 2 {
            std::f64::consts::PI * r * r
        } else {
            4.0 / 3.0 * std::f64::consts::PI * r * r * r
        }
    };
    for i in 0..p.len() {
        if p.inv_mass[i] == 0.0 {
            continue;
        }
        let (m, vol) = (p.mass[i], unit(p.radius[i]));
        let v = p.vel[i].to_array3();
        splat.each(p.pos[i].to_array3(), |k, w| {
            density[k] += m * w;
            solid[k] += vol * w;
            for a in 0..3 {
                momentum[k][a] += m * v[a] * w;
                for b in 0..3 {
                    mvv[k][a][b] += m * v[a] * v[b] * w;
                }
            }
        });
    }
    let mut velocity = vec![[0.0; 3]; n];
    let mut kinetic = vec![[[0.0; 3]; 3]; n];
    let mut temperature = vec![0.0; n];
    for k in 0..n {
        if density[k] > 0.0 {
            let u = momentum[k].map(|q| q / density[k]);
            velocity[k] = u;
            for a in 0..3 {
                for b in 0..3 {
                    kinetic[k][a][b] = mvv[k][a][b] - density[k] * u[a] * u[b];
                }
            }
            let tr: f64 = (0..dim).map(|a| kinetic[k][a][a]).sum();
            temperature[k] = tr / (dim as f64 * density[k]);
        }
    }
    let mut contact = vec![[[0.0; 3]; 3]; n];
    let h = grid.spacing[..dim]
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    for c in contacts {
        let f = c.force.to_array3();
        let l = (c.xa - c.xb).to_array3();
        let xb = c.xb.to_array3();
        let len = (c.xa - c.xb).length();
        let parts = ((PARTS_PER_H * len / h).ceil() as usize).clamp(1, 1024);
        let fl: [[f64; 3]; 3] = std::array::from_fn(|a| std::array::from_fn(|b| f[a] * l[b]));
        for q in 0..parts {
            let s = (q as f64 + 0.5) / parts as f64;
            let x: [f64; 3] = std::array::from_fn(|d| xb[d] + s * l[d]);
            let part = 1.0 / parts as f64;
            splat.each(x, |k, w| {
                for a in 0..3 {
                    for b in 0..3 {
                        contact[k][a][b] += fl[a][b] * w * part;
                    }
                }
            });
        }
    }
    Some(Fields {
        grid,
        density,
        solid_fraction: solid,
        velocity,
        temperature,
        contact,
        kinetic,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The normalisations: `∫φ dV = 1` by a fine radial quadrature (the
    /// trapezoidal rule on 10⁶ intervals, exact to ~1e-12 for these
    /// smooth integrands), in 2D and 3D, for both kernels.
    #[test]
    fn the_kernels_integrate_to_one() {
        for kernel in [Kernel::Lucy, Kernel::Gaussian] {
            for dim in [2, 3] {
                let w = 0.37;
                let c = kernel.cutoff(w);
                let n = 1_000_000;
                let h = c / n as f64;
                let (mut sum, mut second) = (0.0, 0.0);
                for k in 0..=n {
                    let r = k as f64 * h;
                    let shell = if dim == 2 {
                        2.0 * std::f64::consts::PI * r
                    } else {
                        4.0 * std::f64::consts::PI * r * r
                    };
                    let end = if k == 0 || k == n { 0.5 } else { 1.0 };
                    // just inside the cutoff at the last point
                    let phi = kernel.value(w, dim, (r * (1.0 - 1e-15)).powi(2));
                    sum += end * h * shell * phi;
                    second += end * h * shell * phi * r * r;
                }
                assert!((sum - 1.0).abs() < 1e-9, "{kernel:?} {dim}D: {sum}");
                // the per-axis variance <r²>/D the docs state for Lucy
                if kernel == Kernel::Lucy {
                    let var = if dim == 3 {
                        c * c / 12.0
                    } else {
                        c * c * 5.0 / 56.0
                    };
                    let got = second / dim as f64;
                    assert!((got / var - 1.0).abs() < 1e-9, "{dim}D: {got} {var}");
                }
            }
        }
    }

    /// The grid: cell centres, `⌈L/spacing⌉` points, bad specs refused.
    #[test]
    fn the_grid_covers_the_box_at_cell_centres() {
        let g = grid_for([0.0, -1.0, 0.0], [1.0, 1.0, 0.0], 2, 0.3).unwrap();
        assert_eq!(g.dims, [4, 7, 1]);
        assert!((g.spacing[0] - 0.25).abs() < 1e-15);
        assert!((g.origin[0] - 0.125).abs() < 1e-15);
        assert!((g.origin[1] + 1.0 - 1.0 / 7.0).abs() < 1e-15);
        assert!(grid_for([0.0; 3], [1.0; 3], 3, 0.0).is_none());
        assert!(grid_for([0.0; 3], [1.0; 3], 3, f64::NAN).is_none());
        assert!(grid_for([0.0; 3], [1.0, 0.0, 1.0], 3, 0.1).is_none());
    }
}
