//! A probabilistic occupancy map with OctoMap's semantics on a sparse block grid.
//!
//! What it keeps from OctoMap (`OccupancyOcTreeBase`, Hornung et al. 2013), value for value:
//!
//! * per cell a log-odds value, starting at 0 (p = 0.5) when first observed; a hit adds
//!   `logit(prob_hit)`, a miss adds `logit(prob_miss)`, and the sum is clamped to
//!   `[logit(clamp_min), logit(clamp_max)]`; a cell is occupied when its log-odds is at least
//!   `logit(occupancy_threshold)`; a cell never observed is unknown;
//! * [`OccupancyMap::insert_cloud`] is `insertPointCloud`: every end point within `max_range`
//!   is a hit; with free-space ray casting, the cells a ray from the sensor origin crosses
//!   before its end point's cell (OctoMap's `computeRayKeys`, origin cell included) are misses,
//!   and a ray beyond `max_range` is cut there and gives misses only; within one scan each
//!   cell is updated once, and a cell that is both an end point and on another ray is a hit
//!   ("occupied cells have preference").
//!
//! What differs: cells live in 8 × 8 × 8 blocks in a hash map rather than an octree (there
//! are no inner nodes, so no multi-resolution queries and no pruning of equal children), and
//! values are `f32` as in OctoMap. One extension: with [`OccupancySettings::max_age`] a cell
//! counts as occupied only if it was hit within that many seconds, so a person who walks
//! away leaves no ghost obstacle in places no later ray crosses (free-space rays clear the
//! places they do cross, after about `logit(clamp_max) / -logit(prob_miss)` ≈ 9 scans with
//! the defaults).
//!
//! The map answers the collision world's question (the least distance from a capsule to an
//! occupied cell, each cell an axis-aligned cube) through per-block occupancy bit masks.

use std::collections::HashMap;

use hct_geom::shape::Capsule;
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{PlanError, Result};
use hct_geom::query::segment_box_distance;

/// The coarsest cell an [`OccupancyMap`] accepts, metres.
pub const MAX_RESOLUTION: f64 = 10.0;

/// The largest [`OccupancySettings::max_extent`], metres.
pub const MAX_EXTENT: f64 = 1e4;

/// Map settings: OctoMap's parameters and their defaults, plus the range and aging options.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OccupancySettings {
    /// Cell edge, metres (OctoMap's resolution). Default 0.02.
    pub resolution: f64,
    /// Probability a hit means occupied. Default 0.7 (OctoMap).
    pub prob_hit: f64,
    /// Probability a miss means occupied. Default 0.4 (OctoMap).
    pub prob_miss: f64,
    /// Lower clamping probability. Default 0.1192 (OctoMap).
    pub clamp_min: f64,
    /// Upper clamping probability. Default 0.971 (OctoMap).
    pub clamp_max: f64,
    /// Occupied at or above this probability. Default 0.5 (OctoMap).
    pub occupancy_threshold: f64,
    /// Points farther than this from the origin give free space up to this range only (no
    /// hit); `None` = unlimited (OctoMap's `maxrange = -1`). Default `None`.
    pub max_range: Option<f64>,
    /// Cast free-space rays. Default `true`.
    pub free_space: bool,
    /// A cell not hit for longer than this (seconds) no longer counts as occupied; `None` =
    /// never (OctoMap). Default `None`.
    pub max_age: Option<f64>,
    /// Threads walking the free-space rays (the result does not depend on it). Default 1.
    pub threads: usize,
    /// The map's extent: points with a coordinate beyond ±this many metres (after the cut at
    /// `max_range`) are skipped (no hit, no ray) and an origin beyond it is an `Err`, so one stray point cannot make a
    /// scan walk millions of cells (a point 160 km away took 3.5 s and 4.2 GB with no range
    /// limit). Default 100 m.
    pub max_extent: f64,
}

impl Default for OccupancySettings {
    fn default() -> Self {
        OccupancySettings {
            resolution: 0.02,
            prob_hit: 0.7,
            prob_miss: 0.4,
            clamp_min: 0.1192,
            clamp_max: 0.971,
            occupancy_threshold: 0.5,
            max_range: None,
            free_space: true,
            max_age: None,
            threads: 1,
            max_extent: 100.0,
        }
    }
}

impl OccupancySettings {
    /// Checks every field: a positive finite resolution, `0 < prob_miss < 0.5 < prob_hit <
    /// 1`, `0 < clamp_min ≤ occupancy_threshold ≤ clamp_max < 1`, a positive range and age.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &'static str, reason: &str| {
            Err(PlanError::InvalidProblem {
                field,
                reason: reason.to_owned(),
            })
        };
        if !(self.resolution.is_finite() && (1e-4..=MAX_RESOLUTION).contains(&self.resolution)) {
            return bad(
                "occupancy.resolution",
                "must be finite, >= 1e-4 m and <= 10 m (a larger cell maps nothing an arm needs)",
            );
        }
        if !(self.prob_hit > 0.5 && self.prob_hit < 1.0) {
            return bad("occupancy.prob_hit", "must be in (0.5, 1)");
        }
        if !(self.prob_miss > 0.0 && self.prob_miss < 0.5) {
            return bad("occupancy.prob_miss", "must be in (0, 0.5)");
        }
        if !(self.clamp_min > 0.0
            && self.clamp_min <= self.occupancy_threshold
            && self.occupancy_threshold <= self.clamp_max
            && self.clamp_max < 1.0)
        {
            return bad(
                "occupancy.clamp",
                "need 0 < clamp_min <= occupancy_threshold <= clamp_max < 1",
            );
        }
        if let Some(r) = self.max_range {
            if !(r.is_finite() && r > 0.0) {
                return bad("occupancy.max_range", "must be finite and > 0");
            }
        }
        if let Some(a) = self.max_age {
            if !(a.is_finite() && a > 0.0) {
                return bad("occupancy.max_age", "must be finite and > 0 s");
            }
        }
        if !(1..=64).contains(&self.threads) {
            return bad("occupancy.threads", "must be 1 to 64");
        }
        if !(self.max_extent.is_finite()
            && self.max_extent >= self.resolution
            && self.max_extent <= MAX_EXTENT)
        {
            return bad(
                "occupancy.max_extent",
                "must be finite, at least one cell and at most 10 km",
            );
        }
        Ok(())
    }
}

/// `ln(p / (1 - p))`.
pub fn logit(p: f64) -> f64 {
    (p / (1.0 - p)).ln()
}

/// What the map says about a cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CellState {
    /// Never observed (or aged out of occupancy and never seen free).
    Unknown,
    /// Observed, below the occupancy threshold (or occupied but older than `max_age`).
    Free,
    /// At or above the threshold (and hit within `max_age`).
    Occupied,
}

/// What one insertion did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct InsertStats {
    /// Points given.
    pub points: usize,
    /// Points skipped: non-finite, or beyond the map's key range (±2²³ cells).
    pub skipped: usize,
    /// Cells updated as hits.
    pub hits: usize,
    /// Cells updated as misses.
    pub misses: usize,
}

/// Cell keys: integer coordinates `floor(x / resolution)`.
pub type Key = [i32; 3];

const B: i32 = 8;
const SHIFT: i32 = 3;
const CELLS: usize = 512;
/// Keys are limited to ±2²³ so that block keys pack into 63 bits.
const MAX_KEY: f64 = (1u32 << 23) as f64;
const NONE: u32 = u32::MAX;

#[derive(Clone)]
struct Block {
    log_odds: [f32; CELLS],
    hit_time: [f32; CELLS],
    /// Cells at or above the threshold (ignoring age).
    occupied: [u64; CELLS / 64],
    /// Cells observed at least once.
    known: [u64; CELLS / 64],
}

impl Block {
    fn new() -> Box<Block> {
        Box::new(Block {
            log_odds: [0.0; CELLS],
            hit_time: [f32::NEG_INFINITY; CELLS],
            occupied: [0; CELLS / 64],
            known: [0; CELLS / 64],
        })
    }
}

fn pack(bk: [i32; 3]) -> u64 {
    let f = |v: i32| u64::from((v + (1 << 20)) as u32 & 0x1F_FFFF);
    f(bk[0]) | (f(bk[1]) << 21) | (f(bk[2]) << 42)
}

fn local(k: Key) -> usize {
    (((k[2] & (B - 1)) << 6) | ((k[1] & (B - 1)) << 3) | (k[0] & (B - 1))) as usize
}

/// The probabilistic occupancy map.
#[derive(Clone)]
pub struct OccupancyMap {
    settings: OccupancySettings,
    inv_res: f64,
    hit: f32,
    miss: f32,
    lo: f32,
    hi: f32,
    thresh: f32,
    grid: BlockIndex,
    blocks: Vec<Box<Block>>,
    /// Per block, the cells updated in scan `visited_scan` (one cache line per block, so the
    /// ray walk's "seen in this scan?" test stays in cache).
    visited: Vec<[u64; CELLS / 64]>,
    visited_scan: Vec<u32>,
    scan: u32,
    /// Time of the latest insertion, seconds (for aging).
    now: f64,
    /// Time of the first insertion (cell times are f32 seconds after it).
    t0: Option<f64>,
    /// The last block looked up (rays stay in one block for several cells).
    cache: Option<(u64, u32)>,
}

impl std::fmt::Debug for OccupancyMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OccupancyMap")
            .field("settings", &self.settings)
            .field("blocks", &self.blocks.len())
            .field("scans", &self.scan)
            .field("now", &self.now)
            .finish()
    }
}

impl OccupancyMap {
    /// An empty map. Errors on invalid settings.
    pub fn new(settings: OccupancySettings) -> Result<Self> {
        settings.validate()?;
        Ok(OccupancyMap {
            settings,
            inv_res: 1.0 / settings.resolution,
            hit: logit(settings.prob_hit) as f32,
            miss: logit(settings.prob_miss) as f32,
            lo: logit(settings.clamp_min) as f32,
            hi: logit(settings.clamp_max) as f32,
            thresh: logit(settings.occupancy_threshold) as f32,
            grid: BlockIndex::default(),
            blocks: Vec::new(),
            visited: Vec::new(),
            visited_scan: Vec::new(),
            scan: 0,
            now: f64::NEG_INFINITY,
            t0: None,
            cache: None,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &OccupancySettings {
        &self.settings
    }

    /// The key of the cell holding `p`, or `None` if `p` is non-finite or beyond the key
    /// range.
    #[inline]
    pub fn key(&self, p: &Point3<f64>) -> Option<Key> {
        let mut k = [0i32; 3];
        for i in 0..3 {
            let v = p[i] * self.inv_res;
            if v.is_nan() || v.abs() >= MAX_KEY {
                return None;
            }
            k[i] = hct_geom::math::floor_i64(v) as i32;
        }
        Some(k)
    }

    /// The centre of a cell.
    pub fn centre(&self, k: Key) -> Point3<f64> {
        let r = self.settings.resolution;
        Point3::new(
            (f64::from(k[0]) + 0.5) * r,
            (f64::from(k[1]) + 0.5) * r,
            (f64::from(k[2]) + 0.5) * r,
        )
    }

    /// Number of scans inserted.
    pub fn scans(&self) -> u32 {
        self.scan
    }

    /// Allocated blocks (8³ cells each) and their memory, bytes.
    pub fn memory(&self) -> (usize, usize) {
        (
            self.blocks.len(),
            self.blocks.len() * std::mem::size_of::<Block>(),
        )
    }

    fn block_of(&mut self, k: Key) -> usize {
        let p = pack([k[0] >> SHIFT, k[1] >> SHIFT, k[2] >> SHIFT]);
        if let Some((ck, ci)) = self.cache {
            if ck == p {
                return ci as usize;
            }
        }
        let (i, new) = self.grid.block_of(k);
        self.prepare(i, new);
        self.cache = Some((p, i as u32));
        i
    }

    /// Allocates a new block's cells, or readies an old one's visited mask for this scan.
    #[inline]
    fn prepare(&mut self, b: usize, new: bool) {
        if new {
            self.blocks.push(Block::new());
            self.visited.push([0; CELLS / 64]);
            self.visited_scan.push(self.scan);
        } else {
            self.enter(b);
        }
    }

    /// Prepares block `b`'s visited mask for the current scan.
    #[inline]
    fn enter(&mut self, b: usize) {
        if self.visited_scan[b] != self.scan {
            self.visited[b] = [0; CELLS / 64];
            self.visited_scan[b] = self.scan;
        }
    }

    /// The block next to `b` across face `slot`, which holds cell `k`.
    #[inline]
    fn neighbour(&mut self, b: usize, slot: usize, k: Key) -> usize {
        let (n, new) = self.grid.neighbour(b, slot, k);
        self.prepare(n, new);
        n
    }

    fn find(&self, k: Key) -> Option<(&Block, usize)> {
        self.grid
            .find([k[0] >> SHIFT, k[1] >> SHIFT, k[2] >> SHIFT])
            .map(|i| (&*self.blocks[i], local(k)))
    }

    /// Applies a hit to cell `k` unless it was updated in this scan already (misses come
    /// from the ray walk, [`walk`] and `miss_at`).
    #[inline]
    fn hit(&mut self, k: Key, t: f32) -> bool {
        let b = self.block_of(k);
        let i = local(k);
        let (w, bit) = (i >> 6, 1u64 << (i & 63));
        let vis = &mut self.visited[b];
        if vis[w] & bit != 0 {
            return false;
        }
        vis[w] |= bit;
        let blk = &mut self.blocks[b];
        let v = (blk.log_odds[i] + self.hit).min(self.hi);
        blk.log_odds[i] = v;
        blk.known[w] |= bit;
        if v >= self.thresh {
            blk.occupied[w] |= bit;
        } else {
            blk.occupied[w] &= !bit;
        }
        blk.hit_time[i] = t;
        true
    }

    /// Inserts one scan: `points` in the world frame seen from the sensor at `origin`, taken
    /// at `time` seconds (non-decreasing from scan to scan). Non-finite points are skipped
    /// and counted (depth holes); a non-finite origin or time, or a time earlier than the
    /// last scan's, is an `Err`.
    pub fn insert_cloud(
        &mut self,
        origin: &Point3<f64>,
        points: &[Point3<f64>],
        time: f64,
    ) -> Result<InsertStats> {
        let extent = self.settings.max_extent;
        let inside = |p: &Point3<f64>| p.coords.iter().all(|c| c.abs() <= extent);
        let Some(ko) = self.key(origin).filter(|_| inside(origin)) else {
            return Err(PlanError::InvalidProblem {
                field: "origin",
                reason: format!("non-finite or out of the map's range: {origin:?}"),
            });
        };
        if !time.is_finite() || time < self.now {
            return Err(PlanError::InvalidProblem {
                field: "time",
                reason: format!(
                    "must be finite and not before the last scan ({} s), got {time}",
                    self.now
                ),
            });
        }
        let t0 = *self.t0.get_or_insert(time);
        self.now = time;
        let t = (time - t0) as f32;
        self.scan = self.scan.wrapping_add(1);
        if self.scan == 0 {
            // After 2³² scans the scan numbers would repeat: reset them.
            self.visited_scan.iter_mut().for_each(|s| *s = 0);
            self.scan = 1;
        }
        // The cached block was prepared for the previous scan.
        self.cache = None;
        let mut stats = InsertStats {
            points: points.len(),
            ..InsertStats::default()
        };
        let max_range = self.settings.max_range;
        let free_space = self.settings.free_space;
        // Pass 1: end points within range are hits (so that they win over rays).
        let mut ends: Vec<(Key, Point3<f64>)> =
            Vec::with_capacity(if free_space { points.len() } else { 0 });
        for p in points {
            let (end, is_hit) = match max_range {
                Some(r) => {
                    let d = p - origin;
                    let dist = d.norm();
                    if dist > r {
                        (origin + d * (r / dist), false)
                    } else {
                        (*p, true)
                    }
                }
                None => (*p, true),
            };
            // After the range cut: a far point still gives its free-space ray up to the
            // range, as in OctoMap; only an end beyond the map's extent is skipped.
            let Some(k) = self.key(&end).filter(|_| inside(&end)) else {
                stats.skipped += 1;
                continue;
            };
            if is_hit && self.hit(k, t) {
                stats.hits += 1;
            }
            if free_space {
                ends.push((k, end));
            }
        }
        // Pass 2: rays; cells already updated in this scan (hits) are skipped.
        let threads = self.settings.threads.max(1).min(ends.len().max(1));
        if threads == 1 {
            for &(k, end) in &ends {
                stats.misses += self.ray(origin, ko, &end, k);
            }
        } else {
            // Each worker walks a share of the rays into its own visited set; the union is
            // then applied here. Each cell is still updated once, hits first: the result
            // is the serial one, bit for bit.
            let r = self.settings.resolution;
            let chunk = ends.len().div_ceil(threads);
            let sets: Vec<VisitSet> = std::thread::scope(|scope| {
                let workers: Vec<_> = ends
                    .chunks(chunk)
                    .map(|part| {
                        scope.spawn(move || {
                            let mut set = VisitSet::default();
                            for &(k, end) in part {
                                walk(&mut set, origin, ko, &end, k, r);
                            }
                            set
                        })
                    })
                    .collect();
                workers.into_iter().filter_map(|w| w.join().ok()).collect()
            });
            if sets.len() != ends.len().div_ceil(chunk) {
                return Err(PlanError::Callback(
                    "an occupancy ray worker panicked".to_owned(),
                ));
            }
            for set in &sets {
                for (bk, mask) in set.grid.keys.iter().zip(&set.masks) {
                    let b = self.block_of([bk[0] << SHIFT, bk[1] << SHIFT, bk[2] << SHIFT]);
                    for (w, &m) in mask.iter().enumerate() {
                        let mut fresh = m & !self.visited[b][w];
                        self.visited[b][w] |= m;
                        while fresh != 0 {
                            let i = w * 64 + fresh.trailing_zeros() as usize;
                            fresh &= fresh - 1;
                            self.miss_at(b, i);
                            stats.misses += 1;
                        }
                    }
                }
            }
        }
        Ok(stats)
    }

    /// Misses along the ray from `origin` (cell `ko`) to `end` (cell `ke`), excluding `ke`.
    fn ray(&mut self, origin: &Point3<f64>, ko: Key, end: &Point3<f64>, ke: Key) -> usize {
        let r = self.settings.resolution;
        walk(self, origin, ko, end, ke, r)
    }

    /// Applies a miss to cell `i` of block `b` (first visit in this scan).
    #[inline]
    fn miss_at(&mut self, b: usize, i: usize) {
        let (w, bit) = (i >> 6, 1u64 << (i & 63));
        // A miss never raises the value, so no upper clamp and no hit time.
        let blk = &mut *self.blocks[b];
        let v = (blk.log_odds[i] + self.miss).max(self.lo);
        blk.log_odds[i] = v;
        blk.known[w] |= bit;
        if v >= self.thresh {
            blk.occupied[w] |= bit;
        } else {
            blk.occupied[w] &= !bit;
        }
    }

    /// The log-odds of the cell holding `p` (`None` if never observed).
    pub fn log_odds(&self, p: &Point3<f64>) -> Option<f32> {
        let k = self.key(p)?;
        self.log_odds_at(k)
    }

    /// The log-odds of cell `k` (`None` if never observed).
    pub fn log_odds_at(&self, k: Key) -> Option<f32> {
        let (b, i) = self.find(k)?;
        (b.known[i >> 6] & (1 << (i & 63)) != 0).then_some(b.log_odds[i])
    }

    fn fresh(&self, b: &Block, i: usize) -> bool {
        match (self.settings.max_age, self.t0) {
            (Some(age), Some(t0)) => f64::from(b.hit_time[i]) >= self.now - t0 - age,
            _ => true,
        }
    }

    /// The state of cell `k` now (the time of the latest scan).
    pub fn state_at(&self, k: Key) -> CellState {
        match self.find(k) {
            Some((b, i)) if b.known[i >> 6] & (1 << (i & 63)) != 0 => {
                if b.occupied[i >> 6] & (1 << (i & 63)) != 0 && self.fresh(b, i) {
                    CellState::Occupied
                } else {
                    CellState::Free
                }
            }
            _ => CellState::Unknown,
        }
    }

    /// The state of the cell holding `p` (`Unknown` for a non-finite point).
    pub fn state(&self, p: &Point3<f64>) -> CellState {
        self.key(p).map_or(CellState::Unknown, |k| self.state_at(k))
    }

    /// Every occupied cell now, as keys (block by block; order unspecified but fixed).
    pub fn occupied(&self) -> Vec<Key> {
        let mut out = Vec::new();
        for (b, bk) in self.blocks.iter().zip(&self.grid.keys) {
            for (w, &mask) in b.occupied.iter().enumerate() {
                let mut m = mask;
                while m != 0 {
                    let i = w * 64 + m.trailing_zeros() as usize;
                    m &= m - 1;
                    if self.fresh(b, i) {
                        out.push(block_cell(*bk, i));
                    }
                }
            }
        }
        out
    }

    /// Resets occupied cells that aged out (`max_age`) to unknown, so that a later miss
    /// starts from p = 0.5 rather than from the clamp; returns how many. Blocks are kept.
    pub fn prune_expired(&mut self) -> usize {
        if self.settings.max_age.is_none() {
            return 0;
        }
        let mut reset = 0;
        for bi in 0..self.blocks.len() {
            for w in 0..CELLS / 64 {
                let mut m = self.blocks[bi].occupied[w];
                while m != 0 {
                    let i = w * 64 + m.trailing_zeros() as usize;
                    m &= m - 1;
                    if !self.fresh(&self.blocks[bi], i) {
                        let b = &mut self.blocks[bi];
                        b.log_odds[i] = 0.0;
                        b.hit_time[i] = f32::NEG_INFINITY;
                        b.occupied[w] &= !(1 << (i & 63));
                        b.known[w] &= !(1 << (i & 63));
                        reset += 1;
                    }
                }
            }
        }
        self.cache = None;
        reset
    }

    /// The least distance from the capsule's surface to an occupied cell (each cell a cube
    /// of the map's resolution), looking no farther than `cutoff` beyond the surface:
    /// `+∞` when nothing occupied is that close, `≤ 0` when a cell touches the capsule
    /// (overlap depth not measured). Exact (segment–box distances).
    pub fn capsule_distance(&self, c: &Capsule, cutoff: f64) -> f64 {
        let reach = c.radius + cutoff.max(0.0);
        let lo = c.a.coords.inf(&c.b.coords).add_scalar(-reach);
        let hi = c.a.coords.sup(&c.b.coords).add_scalar(reach);
        let (Some(klo), Some(khi)) = (self.key(&lo.into()), self.key(&hi.into())) else {
            return f64::INFINITY;
        };
        let half = 0.5 * self.settings.resolution;
        let hv = Vector3::repeat(half);
        let half_diag = half * 3f64.sqrt();
        let mut best = f64::INFINITY;
        let (blo, bhi) = (
            [klo[0] >> SHIFT, klo[1] >> SHIFT, klo[2] >> SHIFT],
            [khi[0] >> SHIFT, khi[1] >> SHIFT, khi[2] >> SHIFT],
        );
        for bz in blo[2]..=bhi[2] {
            for by in blo[1]..=bhi[1] {
                for bx in blo[0]..=bhi[0] {
                    let Some(bi) = self.grid.find([bx, by, bz]) else {
                        continue;
                    };
                    let b = &self.blocks[bi];
                    for (w, &mask) in b.occupied.iter().enumerate() {
                        let mut m = mask;
                        while m != 0 {
                            let i = w * 64 + m.trailing_zeros() as usize;
                            m &= m - 1;
                            let k = block_cell([bx, by, bz], i);
                            if (0..3).any(|a| k[a] < klo[a] || k[a] > khi[a]) || !self.fresh(b, i) {
                                continue;
                            }
                            let centre = self.centre(k);
                            let dc = (centre - c.closest_on_axis(&centre)).norm() - c.radius;
                            if dc - half_diag >= best.min(cutoff) {
                                continue;
                            }
                            let d = segment_box_distance(
                                &(c.a - centre.coords),
                                &(c.b - centre.coords),
                                &hv,
                            ) - c.radius;
                            best = best.min(d);
                            if best <= 0.0 {
                                return best;
                            }
                        }
                    }
                }
            }
        }
        if best > cutoff {
            f64::INFINITY
        } else {
            best
        }
    }
}

/// Where a ray walk records the cells it visits: the map itself (a first visit applies a
/// miss) or a worker's [`VisitSet`] (a first visit is only recorded).
trait Sink {
    /// The block holding cell `k` (created if needed) and its visited mask.
    fn start(&mut self, k: Key) -> (usize, [u64; CELLS / 64]);
    /// Stores block `b`'s mask and moves to its neighbour across face `slot`, which holds
    /// cell `k`.
    fn cross(
        &mut self,
        b: usize,
        mask: [u64; CELLS / 64],
        slot: usize,
        k: Key,
    ) -> (usize, [u64; CELLS / 64]);
    /// Cell `i` of block `b` is visited for the first time in this scan.
    fn first(&mut self, b: usize, i: usize);
    /// Stores block `b`'s mask at the end of the walk.
    fn finish(&mut self, b: usize, mask: [u64; CELLS / 64]);
}

impl Sink for OccupancyMap {
    #[inline]
    fn start(&mut self, k: Key) -> (usize, [u64; CELLS / 64]) {
        let b = self.block_of(k);
        (b, self.visited[b])
    }
    #[inline]
    fn cross(
        &mut self,
        b: usize,
        mask: [u64; CELLS / 64],
        slot: usize,
        k: Key,
    ) -> (usize, [u64; CELLS / 64]) {
        self.visited[b] = mask;
        let n = self.neighbour(b, slot, k);
        (n, self.visited[n])
    }
    #[inline]
    fn first(&mut self, b: usize, i: usize) {
        self.miss_at(b, i);
    }
    #[inline]
    fn finish(&mut self, b: usize, mask: [u64; CELLS / 64]) {
        self.visited[b] = mask;
    }
}

/// Block keys to dense block ids, with each block's face-neighbour links: the map's and
/// every ray worker's.
#[derive(Default, Clone)]
struct BlockIndex {
    /// (foldhash's fixed-seed hasher: deterministic, and measured the same as the
    /// multiply–xorshift hasher it replaced — the block lookups are 0.2 % of the occupancy
    /// example's instructions either way.)
    index: HashMap<u64, u32, foldhash::fast::FixedState>,
    /// Each block's key (its cells' keys shifted right by 3).
    keys: Vec<[i32; 3]>,
    /// Per block, its six face neighbours (−x, +x, −y, +y, −z, +z) once looked up, or
    /// `NONE`: a ray crossing into the next block follows a link instead of hashing.
    neighbours: Vec<[u32; 6]>,
}

impl BlockIndex {
    /// The id of the block holding cell `k`, and whether it was just added.
    fn block_of(&mut self, k: Key) -> (usize, bool) {
        let bk = [k[0] >> SHIFT, k[1] >> SHIFT, k[2] >> SHIFT];
        let n = self.keys.len() as u32;
        let i = *self.index.entry(pack(bk)).or_insert(n);
        let new = i == n;
        if new {
            self.keys.push(bk);
            self.neighbours.push([NONE; 6]);
        }
        (i as usize, new)
    }

    /// The block next to `b` across face `slot`, which holds cell `k`, and whether it was
    /// just added.
    #[inline]
    fn neighbour(&mut self, b: usize, slot: usize, k: Key) -> (usize, bool) {
        let n = self.neighbours[b][slot];
        if n != NONE {
            return (n as usize, false);
        }
        let (n, new) = self.block_of(k);
        self.neighbours[b][slot] = n as u32;
        self.neighbours[n][slot ^ 1] = b as u32;
        (n, new)
    }

    /// The id of block `bk`, if present.
    fn find(&self, bk: [i32; 3]) -> Option<usize> {
        self.index.get(&pack(bk)).map(|&i| i as usize)
    }
}

/// The cells a share of a scan's rays visit, per 8³ block (a worker's, see
/// [`OccupancySettings::threads`]).
#[derive(Default)]
struct VisitSet {
    grid: BlockIndex,
    masks: Vec<[u64; CELLS / 64]>,
}

impl VisitSet {
    fn added(&mut self, (b, new): (usize, bool)) -> usize {
        if new {
            self.masks.push([0; CELLS / 64]);
        }
        b
    }
}

impl Sink for VisitSet {
    #[inline]
    fn start(&mut self, k: Key) -> (usize, [u64; CELLS / 64]) {
        let b = self.grid.block_of(k);
        let b = self.added(b);
        (b, self.masks[b])
    }
    #[inline]
    fn cross(
        &mut self,
        b: usize,
        mask: [u64; CELLS / 64],
        slot: usize,
        k: Key,
    ) -> (usize, [u64; CELLS / 64]) {
        self.masks[b] = mask;
        let n = self.grid.neighbour(b, slot, k);
        let n = self.added(n);
        (n, self.masks[n])
    }
    #[inline]
    fn first(&mut self, _b: usize, _i: usize) {}
    #[inline]
    fn finish(&mut self, b: usize, mask: [u64; CELLS / 64]) {
        self.masks[b] = mask;
    }
}

/// The cells of the ray from `origin` (cell `ko`) to `end` (cell `ke`), excluding `ke`, into
/// `sink`: OctoMap's `computeRayKeys` (3-D DDA, Amanatides & Woo) with its axis choice and
/// end guard, origin cell included. Returns the cells visited for the first time. The walk
/// keeps its block and the cell's index in it, so a block lookup happens only when it
/// crosses into another block (by a neighbour link, after the first time).
fn walk<S: Sink>(
    sink: &mut S,
    origin: &Point3<f64>,
    ko: Key,
    end: &Point3<f64>,
    ke: Key,
    r: f64,
) -> usize {
    if ko == ke {
        return 0;
    }
    let d = end - origin;
    // Scaled by the largest component first: a ray of 1e-185 m across a cell border (found
    // by the fuzz target) had its squared norm underflow to 0, its direction became NaN
    // and the walk never ended.
    let big = d.amax();
    if !(big.is_finite() && big > 0.0) {
        return 0;
    }
    let length = (d / big).norm() * big;
    // A ray crosses at most this many cell borders; the walk stops there whatever the
    // rounding does.
    let most = (3.0 * (length / r + 2.0)).min(1e9) as u64;
    let mut steps = 0u64;
    let mut step = [0i32; 3];
    let mut t_max = [f64::INFINITY; 3];
    let mut t_delta = [f64::INFINITY; 3];
    // The local index moves by these per step; a step onto this cell coordinate (mod 8)
    // enters a new block.
    let mut stride = [0isize; 3];
    let mut wrap = [0i32; 3];
    let mut slot = [0usize; 3];
    for i in 0..3 {
        let di = d[i] / length;
        if di > 0.0 {
            step[i] = 1;
        } else if di < 0.0 {
            step[i] = -1;
        }
        if step[i] != 0 {
            let border = (f64::from(ko[i]) + 0.5) * r + f64::from(step[i]) * 0.5 * r;
            t_max[i] = (border - origin[i]) / di;
            t_delta[i] = r / di.abs();
        }
        stride[i] = (step[i] as isize) << (3 * i);
        wrap[i] = if step[i] > 0 { 0 } else { B - 1 };
        slot[i] = 2 * i + usize::from(step[i] > 0);
    }
    let mut n = 0;
    let (mut bi, mut vis) = sink.start(ko);
    let mut li = local(ko) as isize;
    // Scalars rather than arrays indexed by the axis: the walk is the map's hot loop.
    let [mut cx, mut cy, mut cz] = ko;
    let [mut tx, mut ty, mut tz] = t_max;
    let [dx, dy, dz] = t_delta;
    let [sx, sy, sz] = step;
    let [wx, wy, wz] = wrap;
    let [gx, gy, gz] = stride;
    let [ox, oy, oz] = slot;
    // A cell entered before `safe` ends before `length` (a chord is at most r√3), so
    // neither the end-cell test nor the guard can fire there.
    let safe = length - 1.75 * r;
    macro_rules! visit {
        () => {{
            let i = (li as usize) & (CELLS - 1);
            let (w, bit) = (i >> 6, 1u64 << (i & 63));
            if vis[w] & bit == 0 {
                vis[w] |= bit;
                sink.first(bi, i);
                n += 1;
            }
        }};
    }
    macro_rules! advance {
        ($c:ident, $t:ident, $d:ident, $s:ident, $w:ident, $g:ident, $o:ident) => {{
            let entry = $t;
            steps += 1;
            if steps > most {
                break;
            }
            $c += $s;
            $t += $d;
            if entry >= safe {
                if [cx, cy, cz] == ke {
                    break;
                }
                // OctoMap's guard: the walk can step past the end cell by rounding.
                if tx.min(ty).min(tz) > length {
                    break;
                }
            }
            if ($c & (B - 1)) == $w {
                (bi, vis) = sink.cross(bi, vis, $o, [cx, cy, cz]);
                li = local([cx, cy, cz]) as isize;
            } else {
                li += $g;
            }
        }};
    }
    // The origin's cell.
    visit!();
    loop {
        // OctoMap's choice of axis, ties included.
        if tx < ty {
            if tx < tz {
                advance!(cx, tx, dx, sx, wx, gx, ox)
            } else {
                advance!(cz, tz, dz, sz, wz, gz, oz)
            }
        } else if ty < tz {
            advance!(cy, ty, dy, sy, wy, gy, oy)
        } else {
            advance!(cz, tz, dz, sz, wz, gz, oz)
        }
        visit!();
    }
    sink.finish(bi, vis);
    n
}

fn block_cell(bk: [i32; 3], i: usize) -> Key {
    let i = i as i32;
    [
        (bk[0] << SHIFT) | (i & (B - 1)),
        (bk[1] << SHIFT) | ((i >> 3) & (B - 1)),
        (bk[2] << SHIFT) | ((i >> 6) & (B - 1)),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn block_cell_inverts_local() {
        for k in [[0, 0, 0], [-1, -9, 17], [123, -456, 789], [-8, 7, -65]] {
            let bk = [k[0] >> SHIFT, k[1] >> SHIFT, k[2] >> SHIFT];
            assert_eq!(block_cell(bk, local(k)), k);
        }
    }

    #[test]
    fn settings_are_validated() {
        for s in [
            OccupancySettings {
                resolution: 0.0,
                ..Default::default()
            },
            // A cell so coarse that a one-cell ray never ended (issue 19, D6).
            OccupancySettings {
                resolution: 1e200,
                ..Default::default()
            },
            OccupancySettings {
                prob_hit: 0.4,
                ..Default::default()
            },
            OccupancySettings {
                clamp_min: 0.6,
                ..Default::default()
            },
            OccupancySettings {
                max_age: Some(f64::NAN),
                ..Default::default()
            },
            OccupancySettings {
                max_extent: f64::INFINITY,
                ..Default::default()
            },
        ] {
            assert!(OccupancyMap::new(s).is_err(), "{s:?}");
        }
        // The coarsest accepted cell maps a cloud and finishes.
        let mut map = OccupancyMap::new(OccupancySettings {
            resolution: MAX_RESOLUTION,
            ..Default::default()
        })
        .unwrap();
        map.insert_cloud(
            &nalgebra::Point3::origin(),
            &[nalgebra::Point3::new(3.0, 1.0, 0.5)],
            0.0,
        )
        .unwrap();
    }

    /// Found by the fuzz target (`proptests/tests/fuzz.rs`): a ray of 1e-185 m across a
    /// cell border had its squared norm underflow to 0 and its walk never ended (an
    /// overflow panic in debug, a hang in release).
    #[test]
    fn a_ray_shorter_than_any_float_square_ends() {
        let mut map = OccupancyMap::new(OccupancySettings {
            resolution: 0.005,
            ..Default::default()
        })
        .unwrap();
        let origin = nalgebra::Point3::new(0.0, 4.450147717014403e-308, 5.30239915e-315);
        let end = nalgebra::Point3::new(
            5.299808824e-315,
            -2.353438279372284e-185,
            -2.3536711367180642e-185,
        );
        assert_ne!(map.key(&origin), map.key(&end));
        let stats = map.insert_cloud(&origin, &[end], 0.0).unwrap();
        assert_eq!(stats.hits, 1);
        // The origin's cell and the one the diagonal step passes through.
        assert!((1..=2).contains(&stats.misses), "{stats:?}");
    }

    /// Issue 19, D5: one point 160 km away took 3.5 s and 4.2 GB; beyond the map's extent it
    /// is skipped (and counted), the rest of the scan is mapped, and an origin beyond it is
    /// an error.
    #[test]
    fn a_point_beyond_the_extent_is_skipped_and_an_origin_beyond_it_is_an_error() {
        let mut map = OccupancyMap::new(OccupancySettings::default()).unwrap();
        let near = nalgebra::Point3::new(1.0, 0.5, 0.2);
        let stats = map
            .insert_cloud(
                &nalgebra::Point3::origin(),
                &[nalgebra::Point3::new(160e3, 0.0, 0.0), near],
                0.0,
            )
            .unwrap();
        assert_eq!((stats.skipped, stats.hits), (1, 1), "{stats:?}");
        assert_eq!(map.state(&near), CellState::Occupied);
        assert!(map
            .insert_cloud(&nalgebra::Point3::new(0.0, 0.0, 101.0), &[near], 1.0)
            .is_err());
    }
}
