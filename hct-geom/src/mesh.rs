//! Triangle meshes from STL files (binary and ASCII), for robot collision geometry.

use std::path::Path;

use nalgebra::Point3;

use crate::error::{HctError, Result};

/// A triangle mesh: vertices and index triples.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TriMesh {
    /// Vertex positions, each once (identical STL corners are welded).
    pub vertices: Vec<Point3<f64>>,
    /// Triangles as indices into `vertices`.
    pub triangles: Vec<[u32; 3]>,
}

impl TriMesh {
    /// Reads an STL file. Errors when it cannot be read or parsed, or holds no triangle.
    pub fn from_stl_file(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| HctError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::from_stl_bytes(&bytes, &path.display().to_string())
    }

    /// Parses STL from memory; `what` names the source in errors.
    ///
    /// A buffer whose length is exactly `84 + 50 n` for the triangle count `n` in its header is
    /// binary (many binary files begin with "solid" too); otherwise it must be ASCII STL.
    ///
    /// Kept, measured against stl_io 0.8 (issue 18, 2026-12-25): the 23 MotionBenchMaker
    /// meshes (4.8 MB, 96 115 triangles) parse in 11–15 ms here (welded) and 12.4–12.6 ms with
    /// stl_io (indexed), so neither is faster; but stl_io's errors do not say where or what:
    /// "failed to fill whole buffer" for a truncated binary file, for a file that is not STL
    /// and for an empty one (here: the size mismatch, or no `solid`), "invalid float
    /// literal" for `vertex 1 0 zero` (here: its line and text).
    pub fn from_stl_bytes(bytes: &[u8], what: &str) -> Result<Self> {
        let mesh = if bytes.len() >= 84 && {
            let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
            n.checked_mul(50).and_then(|b| b.checked_add(84)) == Some(bytes.len())
        } {
            parse_binary(bytes)
        } else {
            parse_ascii(bytes, what)?
        };
        let mesh = weld(mesh);
        if mesh.triangles.is_empty() {
            return Err(HctError::Parse {
                what: what.to_owned(),
                reason: "STL holds no triangle".to_owned(),
            });
        }
        if mesh
            .vertices
            .iter()
            .any(|v| !v.coords.iter().all(|c| c.is_finite()))
        {
            return Err(HctError::NonFinite { what: "STL vertex" });
        }
        Ok(mesh)
    }

    /// Scales every vertex component-wise.
    pub fn scale(&mut self, s: &nalgebra::Vector3<f64>) {
        for v in &mut self.vertices {
            v.coords.component_mul_assign(s);
        }
    }
}

/// Merges bit-identical vertices (STL stores each triangle's corners separately), keeping
/// first-seen order, so the mesh is indexed and each vertex appears once.
fn weld(mesh: TriMesh) -> TriMesh {
    let mut index: std::collections::HashMap<[u64; 3], u32> =
        std::collections::HashMap::with_capacity(mesh.vertices.len() / 4);
    let mut vertices = Vec::new();
    let mut remap = Vec::with_capacity(mesh.vertices.len());
    for v in &mesh.vertices {
        let key = [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()];
        let id = *index.entry(key).or_insert_with(|| {
            vertices.push(*v);
            (vertices.len() - 1) as u32
        });
        remap.push(id);
    }
    let triangles = mesh
        .triangles
        .iter()
        .map(|t| t.map(|i| remap[i as usize]))
        .collect();
    TriMesh {
        vertices,
        triangles,
    }
}

fn parse_binary(bytes: &[u8]) -> TriMesh {
    let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
    let mut mesh = TriMesh {
        vertices: Vec::with_capacity(3 * n),
        triangles: Vec::with_capacity(n),
    };
    let f =
        |b: &[u8], o: usize| f64::from(f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]));
    for t in 0..n {
        let rec = &bytes[84 + 50 * t..84 + 50 * (t + 1)];
        let base = mesh.vertices.len() as u32;
        for k in 0..3 {
            let o = 12 + 12 * k;
            mesh.vertices
                .push(Point3::new(f(rec, o), f(rec, o + 4), f(rec, o + 8)));
        }
        mesh.triangles.push([base, base + 1, base + 2]);
    }
    mesh
}

fn parse_ascii(bytes: &[u8], what: &str) -> Result<TriMesh> {
    let text = std::str::from_utf8(bytes).map_err(|_| HctError::Parse {
        what: what.to_owned(),
        reason: "neither binary STL (size mismatch) nor UTF-8 ASCII STL".to_owned(),
    })?;
    if !text.trim_start().starts_with("solid") {
        return Err(HctError::Parse {
            what: what.to_owned(),
            reason: "neither binary STL (size mismatch) nor ASCII STL (no `solid`)".to_owned(),
        });
    }
    let mut mesh = TriMesh::default();
    let mut pending = Vec::with_capacity(3);
    for (line_no, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        if words.next() != Some("vertex") {
            continue;
        }
        let coords: Vec<f64> = words
            .map(str::parse)
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| HctError::Parse {
                what: what.to_owned(),
                reason: format!("line {}: bad vertex `{}`", line_no + 1, line.trim()),
            })?;
        if coords.len() != 3 {
            return Err(HctError::Parse {
                what: what.to_owned(),
                reason: format!("line {}: a vertex needs 3 numbers", line_no + 1),
            });
        }
        pending.push(Point3::new(coords[0], coords[1], coords[2]));
        if pending.len() == 3 {
            let base = mesh.vertices.len() as u32;
            mesh.vertices.append(&mut pending);
            mesh.triangles.push([base, base + 1, base + 2]);
        }
    }
    if !pending.is_empty() {
        return Err(HctError::Parse {
            what: what.to_owned(),
            reason: "vertex count is not a multiple of 3".to_owned(),
        });
    }
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn binary(tris: &[[[f32; 3]; 3]]) -> Vec<u8> {
        let mut b = vec![0u8; 80];
        b[..5].copy_from_slice(b"solid"); // binary files may start with "solid" too
        b.extend_from_slice(&(tris.len() as u32).to_le_bytes());
        for t in tris {
            b.extend_from_slice(&[0u8; 12]);
            for v in t {
                for c in v {
                    b.extend_from_slice(&c.to_le_bytes());
                }
            }
            b.extend_from_slice(&[0u8; 2]);
        }
        b
    }

    #[test]
    fn binary_and_ascii_agree() {
        let tri = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.5]];
        let b = TriMesh::from_stl_bytes(&binary(&[tri]), "b").unwrap();
        let ascii = "solid t\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n   vertex 0 1 0.5\n  endloop\n endfacet\nendsolid t\n";
        let a = TriMesh::from_stl_bytes(ascii.as_bytes(), "a").unwrap();
        assert_eq!(a, b);
        assert_eq!(a.triangles.len(), 1);
        // Two triangles sharing an edge weld to four vertices.
        let t2 = [[0.0, 0.0, 0.0], [0.0, 1.0, 0.5], [-1.0, 0.0, 0.0]];
        let m = TriMesh::from_stl_bytes(&binary(&[tri, t2]), "w").unwrap();
        assert_eq!(m.vertices.len(), 4);
        assert_eq!(m.triangles[1][0], m.triangles[0][0]);
    }

    #[test]
    fn bad_stl_is_an_error() {
        assert!(TriMesh::from_stl_bytes(b"hello", "x").is_err());
        assert!(TriMesh::from_stl_bytes(b"solid x\nvertex 1 2\n", "x").is_err());
        assert!(TriMesh::from_stl_bytes(&binary(&[]), "x").is_err());
        let nan = [[f32::NAN, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        assert!(matches!(
            TriMesh::from_stl_bytes(&binary(&[nan]), "x"),
            Err(HctError::NonFinite { .. })
        ));
        assert!(matches!(
            TriMesh::from_stl_file(Path::new("/nonexistent/x.stl")),
            Err(HctError::Io { .. })
        ));
    }
}
