//! The occupancy map against OctoMap's semantics: a plain port of OctoMap's
//! `computeUpdate` (key sets: end points occupied, ray cells free minus the occupied ones, each
//! cell updated once per scan) gives the same log-odds in every cell over several scans; ray
//! cells form a 6-connected chain of cells the segment really crosses; the capsule query
//! equals a brute-force minimum over occupied cells.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::collections::{HashMap, HashSet};

use hct_core::geometry::Capsule;
use hct_plan::occupancy::{logit, CellState, Key, OccupancyMap, OccupancySettings};
use hct_plan::world::segment_box_distance;
use nalgebra::{Point3, Vector3};
use proptest::prelude::*;

/// OctoMap's `computeRayKeys`, written as in `OcTreeBaseImpl.hxx`.
fn ray_keys(s: &OccupancySettings, o: &Point3<f64>, e: &Point3<f64>) -> Vec<Key> {
    let r = s.resolution;
    let key = |p: &Point3<f64>| -> Key {
        [
            (p.x / r).floor() as i32,
            (p.y / r).floor() as i32,
            (p.z / r).floor() as i32,
        ]
    };
    let (ko, ke) = (key(o), key(e));
    if ko == ke {
        return vec![];
    }
    let mut out = vec![ko];
    let d = e - o;
    let length = d.norm();
    let dir = d / length;
    let mut cur = ko;
    let mut step = [0i32; 3];
    let mut t_max = [f64::MAX; 3];
    let mut t_delta = [f64::MAX; 3];
    for i in 0..3 {
        step[i] = if dir[i] > 0.0 {
            1
        } else if dir[i] < 0.0 {
            -1
        } else {
            0
        };
        if step[i] != 0 {
            let border = (f64::from(cur[i]) + 0.5) * r + f64::from(step[i]) * 0.5 * r;
            t_max[i] = (border - o[i]) / dir[i];
            t_delta[i] = r / dir[i].abs();
        }
    }
    loop {
        // OctoMap's choice of axis, ties included.
        let a = if t_max[0] < t_max[1] {
            if t_max[0] < t_max[2] {
                0
            } else {
                2
            }
        } else if t_max[1] < t_max[2] {
            1
        } else {
            2
        };
        cur[a] += step[a];
        t_max[a] += t_delta[a];
        if cur == ke {
            break;
        }
        if t_max[0].min(t_max[1]).min(t_max[2]) > length {
            break;
        }
        out.push(cur);
    }
    out
}

/// OctoMap's `insertPointCloud` on a plain hash map of log-odds.
fn reference_insert(
    s: &OccupancySettings,
    map: &mut HashMap<Key, f32>,
    o: &Point3<f64>,
    pts: &[Point3<f64>],
) {
    let key = |p: &Point3<f64>| -> Key {
        let r = s.resolution;
        [
            (p.x / r).floor() as i32,
            (p.y / r).floor() as i32,
            (p.z / r).floor() as i32,
        ]
    };
    let mut free = HashSet::new();
    let mut occ = HashSet::new();
    for p in pts {
        let d = p - o;
        let dist = d.norm();
        match s.max_range {
            Some(r) if dist > r => {
                let end = o + d * (r / dist);
                if s.free_space {
                    free.extend(ray_keys(s, o, &end));
                }
            }
            _ => {
                if s.free_space {
                    free.extend(ray_keys(s, o, p));
                }
                occ.insert(key(p));
            }
        }
    }
    let (lo, hi) = (logit(s.clamp_min) as f32, logit(s.clamp_max) as f32);
    for k in free.difference(&occ) {
        let v = map.entry(*k).or_insert(0.0);
        *v = (*v + logit(s.prob_miss) as f32).clamp(lo, hi);
    }
    for k in &occ {
        let v = map.entry(*k).or_insert(0.0);
        *v = (*v + logit(s.prob_hit) as f32).clamp(lo, hi);
    }
}

fn point() -> impl Strategy<Value = Point3<f64>> {
    (-1.0f64..1.0, -1.0f64..1.0, 0.0f64..1.5).prop_map(|(x, y, z)| Point3::new(x, y, z))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn log_odds_match_octomap_semantics(
        scans in prop::collection::vec((point(), prop::collection::vec(point(), 1..60)), 1..5),
        res in 0.03f64..0.15, free_space in any::<bool>(), range in prop::option::of(0.3f64..1.5),
        threads in 1usize..4,
    ) {
        let s = OccupancySettings { resolution: res, free_space, max_range: range, threads, ..Default::default() };
        let mut map = OccupancyMap::new(s).unwrap();
        let mut reference = HashMap::new();
        for (t, (o, pts)) in scans.iter().enumerate() {
            map.insert_cloud(o, pts, t as f64).unwrap();
            reference_insert(&s, &mut reference, o, pts);
        }
        for (k, v) in &reference {
            let got = map.log_odds_at(*k);
            prop_assert!(got.is_some(), "cell {k:?} unknown in the map, {v} in the reference");
            prop_assert!((got.unwrap() - v).abs() < 1e-5, "cell {k:?}: {got:?} vs {v}");
            let thresh = logit(s.occupancy_threshold) as f32;
            let want = if *v >= thresh { CellState::Occupied } else { CellState::Free };
            prop_assert_eq!(map.state_at(*k), want);
        }
        // And nothing else was observed.
        let occ = map.occupied();
        for k in &occ {
            prop_assert!(reference.contains_key(k));
        }
    }

    #[test]
    fn ray_cells_are_a_connected_chain_the_segment_crosses(o in point(), e in point(), res in 0.02f64..0.2) {
        let s = OccupancySettings { resolution: res, ..Default::default() };
        let cells = ray_keys(&s, &o, &e);
        // The map's own walk is checked through insertion: every ray cell is free.
        let mut map = OccupancyMap::new(s).unwrap();
        map.insert_cloud(&o, &[e], 0.0).unwrap();
        let ke = map.key(&e).unwrap();
        for (i, k) in cells.iter().enumerate() {
            if i > 0 {
                let dk: i32 = (0..3).map(|a| (k[a] - cells[i - 1][a]).abs()).sum();
                prop_assert_eq!(dk, 1, "cells {:?} -> {:?} not 6-neighbours", cells[i - 1], k);
            }
            let c = map.centre(*k);
            let d = segment_box_distance(&(o - c.coords), &(e - c.coords), &Vector3::repeat(0.5 * res));
            prop_assert!(d < 1e-9, "cell {k:?} is {d} m from the segment");
            prop_assert_ne!(*k, ke);
            prop_assert_eq!(map.state_at(*k), CellState::Free);
        }
        prop_assert_eq!(map.state_at(ke), CellState::Occupied);
        // The chain ends next to the end cell (or the walk stopped at the segment's end).
        if let Some(last) = cells.last() {
            let dk: i32 = (0..3).map(|a| (ke[a] - last[a]).abs()).sum();
            prop_assert!(dk <= 3);
        }
    }

    #[test]
    fn capsule_distance_is_the_brute_force_minimum(
        pts in prop::collection::vec(point(), 1..80), a in point(), b in point(), r in 0.0f64..0.2,
        cutoff in 0.0f64..0.6,
    ) {
        let s = OccupancySettings { resolution: 0.05, free_space: false, ..Default::default() };
        let mut map = OccupancyMap::new(s).unwrap();
        map.insert_cloud(&Point3::new(0.0, 0.0, 3.0), &pts, 0.0).unwrap();
        let c = Capsule::new(a, b, r).unwrap();
        let mut brute = f64::INFINITY;
        for k in map.occupied() {
            let ctr = map.centre(k);
            brute = brute.min(
                segment_box_distance(&(a - ctr.coords), &(b - ctr.coords), &Vector3::repeat(0.025)) - r,
            );
        }
        let got = map.capsule_distance(&c, cutoff);
        if brute <= 0.0 {
            prop_assert!(got <= 0.0, "brute {brute}, got {got}");
        } else if brute <= cutoff {
            prop_assert!((got - brute).abs() < 1e-9, "brute {brute}, got {got}");
        } else {
            prop_assert!(got == f64::INFINITY, "brute {brute} > cutoff {cutoff}, got {got}");
        }
    }
}
