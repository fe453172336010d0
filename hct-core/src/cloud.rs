//! Point-cloud preprocessing (Algorithm 1, lines 7–21): voxel filter, pass-through filter,
//! Euclidean clustering with selection of the keypart's cluster, and removal of the robot's
//! own points inside its padded link envelopes.
//!
//! Every function is deterministic: outputs are ordered by voxel key or input index, never by
//! hash-map iteration order.

use std::collections::HashMap;

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{ensure_finite, HctError, Result};
use crate::geometry::Capsule;
use crate::math::floor_i64;

/// Integer voxel coordinates.
type VoxelKey = (i64, i64, i64);

#[inline]
fn voxel_key(p: &Point3<f64>, inv: f64) -> VoxelKey {
    (
        floor_i64(p.x * inv),
        floor_i64(p.y * inv),
        floor_i64(p.z * inv),
    )
}

/// Replaces the points in each cubic voxel of edge `voxel` (metres) by their centroid.
/// Output is sorted by voxel index (x, then y, then z). Errors on a voxel that is not finite
/// and positive, or a non-finite point.
pub fn voxel_filter(points: &[Point3<f64>], voxel: f64) -> Result<Vec<Point3<f64>>> {
    if !(voxel.is_finite() && voxel > 0.0) {
        return Err(HctError::InvalidSetting {
            name: "voxel",
            reason: format!("voxel size must be finite and > 0, got {voxel}"),
        });
    }
    let inv = 1.0 / voxel;
    let mut cells: HashMap<VoxelKey, (Vector3<f64>, u32), FxBuild> =
        HashMap::with_capacity_and_hasher(points.len() / 8 + 1, FxBuild::default());
    for p in points {
        ensure_finite("point cloud", p.coords.as_slice())?;
        let e = cells
            .entry(voxel_key(p, inv))
            .or_insert((Vector3::zeros(), 0));
        e.0 += p.coords;
        e.1 += 1;
    }
    let mut out: Vec<_> = cells.into_iter().collect();
    out.sort_unstable_by_key(|(k, _)| *k);
    Ok(out
        .into_iter()
        .map(|(_, (sum, n))| Point3::from(sum / f64::from(n)))
        .collect())
}

/// A multiply–rotate hasher (the Fx hash of rustc) for voxel indices: a few cycles per key
/// where the default SipHash costs tens. Not collision-resistant against chosen input,
/// which voxel indices of a depth image are not.
#[derive(Debug, Default, Clone, Copy)]
struct FxHasher(u64);

impl std::hash::Hasher for FxHasher {
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }
    fn write_u64(&mut self, w: u64) {
        self.0 = (self.0.rotate_left(5) ^ w).wrapping_mul(0x517c_c1b7_2722_0a95);
    }
    fn write_i64(&mut self, w: i64) {
        self.write_u64(w as u64);
    }
    fn finish(&self) -> u64 {
        self.0
    }
}

type FxBuild = std::hash::BuildHasherDefault<FxHasher>;

/// An axis-aligned box.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Aabb {
    /// Lower corner.
    pub min: Point3<f64>,
    /// Upper corner.
    pub max: Point3<f64>,
}

impl Aabb {
    /// Whether `p` lies inside or on the box.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        (0..3).all(|i| p[i] >= self.min[i] && p[i] <= self.max[i])
    }
}

/// Keeps the points inside `bounds` (the monitored workspace), in input order.
pub fn pass_through(points: &[Point3<f64>], bounds: &Aabb) -> Vec<Point3<f64>> {
    points
        .iter()
        .copied()
        .filter(|p| bounds.contains(p))
        .collect()
}

/// Drops every point inside any of `envelopes` (the robot's padded link capsules at its
/// current joint state), in input order.
pub fn remove_robot(points: &[Point3<f64>], envelopes: &[Capsule]) -> Vec<Point3<f64>> {
    points
        .iter()
        .copied()
        .filter(|p| !envelopes.iter().any(|c| c.contains(p)))
        .collect()
}

/// Euclidean clusters: the connected components of the graph linking points closer than
/// `tolerance`. Clusters smaller than `min_size` are dropped; the rest are returned as index
/// lists, largest first (ties by smallest first index), each sorted ascending.
///
/// A uniform grid of cell `tolerance` restricts each neighbour search to 27 cells. Errors on
/// a tolerance that is not finite and positive, or a non-finite point.
pub fn euclidean_clusters(
    points: &[Point3<f64>],
    tolerance: f64,
    min_size: usize,
) -> Result<Vec<Vec<usize>>> {
    if !(tolerance.is_finite() && tolerance > 0.0) {
        return Err(HctError::InvalidSetting {
            name: "tolerance",
            reason: format!("cluster tolerance must be finite and > 0, got {tolerance}"),
        });
    }
    for p in points {
        ensure_finite("point cloud", p.coords.as_slice())?;
    }
    let inv = 1.0 / tolerance;
    let mut grid = CellGrid::new(points, inv);
    let t2 = tolerance * tolerance;
    let mut label = vec![usize::MAX; points.len()];
    let mut clusters = Vec::new();
    let mut stack = Vec::new();
    let mut found = Vec::new();
    for seed in 0..points.len() {
        if label[seed] != usize::MAX {
            continue;
        }
        let id = clusters.len();
        label[seed] = id;
        grid.take(seed);
        stack.push(seed);
        let mut members = Vec::new();
        while let Some(i) = stack.pop() {
            members.push(i);
            // Only points not yet labelled are still in the grid.
            found.clear();
            grid.for_each_neighbour(&points[i], |j| {
                if (points[j] - points[i]).norm_squared() < t2 {
                    found.push(j);
                }
            });
            for &j in &found {
                label[j] = id;
                grid.take(j);
                stack.push(j);
            }
        }
        members.sort_unstable();
        clusters.push(members);
    }
    clusters.retain(|c| c.len() >= min_size.max(1));
    clusters.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
    Ok(clusters)
}

/// Points bucketed in cubic cells, from which points can be taken out in O(1): each cell is
/// a segment `start[c]..end[c]` of `items`, and a taken point is swapped past its cell's end.
/// Cells are a dense array over the cloud's bounding box when that has at most 8 cells per
/// point (and 2^22 in all); otherwise a hash map assigns dense ids to the occupied cells.
struct CellGrid {
    inv: f64,
    layout: Layout,
    start: Vec<u32>,
    end: Vec<u32>,
    items: Vec<u32>,
    /// Position of each point in `items`.
    pos: Vec<u32>,
    /// Cell of each point.
    cell_of: Vec<u32>,
}

enum Layout {
    Dense {
        origin: (i64, i64, i64),
        dims: (i64, i64, i64),
    },
    Sparse(HashMap<(i64, i64, i64), u32, FxBuild>),
}

impl CellGrid {
    fn new(points: &[Point3<f64>], inv: f64) -> Self {
        let keys: Vec<_> = points.iter().map(|p| voxel_key(p, inv)).collect();
        let lo = keys.iter().fold((i64::MAX, i64::MAX, i64::MAX), |a, k| {
            (a.0.min(k.0), a.1.min(k.1), a.2.min(k.2))
        });
        let hi = keys.iter().fold((i64::MIN, i64::MIN, i64::MIN), |a, k| {
            (a.0.max(k.0), a.1.max(k.1), a.2.max(k.2))
        });
        let span = |a: i64, b: i64| b.checked_sub(a).and_then(|d| d.checked_add(1));
        let dense = match (span(lo.0, hi.0), span(lo.1, hi.1), span(lo.2, hi.2)) {
            (Some(dx), Some(dy), Some(dz)) => {
                let cap = (8 * points.len() as i64).min(1 << 22);
                dx.checked_mul(dy)
                    .and_then(|v| v.checked_mul(dz))
                    .filter(|&n| n > 0 && n <= cap)
                    .map(|_| (dx, dy, dz))
            }
            _ => None,
        };
        let (layout, cell_of): (Layout, Vec<u32>) = match dense {
            Some(dims) => {
                let cells = keys
                    .iter()
                    .map(|k| {
                        (((k.0 - lo.0) * dims.1 + (k.1 - lo.1)) * dims.2 + (k.2 - lo.2)) as u32
                    })
                    .collect();
                (Layout::Dense { origin: lo, dims }, cells)
            }
            None => {
                let mut ids: HashMap<(i64, i64, i64), u32, FxBuild> = HashMap::default();
                let cells = keys
                    .iter()
                    .map(|k| {
                        let n = ids.len() as u32;
                        *ids.entry(*k).or_insert(n)
                    })
                    .collect();
                (Layout::Sparse(ids), cells)
            }
        };
        let n_cells = match &layout {
            Layout::Dense { dims, .. } => (dims.0 * dims.1 * dims.2) as usize,
            Layout::Sparse(ids) => ids.len(),
        };
        let mut start = vec![0u32; n_cells + 1];
        for &c in &cell_of {
            start[c as usize + 1] += 1;
        }
        for c in 0..n_cells {
            start[c + 1] += start[c];
        }
        let mut end = start[..n_cells].to_vec();
        let mut items = vec![0u32; points.len()];
        let mut pos = vec![0u32; points.len()];
        for (i, &c) in cell_of.iter().enumerate() {
            let slot = &mut end[c as usize];
            items[*slot as usize] = i as u32;
            pos[i] = *slot;
            *slot += 1;
        }
        start.truncate(n_cells);
        CellGrid {
            inv,
            layout,
            start,
            end,
            items,
            pos,
            cell_of,
        }
    }

    /// Takes point `i` out of its cell (no-op if already taken).
    fn take(&mut self, i: usize) {
        let c = self.cell_of[i] as usize;
        let p = self.pos[i];
        if p >= self.end[c] {
            return;
        }
        let last = self.end[c] - 1;
        let other = self.items[last as usize];
        self.items.swap(p as usize, last as usize);
        self.pos[other as usize] = p;
        self.pos[i] = last;
        self.end[c] = last;
    }

    /// Calls `f(j)` for every point still in the 27 cells around `p`'s cell.
    fn for_each_neighbour(&self, p: &Point3<f64>, mut f: impl FnMut(usize)) {
        let k = voxel_key(p, self.inv);
        let mut visit = |c: usize| {
            for &j in &self.items[self.start[c] as usize..self.end[c] as usize] {
                f(j as usize);
            }
        };
        match &self.layout {
            Layout::Dense { origin, dims } => {
                let (x, y, z) = (k.0 - origin.0, k.1 - origin.1, k.2 - origin.2);
                for ix in (x - 1).max(0)..=(x + 1).min(dims.0 - 1) {
                    for iy in (y - 1).max(0)..=(y + 1).min(dims.1 - 1) {
                        for iz in (z - 1).max(0)..=(z + 1).min(dims.2 - 1) {
                            visit(((ix * dims.1 + iy) * dims.2 + iz) as usize);
                        }
                    }
                }
            }
            Layout::Sparse(ids) => {
                for dx in -1..=1 {
                    for dy in -1..=1 {
                        for dz in -1..=1 {
                            if let Some(&c) = ids.get(&(k.0 + dx, k.1 + dy, k.2 + dz)) {
                                visit(c as usize);
                            }
                        }
                    }
                }
            }
        }
    }
}

/// The cluster that belongs to a keypart: the one with the most points within `reach` of the
/// keypart's expected axis (the segment between its keypoints); the largest cluster when no
/// cluster has a point within reach. `None` when there are no clusters.
pub fn select_cluster<'a>(
    points: &[Point3<f64>],
    clusters: &'a [Vec<usize>],
    axis: &Capsule,
) -> Option<&'a [usize]> {
    let near = |c: &Vec<usize>| c.iter().filter(|&&i| axis.contains(&points[i])).count();
    let best = clusters
        .iter()
        .enumerate()
        .max_by(|(ia, a), (ib, b)| near(a).cmp(&near(b)).then(ib.cmp(ia)))?;
    if near(best.1) == 0 {
        clusters.first().map(Vec::as_slice)
    } else {
        Some(best.1.as_slice())
    }
}

/// Settings of the preprocessing chain.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PreprocessSettings {
    /// Voxel edge, metres (0.01).
    pub voxel: f64,
    /// Monitored workspace; points outside are dropped.
    pub workspace: Aabb,
    /// Clustering tolerance, metres (0.03).
    pub cluster_tolerance: f64,
    /// Smallest cluster kept (5 points).
    pub min_cluster: usize,
    /// Padding of the robot's link envelopes, metres (0.02).
    pub robot_padding: f64,
    /// How far from its keypoint axis (beyond its radius) a point may lie and still count for
    /// the keypart's cluster, metres (0.1).
    pub axis_reach: f64,
}

impl Default for PreprocessSettings {
    fn default() -> Self {
        PreprocessSettings {
            voxel: 0.01,
            workspace: Aabb {
                min: Point3::new(-3.0, -3.0, -0.1),
                max: Point3::new(3.0, 3.0, 2.5),
            },
            cluster_tolerance: 0.03,
            min_cluster: 5,
            robot_padding: 0.02,
            axis_reach: 0.1,
        }
    }
}

impl PreprocessSettings {
    /// Errors on non-positive sizes or an inverted workspace.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("voxel", self.voxel),
            ("cluster_tolerance", self.cluster_tolerance),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(HctError::InvalidSetting {
                    name,
                    reason: format!("must be finite and > 0, got {v}"),
                });
            }
        }
        for (name, v) in [
            ("robot_padding", self.robot_padding),
            ("axis_reach", self.axis_reach),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(HctError::InvalidSetting {
                    name,
                    reason: format!("must be finite and >= 0, got {v}"),
                });
            }
        }
        if (0..3).any(|i| {
            matches!(
                self.workspace.min[i].partial_cmp(&self.workspace.max[i]),
                Some(std::cmp::Ordering::Greater) | None
            )
        }) {
            return Err(HctError::InvalidSetting {
                name: "workspace",
                reason: "min must be <= max on every axis".to_owned(),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn voxel_centroids_and_order() {
        let pts = [
            Point3::new(0.001, 0.001, 0.001),
            Point3::new(0.009, 0.009, 0.009),
            Point3::new(-0.005, 0.0, 0.0),
        ];
        let v = voxel_filter(&pts, 0.01).unwrap();
        assert_eq!(v.len(), 2);
        assert!((v[0] - Point3::new(-0.005, 0.0, 0.0)).norm() < 1e-12);
        assert!((v[1] - Point3::new(0.005, 0.005, 0.005)).norm() < 1e-12);
        assert!(voxel_filter(&pts, 0.0).is_err());
        assert!(voxel_filter(&[Point3::new(f64::NAN, 0.0, 0.0)], 0.1).is_err());
        assert!(voxel_filter(&[], 0.1).unwrap().is_empty());
    }

    #[test]
    fn settings_are_validated() {
        assert!(PreprocessSettings::default().validate().is_ok());
        let mut s = PreprocessSettings::default();
        s.workspace.min.x = 5.0;
        assert!(s.validate().is_err());
        s.workspace.min.x = f64::NAN;
        assert!(s.validate().is_err());
        let s = PreprocessSettings {
            voxel: 0.0,
            ..Default::default()
        };
        assert!(s.validate().is_err());
    }

    #[test]
    fn clusters_split_at_the_tolerance() {
        let mut pts: Vec<_> = (0..10)
            .map(|i| Point3::new(0.02 * f64::from(i), 0.0, 0.0))
            .collect();
        pts.extend((0..4).map(|i| Point3::new(1.0 + 0.02 * f64::from(i), 0.0, 0.0)));
        let c = euclidean_clusters(&pts, 0.025, 1).unwrap();
        assert_eq!(c.len(), 2);
        assert_eq!(c[0], (0..10).collect::<Vec<_>>());
        assert_eq!(c[1], (10..14).collect::<Vec<_>>());
        assert_eq!(euclidean_clusters(&pts, 0.025, 5).unwrap().len(), 1);
        assert_eq!(euclidean_clusters(&pts, 0.015, 1).unwrap().len(), 14);
        assert!(euclidean_clusters(&pts, -1.0, 1).is_err());
        let axis =
            Capsule::new(Point3::new(1.0, 0.0, 0.0), Point3::new(1.1, 0.0, 0.0), 0.05).unwrap();
        assert_eq!(select_cluster(&pts, &c, &axis).unwrap(), c[1].as_slice());
        assert!(select_cluster(&pts, &[], &axis).is_none());
    }
}
