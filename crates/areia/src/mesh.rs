//! Mesh walls: triangles read from STL (ASCII and binary, through
//! `stl_io`) and Wavefront OBJ (through `tobj`) files, or a polyline in
//! 2D, made into the facets of a wall ([`crate::wall::Shape::Facet`]).

use crate::math::Vector;
use crate::wall::{Shape, Wall};
use std::path::Path;

/// The most facets all the meshes of a simulation may have together (the
/// walls are numbered by `u16` in the contact lists, beside the other
/// analytic walls).
pub const MAX_FACETS: usize = 60_000;

/// A triangle: three vertices (m).
pub type Triangle = [[f64; 3]; 3];

/// The triangles of an STL (`.stl`, ASCII or binary) or OBJ (`.obj`,
/// polygons fanned into triangles) file, in file order. Errors name the
/// file and say what is wrong: an unknown extension, a file that does not
/// parse, an index out of range, a non-finite coordinate, no triangle or
/// more than [`MAX_FACETS`].
pub fn read_triangles(path: &Path) -> Result<Vec<Triangle>, String> {
    let shown = path.display();
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let tris = match ext.as_deref() {
        Some("stl") => read_stl(path)?,
        Some("obj") => read_obj(path)?,
        _ => {
            return Err(format!(
                "{shown}: unknown mesh format (the file must end in .stl or .obj)"
            ));
        }
    };
    if tris.is_empty() {
        return Err(format!("{shown}: no triangles"));
    }
    if let Some(k) = tris
        .iter()
        .position(|t| t.iter().flatten().any(|x| !x.is_finite()))
    {
        return Err(format!("{shown}: triangle {k} has a non-finite coordinate"));
    }
    Ok(tris)
}

fn read_stl(path: &Path) -> Result<Vec<Triangle>, String> {
    let shown = path.display();
    let mut f = std::io::BufReader::new(
        std::fs::File::open(path).map_err(|e| format!("cannot read {shown}: {e}"))?,
    );
    let reader = stl_io::create_stl_reader(&mut f).map_err(|e| format!("{shown}: {e}"))?;
    let mut out = Vec::new();
    for t in reader {
        let t = t.map_err(|e| format!("{shown}: triangle {}: {e}", out.len()))?;
        if out.len() == MAX_FACETS {
            return Err(format!("{shown}: more than {MAX_FACETS} triangles"));
        }
        out.push(t.vertices.map(|v| v.0.map(f64::from)));
    }
    Ok(out)
}

fn read_obj(path: &Path) -> Result<Vec<Triangle>, String> {
    let shown = path.display();
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ..Default::default()
    };
    // materials (.mtl) are not needed: their absence is no error
    let (models, _) = tobj::load_obj(path, &options).map_err(|e| format!("{shown}: {e}"))?;
    let mut out = Vec::new();
    for m in &models {
        let p = &m.mesh.positions;
        let vertex = |i: u32| -> Result<[f64; 3], String> {
            let i = i as usize;
            p.get(3 * i..3 * i + 3)
                .map(|v| [v[0], v[1], v[2]])
                .ok_or_else(|| {
                    format!("{shown}: model {:?}: vertex index {i} out of range", m.name)
                })
        };
        for t in m.mesh.indices.chunks(3) {
            if t.len() < 3 {
                return Err(format!(
                    "{shown}: model {:?}: a face with fewer than 3 vertices",
                    m.name
                ));
            }
            if out.len() == MAX_FACETS {
                return Err(format!("{shown}: more than {MAX_FACETS} triangles"));
            }
            out.push([vertex(t[0])?, vertex(t[1])?, vertex(t[2])?]);
        }
    }
    Ok(out)
}

/// The facets of a mesh wall from triangles (3D) or segments (2D, the
/// first two vertices of each), numbered `mesh`, with `material`. Their
/// common point is the centroid of the vertices. Facets without area (a
/// triangle whose edges are parallel, a segment of no length, within
/// 1e-12 of the mesh's size) are left out; the count left out is returned
/// beside the facets.
pub fn facets<V: Vector>(tris: &[Triangle], mesh: u32, material: u16) -> (Vec<Wall<V>>, usize) {
    let vec = |p: &[f64; 3]| V::from_slice(&p[..V::DIM]).expect("DIM <= 3");
    let used = if V::DIM == 2 { 2 } else { 3 };
    let mut centre = V::ZERO;
    let mut n = 0.0;
    let (mut lo, mut hi) = (V::splat(f64::INFINITY), V::splat(f64::NEG_INFINITY));
    for t in tris {
        for p in &t[..used] {
            let x = vec(p);
            centre += x;
            n += 1.0;
            lo = lo.min(x);
            hi = hi.max(x);
        }
    }
    let centre = centre * (1.0 / n);
    let size = (hi - lo).length();
    let rel = |p: &[f64; 3]| -> [f64; 3] {
        let mut out = [0.0; 3];
        let x = (vec(p) - centre).to_array3();
        out[..V::DIM].copy_from_slice(&x[..V::DIM]);
        out
    };
    let mut out = Vec::with_capacity(tris.len());
    let mut skipped = 0;
    for t in tris {
        let (a, b, c) = (vec(&t[0]), vec(&t[1]), vec(&t[2]));
        let normal = if V::DIM == 2 {
            let d = (b - a).to_array3();
            let l = (d[0] * d[0] + d[1] * d[1]).sqrt();
            if l.is_nan() || l <= 1e-12 * size {
                skipped += 1;
                continue;
            }
            V::from_slice(&[-d[1] / l, d[0] / l]).expect("2D")
        } else {
            let (e1, e2) = ((b - a).to_array3(), (c - a).to_array3());
            let n = [
                e1[1] * e2[2] - e1[2] * e2[1],
                e1[2] * e2[0] - e1[0] * e2[2],
                e1[0] * e2[1] - e1[1] * e2[0],
            ];
            let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            if l.is_nan() || l <= 1e-12 * size * size {
                skipped += 1;
                continue;
            }
            V::from_slice(&[n[0] / l, n[1] / l, n[2] / l]).expect("3D")
        };
        let mut w = Wall::new(centre, normal).expect("a unit normal");
        w.material = material;
        w.shape = Shape::Facet {
            a: rel(&t[0]),
            b: rel(&t[1]),
            c: if V::DIM == 2 { [0.0; 3] } else { rel(&t[2]) },
            mesh,
        };
        out.push(w);
    }
    (out, skipped)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DVec2, DVec3};

    #[test]
    fn facets_share_the_centroid_and_keep_their_vertices() {
        let tris = [
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            [[1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
            // degenerate: left out
            [[0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [2.0, 2.0, 0.0]],
        ];
        let (f, skipped) = facets::<DVec3>(&tris, 3, 1);
        assert_eq!((f.len(), skipped), (2, 1));
        assert!(
            f.iter()
                .all(|w| w.point == f[0].point && w.mesh() == Some(3))
        );
        assert_eq!(f[0].normal, DVec3::Z);
        let [a, b, c] = f[1].facet_vertices();
        assert!((a - DVec3::X).length() < 1e-15);
        assert!((b - DVec3::new(1.0, 1.0, 0.0)).length() < 1e-15);
        assert!((c - DVec3::Y).length() < 1e-15);
        assert!(f.iter().all(|w| w.check().is_ok()));
        // a polyline's segments in 2D
        let seg = [[[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0; 3]]];
        let (s, _) = facets::<DVec2>(&seg, 0, 1);
        assert_eq!(s[0].normal, DVec2::Y);
        assert!((s[0].distance(DVec2::new(1.0, -0.5)) - 0.5).abs() < 1e-15);
        assert!((s[0].distance(DVec2::new(3.0, 0.0)) - 1.0).abs() < 1e-15);
    }

    #[test]
    fn stl_and_obj_files_give_the_same_triangles() {
        let dir = std::env::temp_dir().join(format!("areia-mesh-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let stl = dir.join("quad.stl");
        std::fs::write(
            &stl,
            "solid q\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 1 1 0\nendloop\nendfacet\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 1 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid q\n",
        )
        .unwrap();
        let obj = dir.join("quad.obj");
        std::fs::write(&obj, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n").unwrap();
        let a = read_triangles(&stl).unwrap();
        let b = read_triangles(&obj).unwrap();
        assert_eq!(a, b);
        // a binary STL of the same triangles
        let bin = dir.join("quad_bin.stl");
        let mut bytes = vec![0u8; 80];
        bytes.extend(2u32.to_le_bytes());
        for t in &a {
            bytes.extend([0.0f32, 0.0, 1.0].iter().flat_map(|x| x.to_le_bytes()));
            for v in t {
                bytes.extend(v.iter().flat_map(|&x| (x as f32).to_le_bytes()));
            }
            bytes.extend([0u8, 0]);
        }
        std::fs::write(&bin, &bytes).unwrap();
        assert_eq!(read_triangles(&bin).unwrap(), a);
        // refusals name the file
        let bad = dir.join("quad.ply");
        std::fs::write(&bad, "ply").unwrap();
        assert!(
            read_triangles(&bad)
                .unwrap_err()
                .contains("quad.ply: unknown mesh format")
        );
        let junk = dir.join("junk.stl");
        std::fs::write(&junk, [7u8; 30]).unwrap();
        assert!(
            read_triangles(&junk)
                .unwrap_err()
                .starts_with(&junk.display().to_string())
        );
        let range = dir.join("range.obj");
        std::fs::write(&range, "v 0 0 0\nv 1 0 0\nf 1 2 9\n").unwrap();
        let e = read_triangles(&range).unwrap_err();
        assert!(e.contains("range.obj"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
