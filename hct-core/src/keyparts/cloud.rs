//! Point-cloud preprocessing (Algorithm 1, lines 7–21): voxel filter, pass-through filter,
//! Euclidean clustering with selection of the keypart's cluster, and removal of the robot's
//! own points inside its padded link envelopes.
//!
//! Every function is deterministic: outputs are ordered by voxel key or input index, never by
//! hash-map iteration order.

use std::collections::HashMap;

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use hct_geom::error::{ensure_finite, HctError, Result};
use hct_geom::math::{floor_bounded, floor_i64};
use hct_geom::shape::Capsule;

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

/// [`voxel_key`] for points within 2^50 cells of the origin ([`check_cell_range`]).
#[inline]
fn bounded_key(p: &Point3<f64>, inv: f64) -> VoxelKey {
    (
        floor_bounded(p.x * inv),
        floor_bounded(p.y * inv),
        floor_bounded(p.z * inv),
    )
}

/// Replaces the points in each cubic voxel of edge `voxel` (metres) by their centroid.
/// Output is sorted by voxel index (x, then y, then z). Errors on a voxel that is not finite
/// and positive, a non-finite point, or a point 2^50 voxels or more from the origin.
///
/// Each voxel sums its points in input order: through a hash table and a radix sort of the
/// occupied voxels on the fast path (`voxel_filter_packed`), by a comparison sort of the
/// index triples otherwise (coordinates beyond ±2^20 voxels, more than 2^24 voxels).
pub fn voxel_filter(points: &[Point3<f64>], voxel: f64) -> Result<Vec<Point3<f64>>> {
    let mut out = Vec::new();
    voxel_filter_with(points, voxel, &mut CloudScratch::default(), &mut out)?;
    Ok(out)
}

/// [`voxel_filter`] into `out` (cleared first), with its working memory in `scratch`: a
/// caller that filters clouds frame after frame keeps both and allocates nothing once they
/// have grown.
pub fn voxel_filter_with(
    points: &[Point3<f64>],
    voxel: f64,
    scratch: &mut CloudScratch,
    out: &mut Vec<Point3<f64>>,
) -> Result<()> {
    out.clear();
    if !(voxel.is_finite() && voxel > 0.0) {
        return Err(HctError::InvalidSetting {
            name: "voxel",
            reason: format!("voxel size must be finite and > 0, got {voxel}"),
        });
    }
    let inv = 1.0 / voxel;
    if points.is_empty() || voxel_filter_packed(points, inv, scratch, out) {
        return Ok(());
    }
    // Non-finite points, far-out coordinates, or more than 2^24 voxels: the plain way.
    let Some((lo, hi)) = float_bounds(points)? else {
        return Ok(());
    };
    check_cell_range(&lo, &hi, voxel)?;
    let keys: Vec<VoxelKey> = points.iter().map(|p| voxel_key(p, inv)).collect();
    let mut idx: Vec<usize> = (0..points.len()).collect();
    idx.sort_by_key(|&i| (keys[i], i));
    centroids(points, &keys, idx.into_iter(), out);
    Ok(())
}

/// Working memory of [`voxel_filter_with`] and [`euclidean_clusters_with`].
#[derive(Debug, Default)]
pub struct CloudScratch {
    /// (generation, voxel number) per hash slot.
    table: Vec<(u32, u32)>,
    generation: u32,
    /// Packed voxel key of each point.
    keys: Vec<u64>,
    cells: Vec<u64>,
    sums: Vec<(Vector3<f64>, u32)>,
    items: Vec<u64>,
    radix: RadixBuffers,
    grid: GridBuffers,
    parent: Vec<u32>,
    size: Vec<u32>,
    cluster_of_root: Vec<u32>,
    outside: Vec<usize>,
}

/// A radix sort's second buffer and bucket counts.
#[derive(Debug, Default)]
struct RadixBuffers {
    buf: Vec<u64>,
    count: Vec<usize>,
}

/// Bits per axis of a packed voxel key: indices in `[-2^20, 2^20)` (±10 km at 1 cm).
const AXIS_BITS: u32 = 21;

/// The voxel filter's fast path: every point finite and within `2^20` voxels of the origin
/// on every axis, and at most `2^24` voxels. Each point is added to its voxel's sum, in
/// input order, through an open-addressing table on the packed voxel key (axes offset to
/// be non-negative, so packed order is index-triple order); the occupied voxels are then
/// ordered by a radix sort of their row-major index in their bounding box. `None` when a
/// condition fails.
fn voxel_filter_packed(
    points: &[Point3<f64>],
    inv: f64,
    scratch: &mut CloudScratch,
    out: &mut Vec<Point3<f64>>,
) -> bool {
    const OFFSET: i64 = 1 << (AXIS_BITS - 1);
    const FIELD: u64 = (1 << AXIS_BITS) - 1;
    let CloudScratch {
        table,
        generation,
        keys,
        cells,
        sums,
        items,
        radix,
        ..
    } = scratch;
    // Keys first, in a loop of its own that the compiler can vectorise. `spread` collects
    // every offset index's bits, so one compare checks them all: a coordinate beyond ±2^51
    // voxels, an infinity or a NaN gives no valid index through `floor_bounded`, but never
    // one that passes (the plain path then reports the bad point).
    let mut spread = 0u64;
    keys.clear();
    keys.extend(points.iter().map(|p| {
        let k = bounded_key(p, inv);
        let (x, y, z) = (
            (k.0.wrapping_add(OFFSET)) as u64,
            (k.1.wrapping_add(OFFSET)) as u64,
            (k.2.wrapping_add(OFFSET)) as u64,
        );
        spread |= x | y | z;
        (x << (2 * AXIS_BITS)) | ((y & FIELD) << AXIS_BITS) | (z & FIELD)
    }));
    if spread > FIELD {
        return false;
    }
    if points.len() > SORT_ALL_ABOVE {
        return voxel_by_sorting_points(points, keys, items, radix, out);
    }
    let table_bits = (2 * points.len())
        .next_power_of_two()
        .trailing_zeros()
        .max(4);
    // Entries of earlier calls are stale by their generation, so the table is cleared only
    // when it grows or the generation counter wraps.
    *generation = generation.wrapping_add(1);
    if table.len() < 1 << table_bits || *generation == 0 {
        table.clear();
        table.resize(table.len().max(1 << table_bits), (0, 0));
        *generation = 1;
    }
    let gen = *generation;
    let table_bits = table.len().trailing_zeros();
    let mask = (1usize << table_bits) - 1;
    cells.clear();
    sums.clear();
    // Neighbouring pixels mostly fall in one voxel: a point in the previous point's voxel
    // is added to it without a probe (the same sums, in the same order).
    let mut last = (u64::MAX, 0usize);
    for (p, &cell) in points.iter().zip(keys.iter()) {
        if cell == last.0 {
            let e = &mut sums[last.1];
            e.0 += p.coords;
            e.1 += 1;
            continue;
        }
        let mut h = (cell.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> (64 - table_bits)) as usize;
        loop {
            let (g, slot) = table[h];
            if g != gen {
                table[h] = (gen, cells.len() as u32);
                last = (cell, cells.len());
                cells.push(cell);
                sums.push((p.coords, 1));
                break;
            }
            if cells[slot as usize] == cell {
                last = (cell, slot as usize);
                let e = &mut sums[slot as usize];
                e.0 += p.coords;
                e.1 += 1;
                break;
            }
            h = (h + 1) & mask;
        }
    }
    if cells.len() > 1 << INDEX_BITS {
        return false;
    }
    if !sort_by_voxel(cells, items, radix) {
        return false;
    }
    out.extend(items.iter().map(|&it| {
        let (sum, n) = sums[(it & ((1 << INDEX_BITS) - 1)) as usize];
        Point3::from(sum / f64::from(n))
    }));
    true
}

/// Fills `items` with `(voxel index) << INDEX_BITS | i` for each packed voxel key `keys[i]`,
/// the index row-major in the keys' bounding box, sorted by a stable radix sort (so equal
/// keys stay in order). `false` when the index does not fit beside the number.
fn sort_by_voxel(keys: &[u64], items: &mut Vec<u64>, radix: &mut RadixBuffers) -> bool {
    const FIELD: u64 = (1 << AXIS_BITS) - 1;
    let unpack = |c: u64| (c >> (2 * AXIS_BITS), (c >> AXIS_BITS) & FIELD, c & FIELD);
    let (mut lo, mut hi) = ((FIELD, FIELD, FIELD), (0, 0, 0));
    for &c in keys {
        let k = unpack(c);
        lo = (lo.0.min(k.0), lo.1.min(k.1), lo.2.min(k.2));
        hi = (hi.0.max(k.0), hi.1.max(k.1), hi.2.max(k.2));
    }
    let (dy, dz) = (hi.1 - lo.1 + 1, hi.2 - lo.2 + 1);
    let span = (hi.0 - lo.0 + 1) * dy * dz;
    let bits = 64 - (span - 1).leading_zeros();
    if bits > 64 - INDEX_BITS {
        return false;
    }
    items.clear();
    items.extend(keys.iter().enumerate().map(|(i, &c)| {
        let k = unpack(c);
        ((((k.0 - lo.0) * dy + (k.1 - lo.1)) * dz + (k.2 - lo.2)) << INDEX_BITS) | i as u64
    }));
    radix_sort_u64(items, INDEX_BITS, INDEX_BITS + bits, radix);
    true
}

/// Above this many points the voxel filter sorts the points themselves rather than hashing
/// them: a hash table for a whole frame outgrows the caches, a radix sort streams.
const SORT_ALL_ABOVE: usize = 1 << 16;

/// The voxel filter for large clouds: `(voxel index, point number)` radix-sorted (stable, so
/// each voxel's points stay in input order), then each run of one voxel averaged. `keys` are
/// the points' packed voxel keys. `false` when the index and the number do not fit 64 bits.
fn voxel_by_sorting_points(
    points: &[Point3<f64>],
    keys: &[u64],
    items: &mut Vec<u64>,
    radix: &mut RadixBuffers,
    out: &mut Vec<Point3<f64>>,
) -> bool {
    if points.len() > 1 << INDEX_BITS || !sort_by_voxel(keys, items, radix) {
        return false;
    }
    let index = |it: u64| (it & ((1 << INDEX_BITS) - 1)) as usize;
    centroids(points, keys, items.iter().map(|&it| index(it)), out);
    true
}

/// Errors when a point of the box `lo..hi` lies 2^50 or more cells of edge `edge` from the
/// origin: cell indices are exact integers only below that (beyond ±2^63 they would
/// saturate and merge points metres apart into one cell).
fn check_cell_range(lo: &Point3<f64>, hi: &Point3<f64>, edge: f64) -> Result<()> {
    let reach = (0..3)
        .map(|a| lo[a].abs().max(hi[a].abs()))
        .fold(0.0, f64::max);
    if reach / edge >= MAX_CELL_INDEX {
        return Err(HctError::Degenerate {
            what: "point cloud",
            reason: format!(
                "a coordinate of {reach:e} m is 2^50 or more cells of {edge:e} m from the origin"
            ),
        });
    }
    Ok(())
}

/// Bits of a packed sort item that hold the point's number.
const INDEX_BITS: u32 = 24;

/// The cloud's bounding box (`None` when empty); errors on a non-finite point.
fn float_bounds(points: &[Point3<f64>]) -> Result<Option<(Point3<f64>, Point3<f64>)>> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    // 0·x is 0 for finite x and NaN for an infinity or a NaN.
    let mut poison = 0.0;
    for p in points {
        poison += p.x * 0.0 + p.y * 0.0 + p.z * 0.0;
        // Plain selects (one min/max instruction each); NaN is caught by `poison`.
        for a in 0..3 {
            lo[a] = if p[a] < lo[a] { p[a] } else { lo[a] };
            hi[a] = if p[a] > hi[a] { p[a] } else { hi[a] };
        }
    }
    if poison != 0.0 {
        for p in points {
            ensure_finite("point cloud", p.coords.as_slice())?;
        }
    }
    Ok((!points.is_empty()).then(|| (Point3::from(lo), Point3::from(hi))))
}

/// Stable least-significant-digit radix sort of `items` by their bits `from..to`, in passes
/// of up to 11 bits (at most 2048 buckets).
fn radix_sort_u64(items: &mut Vec<u64>, from: u32, to: u32, buffers: &mut RadixBuffers) {
    let passes = (to - from).div_ceil(11);
    if passes == 0 {
        return;
    }
    let width = (to - from).div_ceil(passes);
    let mask = (1u64 << width) - 1;
    let RadixBuffers { buf, count } = buffers;
    buf.clear();
    buf.resize(items.len(), 0);
    count.clear();
    count.resize(1 << width, 0);
    for pass in 0..passes {
        let shift = from + pass * width;
        count.iter_mut().for_each(|c| *c = 0);
        for &it in items.iter() {
            count[((it >> shift) & mask) as usize] += 1;
        }
        if count.contains(&items.len()) {
            continue;
        }
        let mut sum = 0;
        for c in count.iter_mut() {
            let k = *c;
            *c = sum;
            sum += k;
        }
        for &it in items.iter() {
            let slot = &mut count[((it >> shift) & mask) as usize];
            buf[*slot] = it;
            *slot += 1;
        }
        std::mem::swap(items, buf);
    }
}

/// Appends to `out` the centroids of the runs of equal keys in `order` (point indices
/// grouped by key), each summed in the order given.
fn centroids<K: PartialEq + Copy>(
    points: &[Point3<f64>],
    keys: &[K],
    order: impl Iterator<Item = usize>,
    out: &mut Vec<Point3<f64>>,
) {
    let mut run: Option<(K, Vector3<f64>, u32)> = None;
    for i in order {
        match &mut run {
            Some((k, sum, n)) if *k == keys[i] => {
                *sum += points[i].coords;
                *n += 1;
            }
            _ => {
                if let Some((_, sum, n)) = run {
                    out.push(Point3::from(sum / f64::from(n)));
                }
                run = Some((keys[i], points[i].coords, 1));
            }
        }
    }
    if let Some((_, sum, n)) = run {
        out.push(Point3::from(sum / f64::from(n)));
    }
}

/// The box's extent in cells per axis, when its cell count is at most `cap`.
fn dense_dims(bounds: &(VoxelKey, VoxelKey), cap: u64) -> Option<(u64, u64, u64)> {
    let (lo, hi) = bounds;
    let span = |a: i64, b: i64| {
        b.checked_sub(a)
            .and_then(|d| d.checked_add(1))
            .and_then(|d| u64::try_from(d).ok())
    };
    let (dx, dy, dz) = (span(lo.0, hi.0)?, span(lo.1, hi.1)?, span(lo.2, hi.2)?);
    dx.checked_mul(dy)
        .and_then(|v| v.checked_mul(dz))
        .filter(|&n| n <= cap)
        .map(|_| (dx, dy, dz))
}

/// The hash of voxel indices in the sparse clustering grid: foldhash's fast hasher with a
/// fixed seed (deterministic; a few cycles per key where std's SipHash costs tens; not
/// collision-resistant against chosen input, which voxel indices of a depth image are not).
type FxBuild = foldhash::fast::FixedState;

/// An axis-aligned box.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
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
/// Points are bucketed in cubic cells of edge just under `tolerance / √3`, so any two points
/// of one cell are linked and a cell is one node of a union–find forest. Two cells can only
/// hold linked points when their indices differ by at most 2 on every axis. In a dense
/// grid each cell is first joined to the face neighbours it links to; then, while one
/// component holds three cells in four, every cell still outside it tries all cells within
/// 2 steps (a linked pair left apart always has such a cell), else every cell tries the 62
/// cells after it. A hashed grid (a cloud spanning a room) does the latter directly. Pairs
/// already in one component are skipped, and a pair test stops at the first linked pair of
/// points. Errors on a tolerance that is not finite and positive, a non-finite point, or a
/// point 2^50 cells or more from the origin.
pub fn euclidean_clusters(
    points: &[Point3<f64>],
    tolerance: f64,
    min_size: usize,
) -> Result<Vec<Vec<usize>>> {
    euclidean_clusters_with(points, tolerance, min_size, &mut CloudScratch::default())
}

/// [`euclidean_clusters`] with its working memory in `scratch` (see [`voxel_filter_with`]).
pub fn euclidean_clusters_with(
    points: &[Point3<f64>],
    tolerance: f64,
    min_size: usize,
    scratch: &mut CloudScratch,
) -> Result<Vec<Vec<usize>>> {
    if !(tolerance.is_finite() && tolerance > 0.0) {
        return Err(HctError::InvalidSetting {
            name: "tolerance",
            reason: format!("cluster tolerance must be finite and > 0, got {tolerance}"),
        });
    }
    let Some((lo, hi)) = float_bounds(points)? else {
        return Ok(Vec::new());
    };
    let edge = CELL_FRACTION * tolerance;
    check_cell_range(&lo, &hi, edge)?;
    let t2 = tolerance * tolerance;
    let grid = CellGrid::new(points, edge, std::mem::take(&mut scratch.grid));
    let n_cells = grid.cell_count();
    let mut forest = Forest::new(
        std::mem::take(&mut scratch.parent),
        std::mem::take(&mut scratch.size),
        grid.b.start.windows(2).map(|w| w[1] - w[0]),
    );
    let mut near = [0u32; 124];
    let link = |forest: &mut Forest, c: usize, near: &[u32]| {
        let mut rc = forest.find(c);
        for &d in near {
            let rd = forest.find(d as usize);
            if rc != rd && grid.cells_link(c, d as usize, t2) {
                rc = forest.union(rc, rd);
            }
        }
    };
    let mut outside = std::mem::take(&mut scratch.outside);
    outside.clear();
    let forward_pass = |forest: &mut Forest, near: &mut [u32; 124]| {
        for c in 0..n_cells {
            let n = grid.neighbours(c, Reach::Forward, near);
            link(forest, c, &near[..n]);
        }
    };
    match grid.layout {
        // Hashed cells (a whole room): every probe is a lookup; one pass over the 62 cells
        // after each cell, each pair once.
        Layout::Sparse { .. } => forward_pass(&mut forest, &mut near),
        Layout::Dense { .. } => {
            // Pass 1: each cell against its 3 face neighbours after it (most links of a
            // surface).
            for c in 0..n_cells {
                let n = grid.neighbours(c, Reach::Face, &mut near);
                link(&mut forest, c, &near[..n]);
            }
            // Pass 2: a linked pair of cells still apart has a cell outside the largest
            // component; those cells try all 124 cells within 2 steps. Worth it while one
            // component holds most cells (a keypart's cloud); otherwise the forward pass.
            let largest = (0..n_cells)
                .filter(|&c| forest.parent[c] as usize == c)
                .max_by_key(|&c| (forest.size[c], std::cmp::Reverse(c)));
            if let Some(largest) = largest {
                outside.extend((0..n_cells).filter(|&c| forest.find(c) != largest));
                if 4 * outside.len() > n_cells {
                    forward_pass(&mut forest, &mut near);
                } else {
                    for &c in &outside {
                        // Joined to the largest since: its links to the largest need no
                        // test, and any other cell it links to is outside too and tests the
                        // pair itself.
                        if forest.find(c) == forest.find(largest) {
                            continue;
                        }
                        let n = grid.neighbours(c, Reach::All, &mut near);
                        link(&mut forest, c, &near[..n]);
                    }
                }
            }
        }
    }
    // Clusters in order of their first point; members ascending.
    let mut cluster_of_root = std::mem::take(&mut scratch.cluster_of_root);
    cluster_of_root.clear();
    cluster_of_root.resize(n_cells, u32::MAX);
    let mut clusters: Vec<Vec<usize>> = Vec::new();
    for (i, &c) in grid.b.cell_of.iter().enumerate() {
        let r = forest.find(c as usize);
        let id = &mut cluster_of_root[r];
        if *id == u32::MAX {
            *id = clusters.len() as u32;
            clusters.push(Vec::with_capacity(forest.size[r] as usize));
        }
        clusters[*id as usize].push(i);
    }
    clusters.retain(|c| c.len() >= min_size.max(1));
    // Stable: equal sizes stay in order of their first point.
    clusters.sort_by_key(|c| std::cmp::Reverse(c.len()));
    scratch.grid = grid.into_buffers();
    (scratch.parent, scratch.size) = (forest.parent, forest.size);
    scratch.outside = outside;
    scratch.cluster_of_root = cluster_of_root;
    Ok(clusters)
}

/// Cell edge over tolerance: below `1/√3`, with a margin for rounding, so a cell's diagonal
/// is shorter than the tolerance.
const CELL_FRACTION: f64 = 0.99 / 1.732_050_807_568_877_2;

/// Largest cell index (in magnitude) clustering accepts: 2^50.
const MAX_CELL_INDEX: f64 = 1_125_899_906_842_624.0;

/// Union–find over cells, with union by size and path halving; `size` counts points.
struct Forest {
    parent: Vec<u32>,
    size: Vec<u32>,
}

impl Forest {
    /// Singletons of the given sizes, in the given (cleared) buffers.
    fn new(mut parent: Vec<u32>, mut size: Vec<u32>, sizes: impl Iterator<Item = u32>) -> Self {
        size.clear();
        size.extend(sizes);
        parent.clear();
        parent.extend(0..size.len() as u32);
        Forest { parent, size }
    }

    fn find(&mut self, mut i: usize) -> usize {
        while self.parent[i] as usize != i {
            let g = self.parent[self.parent[i] as usize];
            self.parent[i] = g;
            i = g as usize;
        }
        i
    }

    /// Joins two roots; returns the new root.
    fn union(&mut self, a: usize, b: usize) -> usize {
        let (big, small) = if self.size[a] >= self.size[b] {
            (a, b)
        } else {
            (b, a)
        };
        self.parent[small] = big as u32;
        self.size[big] += self.size[small];
        big
    }
}

/// Points bucketed in cubic cells: cell `c` holds the points whose coordinates are
/// `xyz[start[c]..start[c+1]]`. Cells are a dense array over the cloud's bounding box
/// (padded by 2 cells, so neighbour offsets need no bounds checks) when that is small
/// enough; otherwise a hash map from cell index triples.
struct CellGrid {
    layout: Layout,
    b: GridBuffers,
}

/// A [`CellGrid`]'s arrays, kept between calls in [`CloudScratch`].
#[derive(Debug, Default)]
struct GridBuffers {
    /// Cell index triple of each point.
    keys: Vec<VoxelKey>,
    /// Sparse layout: index triple of each cell.
    cell_keys: Vec<VoxelKey>,
    /// Dense layout: `slot[linear index]` is the cell id (`u32::MAX` for empty).
    slot: Vec<u32>,
    /// Dense layout: each cell's linear index.
    linear: Vec<usize>,
    /// Cell of each point.
    cell_of: Vec<u32>,
    start: Vec<u32>,
    fill: Vec<u32>,
    xyz: Vec<[f64; 3]>,
}

enum Layout {
    /// The linear offsets of [`Reach`]'s neighbours.
    Dense {
        face: Vec<usize>,
        forward: Vec<usize>,
        all: Vec<usize>,
    },
    /// From index triples to cells, and [`Reach::Forward`]'s offsets.
    Sparse {
        ids: HashMap<VoxelKey, u32, FxBuild>,
        forward: Vec<VoxelKey>,
    },
}

/// Which neighbours of a cell to visit.
#[derive(Clone, Copy)]
enum Reach {
    /// The 3 face neighbours after it (+x, +y, +z).
    Face,
    /// The 62 cells within 2 steps that come after it (lexicographically).
    Forward,
    /// All 124 other cells within 2 steps on every axis.
    All,
}

impl Reach {
    fn offsets(self) -> impl Iterator<Item = (i64, i64, i64)> {
        let r = match self {
            Reach::Face => 1,
            Reach::Forward | Reach::All => 2,
        };
        (-r..=r)
            .flat_map(move |x| (-r..=r).flat_map(move |y| (-r..=r).map(move |z| (x, y, z))))
            .filter(move |&o| match self {
                Reach::Face => matches!(o, (1, 0, 0) | (0, 1, 0) | (0, 0, 1)),
                Reach::Forward => o > (0, 0, 0),
                Reach::All => o != (0, 0, 0),
            })
    }
}

impl CellGrid {
    /// Buckets `points` (finite, not empty, within [`check_cell_range`]) in cells of edge
    /// `edge`, in the buffers `b`.
    fn new(points: &[Point3<f64>], edge: f64, mut b: GridBuffers) -> Self {
        let inv = 1.0 / edge;
        b.keys.clear();
        b.keys.extend(points.iter().map(|p| bounded_key(p, inv)));
        let mut lo = (i64::MAX, i64::MAX, i64::MAX);
        let mut hi = (i64::MIN, i64::MIN, i64::MIN);
        for k in &b.keys {
            lo = (lo.0.min(k.0), lo.1.min(k.1), lo.2.min(k.2));
            hi = (hi.0.max(k.0), hi.1.max(k.1), hi.2.max(k.2));
        }
        let cap = (64 * points.len() as u64).clamp(1 << 12, 1 << 21);
        let padded = lo.0.checked_sub(2).zip(hi.0.checked_add(2)).and_then(|_| {
            let lo2 = (lo.0 - 2, lo.1.checked_sub(2)?, lo.2.checked_sub(2)?);
            let hi2 = (hi.0 + 2, hi.1.checked_add(2)?, hi.2.checked_add(2)?);
            dense_dims(&(lo2, hi2), cap).map(|d| (lo2, d))
        });
        b.cell_of.clear();
        b.linear.clear();
        b.cell_keys.clear();
        let layout = match padded {
            Some((origin, dims)) => {
                let (dy, dz) = (dims.1 as usize, dims.2 as usize);
                let lin = |k: &VoxelKey| {
                    ((k.0 - origin.0) as usize * dy + (k.1 - origin.1) as usize) * dz
                        + (k.2 - origin.2) as usize
                };
                b.slot.clear();
                b.slot.resize((dims.0 * dims.1 * dims.2) as usize, u32::MAX);
                for k in &b.keys {
                    let l = lin(k);
                    if b.slot[l] == u32::MAX {
                        b.slot[l] = b.linear.len() as u32;
                        b.linear.push(l);
                    }
                    b.cell_of.push(b.slot[l]);
                }
                let linear_offsets = |r: Reach| {
                    r.offsets()
                        .map(|(x, y, z)| ((x * dy as i64 + y) * dz as i64 + z) as usize)
                        .collect()
                };
                Layout::Dense {
                    face: linear_offsets(Reach::Face),
                    forward: linear_offsets(Reach::Forward),
                    all: linear_offsets(Reach::All),
                }
            }
            None => {
                let mut ids: HashMap<VoxelKey, u32, FxBuild> = HashMap::default();
                for k in &b.keys {
                    let id = *ids.entry(*k).or_insert_with(|| {
                        b.cell_keys.push(*k);
                        (b.cell_keys.len() - 1) as u32
                    });
                    b.cell_of.push(id);
                }
                Layout::Sparse {
                    ids,
                    forward: Reach::Forward.offsets().collect(),
                }
            }
        };
        let n_cells = match &layout {
            Layout::Dense { .. } => b.linear.len(),
            Layout::Sparse { .. } => b.cell_keys.len(),
        };
        b.start.clear();
        b.start.resize(n_cells + 1, 0);
        for &c in &b.cell_of {
            b.start[c as usize + 1] += 1;
        }
        for c in 0..n_cells {
            b.start[c + 1] += b.start[c];
        }
        b.fill.clear();
        b.fill.extend_from_slice(&b.start);
        b.xyz.clear();
        b.xyz.resize(points.len(), [0.0; 3]);
        for (p, &c) in points.iter().zip(&b.cell_of) {
            let slot = &mut b.fill[c as usize];
            b.xyz[*slot as usize] = [p.x, p.y, p.z];
            *slot += 1;
        }
        CellGrid { layout, b }
    }

    /// Gives the buffers back.
    fn into_buffers(self) -> GridBuffers {
        self.b
    }

    fn cell_count(&self) -> usize {
        self.b.start.len() - 1
    }

    /// The occupied cells among `c`'s neighbours in `reach`, into the front of `out`;
    /// returns how many.
    fn neighbours(&self, c: usize, reach: Reach, out: &mut [u32; 124]) -> usize {
        let mut n = 0;
        match &self.layout {
            Layout::Dense { face, forward, all } => {
                let offsets = match reach {
                    Reach::Face => face,
                    Reach::Forward => forward,
                    Reach::All => all,
                };
                let (slot, l) = (&self.b.slot, self.b.linear[c]);
                // Branch-free compaction: occupancy is too irregular to predict.
                for (&o, _) in offsets.iter().zip(0..124) {
                    let d = slot[l.wrapping_add(o)];
                    out[n.min(123)] = d;
                    n += usize::from(d != u32::MAX);
                }
            }
            Layout::Sparse { ids, forward } => {
                // A hashed grid is only asked for its forward cells.
                debug_assert!(matches!(reach, Reach::Forward));
                let k = self.b.cell_keys[c];
                for &(x, y, z) in forward {
                    let key = (
                        k.0.wrapping_add(x),
                        k.1.wrapping_add(y),
                        k.2.wrapping_add(z),
                    );
                    if let Some(&d) = ids.get(&key) {
                        out[n.min(123)] = d;
                        n += 1;
                    }
                }
            }
        }
        n.min(124)
    }

    /// Whether some point of cell `a` and some point of cell `b` are closer than `√t2`.
    fn cells_link(&self, a: usize, b: usize, t2: f64) -> bool {
        let (xyz, start) = (&self.b.xyz, &self.b.start);
        let pa = &xyz[start[a] as usize..start[a + 1] as usize];
        let pb = &xyz[start[b] as usize..start[b + 1] as usize];
        pa.iter().any(|p| {
            pb.iter().any(|q| {
                let (dx, dy, dz) = (p[0] - q[0], p[1] - q[1], p[2] - q[2]);
                dx * dx + dy * dy + dz * dz < t2
            })
        })
    }
}

/// Whether `p` lies within `c` (its distance to the axis at most the radius), by squared
/// distances: no square root per point.
#[inline]
fn within(c: &Capsule, p: &Point3<f64>) -> bool {
    (p - c.closest_on_axis(p)).norm_squared() <= c.radius * c.radius
}

/// The cluster that belongs to a keypart: the one with the most points within `reach` of the
/// keypart's expected axis (the segment between its keypoints); the largest cluster when no
/// cluster has a point within reach. `None` when there are no clusters.
pub fn select_cluster<'a>(
    points: &[Point3<f64>],
    clusters: &'a [Vec<usize>],
    axis: &Capsule,
) -> Option<&'a [usize]> {
    let near: Vec<usize> = clusters
        .iter()
        .map(|c| c.iter().filter(|&&i| within(axis, &points[i])).count())
        .collect();
    // The most points near the axis; ties to the earlier (larger) cluster.
    let (best, &count) = near
        .iter()
        .enumerate()
        .max_by(|(ia, a), (ib, b)| a.cmp(b).then(ib.cmp(ia)))?;
    if count == 0 {
        clusters.first().map(Vec::as_slice)
    } else {
        Some(clusters[best].as_slice())
    }
}

/// Extension (issue 14): a box of the cell's static geometry (a table, a pedestal, a
/// fixture), known from the cell's layout or a background model: no person is inside it,
/// so the keypart clouds drop the points on and in it ([`PreprocessSettings::background`]).
/// A leg hidden behind a table otherwise takes the table top under its image mask as its
/// cloud and is registered onto it (measured in the avoidance scene: thighs and shanks
/// 0.4–0.8 m from the person, and the arm held back by them).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BackgroundBox {
    /// Centre in the world, metres.
    pub center: Point3<f64>,
    /// Half extents along the box's own axes, metres.
    pub half: Vector3<f64>,
    /// Rotation about the world's z axis, radians.
    pub yaw: f64,
}

impl BackgroundBox {
    /// Whether `p` lies within `margin` of the box (inside counts).
    pub fn near(&self, p: &Point3<f64>, margin: f64) -> bool {
        let d = p - self.center;
        let (s, c) = self.yaw.sin_cos();
        let q = Vector3::new(c * d.x + s * d.y, -s * d.x + c * d.y, d.z);
        (0..3).all(|i| q[i].abs() <= self.half[i] + margin)
    }
}

/// Settings of the preprocessing chain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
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
    /// The cell's static geometry: points within `background_padding` of a box are dropped
    /// (none by default).
    #[serde(default)]
    pub background: Vec<BackgroundBox>,
    /// Margin around each background box, metres (0.015: the D435's depth noise at 1.5 m
    /// is about 5 mm; a hand resting on a table loses its lowest centimetre).
    #[serde(default = "default_background_padding")]
    pub background_padding: f64,
    /// Every `pixel_stride`-th pixel of each row and column becomes a point (1: all of them;
    /// see [`crate::keyparts::labels::extract_clouds_strided`]).
    #[serde(default = "default_pixel_stride")]
    pub pixel_stride: u32,
    /// When set, each camera's stride instead comes from how near the person is
    /// ([`PreprocessSettings::stride_for`]): the largest (up to [`MAX_ADAPTIVE_STRIDE`]) that
    /// still samples a voxel edge this many times at the farthest keypoint the camera lifted
    /// plus [`STRIDE_DEPTH_MARGIN`]; `pixel_stride` where it lifted none. `None`:
    /// `pixel_stride` everywhere. Default 1.5: a 640×480 D435 reads every pixel of a person
    /// beyond about 1.8 m and every second one nearer, where a 1 cm voxel spans 3.6 or more
    /// pixels; measured on the avoidance cell (cameras 1.2–1.7 m from the person) the
    /// perception stage took 19–32 % less time (`hct avoid`, the four systems) with the same
    /// outcomes and tree errors within a trial's noise (`hct recognise --scene
    /// hct-sim/scenes/avoid_reach.toml --trials 2`: medians 8.8–17.6 mm against 9.1–19.8).
    #[serde(default)]
    pub samples_per_voxel: Option<f64>,
}

/// The largest stride [`PreprocessSettings::samples_per_voxel`] picks.
pub const MAX_ADAPTIVE_STRIDE: u32 = 4;

/// Metres added to the farthest lifted keypoint's depth when the stride is picked: the
/// surfaces of keyparts no keypoint placed (a forearm reaching away) may lie farther.
pub const STRIDE_DEPTH_MARGIN: f64 = 0.25;

fn default_pixel_stride() -> u32 {
    1
}

fn default_background_padding() -> f64 {
    0.015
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
            background: Vec::new(),
            background_padding: default_background_padding(),
            pixel_stride: default_pixel_stride(),
            samples_per_voxel: Some(1.5),
        }
    }
}

impl PreprocessSettings {
    /// Errors on non-positive sizes, an inverted workspace or a background box that is not
    /// finite.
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
            ("background_padding", self.background_padding),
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
        for b in &self.background {
            ensure_finite("background box centre", b.center.coords.as_slice())?;
            ensure_finite("background box yaw", &[b.yaw])?;
            if !b.half.iter().all(|h| h.is_finite() && *h >= 0.0) {
                return Err(HctError::InvalidSetting {
                    name: "background",
                    reason: format!("half extents must be finite and >= 0, got {:?}", b.half),
                });
            }
        }
        if self.pixel_stride == 0 {
            return Err(HctError::InvalidSetting {
                name: "pixel_stride",
                reason: "must be >= 1".to_owned(),
            });
        }
        if let Some(n) = self.samples_per_voxel {
            if !(n.is_finite() && n >= 1.0) {
                return Err(HctError::InvalidSetting {
                    name: "samples_per_voxel",
                    reason: format!("must be finite and >= 1, got {n}"),
                });
            }
        }
        Ok(())
    }

    /// The pixel stride for a camera of focal lengths `focal` (pixels) whose farthest lifted
    /// keypoint lies at depth `farthest` (metres; `None`: it lifted none). Without
    /// [`samples_per_voxel`](Self::samples_per_voxel), or with no keypoint or a depth that
    /// is not finite and positive, [`pixel_stride`](Self::pixel_stride); else the largest
    /// `s` in `1..=MAX_ADAPTIVE_STRIDE` with `voxel · f / (s · (farthest + margin)) ≥ n`,
    /// `f` the smaller focal length (a pixel's footprint at depth `z` is `z / f`).
    pub fn stride_for(&self, focal: (f64, f64), farthest: Option<f64>) -> u32 {
        let (Some(n), Some(z)) = (self.samples_per_voxel, farthest) else {
            return self.pixel_stride;
        };
        let f = focal.0.min(focal.1);
        if !(z.is_finite() && z > 0.0 && f.is_finite() && f > 0.0) {
            return self.pixel_stride;
        }
        let per_edge = self.voxel * f / (z + STRIDE_DEPTH_MARGIN);
        // `as` saturates: a huge ratio is clamped below.
        ((per_edge / n).floor() as u32).clamp(1, MAX_ADAPTIVE_STRIDE)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A turned box: a point just outside along its own x axis is near within the margin
    /// and not without it; the same offset along the world's x (not the box's) is inside.
    #[test]
    fn background_box_nearness_follows_its_yaw() {
        let b = BackgroundBox {
            center: Point3::new(1.0, 2.0, 0.7),
            half: Vector3::new(0.3, 0.1, 0.02),
            yaw: std::f64::consts::FRAC_PI_2,
        };
        // The box's x axis is the world's y.
        let just_out = Point3::new(1.0, 2.0 + 0.31, 0.7);
        assert!(!b.near(&just_out, 0.0));
        assert!(b.near(&just_out, 0.015));
        assert!(!b.near(&Point3::new(1.0 + 0.2, 2.0, 0.7), 0.015));
        assert!(b.near(&Point3::new(1.0 + 0.09, 2.0 - 0.29, 0.71), 0.0));
        assert!(!b.near(&Point3::new(1.0, 2.0, 0.75), 0.015));
    }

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
        for bad in [f64::INFINITY, f64::NEG_INFINITY, f64::NAN] {
            let mut cloud = pts.to_vec();
            cloud.push(Point3::new(0.0, bad, 0.0));
            assert!(matches!(
                voxel_filter(&cloud, 0.01),
                Err(HctError::NonFinite { .. })
            ));
        }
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
        let s = PreprocessSettings {
            pixel_stride: 0,
            ..Default::default()
        };
        assert!(s.validate().is_err());
        for n in [0.5, f64::NAN, f64::INFINITY] {
            let s = PreprocessSettings {
                samples_per_voxel: Some(n),
                ..Default::default()
            };
            assert!(s.validate().is_err(), "{n}");
        }
    }

    #[test]
    fn the_stride_keeps_a_voxel_edge_sampled_at_the_farthest_keypoint() {
        // A D435 at 640×480 (f ≈ 614 px), 1 cm voxels, 1.5 samples per edge.
        let s = PreprocessSettings::default();
        assert_eq!(s.samples_per_voxel, Some(1.5));
        let f = (614.0, 616.0);
        // 1.45 m (+0.25): 3.6 pixels per edge, stride 2; 2.5 m: 2.2, every pixel.
        assert_eq!(s.stride_for(f, Some(1.45)), 2);
        assert_eq!(s.stride_for(f, Some(2.5)), 1);
        // Far beyond: never below 1. Very near: at most MAX_ADAPTIVE_STRIDE.
        assert_eq!(s.stride_for(f, Some(40.0)), 1);
        assert_eq!(s.stride_for(f, Some(0.05)), MAX_ADAPTIVE_STRIDE);
        // Whatever stride it picks, a voxel edge keeps n samples at the farthest depth.
        for z in [0.4, 0.8, 1.2, 1.6, 2.0, 3.0] {
            let st = s.stride_for(f, Some(z));
            let per_edge = s.voxel * f.0 / (z + STRIDE_DEPTH_MARGIN) / f64::from(st);
            assert!(st == 1 || per_edge >= 1.5, "z {z}: stride {st}, {per_edge}");
        }
        // Nothing lifted, a depth that is no depth, or no adaptive setting: pixel_stride.
        let fixed = PreprocessSettings {
            pixel_stride: 3,
            ..Default::default()
        };
        assert_eq!(fixed.stride_for(f, None), 3);
        assert_eq!(fixed.stride_for(f, Some(f64::NAN)), 3);
        assert_eq!(fixed.stride_for((0.0, 0.0), Some(1.0)), 3);
        let off = PreprocessSettings {
            samples_per_voxel: None,
            ..fixed
        };
        assert_eq!(off.stride_for(f, Some(1.0)), 3);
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
        // Finite but astronomically far: cell indices would saturate, so it is an error.
        let far = [Point3::new(1e300, 0.0, 0.0), Point3::new(2e300, 0.0, 0.0)];
        assert!(matches!(
            euclidean_clusters(&far, 0.03, 1),
            Err(HctError::Degenerate { .. })
        ));
        assert!(euclidean_clusters(&[Point3::new(0.0, f64::INFINITY, 0.0)], 0.03, 1).is_err());
        assert!(euclidean_clusters(&[], 0.03, 1).unwrap().is_empty());
        assert!(matches!(
            voxel_filter(&far, 0.01),
            Err(HctError::Degenerate { .. })
        ));
        let axis =
            Capsule::new(Point3::new(1.0, 0.0, 0.0), Point3::new(1.1, 0.0, 0.0), 0.05).unwrap();
        assert_eq!(select_cluster(&pts, &c, &axis).unwrap(), c[1].as_slice());
        assert!(select_cluster(&pts, &[], &axis).is_none());
    }
}
