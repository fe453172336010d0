//! Euclidean clustering against brute-force connected components (sparse clouds, dense
//! surface-like clouds, clouds far apart); the voxel filter against a plain map of voxels.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::cloud::{
    euclidean_clusters, euclidean_clusters_with, voxel_filter, voxel_filter_with, CloudScratch,
};
use hct_proptests::point;
use proptest::prelude::*;

fn brute_components(pts: &[nalgebra::Point3<f64>], tol: f64) -> Vec<Vec<usize>> {
    let n = pts.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], i: usize) -> usize {
        let mut r = i;
        while p[r] != r {
            r = p[r];
        }
        p[i] = r;
        r
    }
    for i in 0..n {
        for j in i + 1..n {
            if (pts[i] - pts[j]).norm_squared() < tol * tol {
                let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                parent[a] = b;
            }
        }
    }
    let mut groups = std::collections::BTreeMap::<usize, Vec<usize>>::new();
    for i in 0..n {
        let r = find(&mut parent, i);
        groups.entry(r).or_default().push(i);
    }
    let mut out: Vec<_> = groups.into_values().collect();
    out.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
    out
}

/// Voxel centroids the plain way: a sorted map from voxel triples to the sum of the points,
/// accumulated in input order.
fn reference_voxels(pts: &[nalgebra::Point3<f64>], voxel: f64) -> Vec<nalgebra::Point3<f64>> {
    let inv = 1.0 / voxel;
    let mut cells =
        std::collections::BTreeMap::<(i64, i64, i64), (nalgebra::Vector3<f64>, u32)>::new();
    for p in pts {
        let k = (
            (p.x * inv).floor() as i64,
            (p.y * inv).floor() as i64,
            (p.z * inv).floor() as i64,
        );
        let e = cells.entry(k).or_insert((nalgebra::Vector3::zeros(), 0));
        e.0 += p.coords;
        e.1 += 1;
    }
    cells
        .into_values()
        .map(|(s, n)| nalgebra::Point3::from(s / f64::from(n)))
        .collect()
}

/// Points on a few patches (planes and sphere caps) with jittered spacing near the tolerance,
/// so links are dense, many are near the threshold and patches nearly touch.
fn surface_cloud() -> impl Strategy<Value = (Vec<nalgebra::Point3<f64>>, f64)> {
    (
        prop::collection::vec(
            (point(0.3), 0.02f64..0.12, 0.0f64..1.0, prop::bool::ANY),
            1..5,
        ),
        0.01f64..0.04,
        any::<u64>(),
        prop::bool::ANY,
    )
        .prop_map(|(patches, tol, seed, far)| {
            let mut rng = hct_core::rng::SplitMix64::new(seed);
            let mut pts = Vec::new();
            for (k, (c, size, tilt, sphere)) in patches.into_iter().enumerate() {
                // A far patch puts the cloud's box beyond any dense grid.
                let shift = if far && k == 1 { 500.0 } else { 0.0 };
                let step = tol * 0.55;
                let n = (size / step).ceil() as i32;
                for i in -n..=n {
                    for j in -n..=n {
                        let (u, v) = (f64::from(i) * step, f64::from(j) * step);
                        let jitter =
                            |r: &mut hct_core::rng::SplitMix64| (r.uniform() - 0.5) * tol * 0.6;
                        let w = if sphere {
                            (u * u + v * v) / (2.0 * size)
                        } else {
                            tilt * u
                        };
                        pts.push(nalgebra::Point3::new(
                            c.x + u + jitter(&mut rng) + shift,
                            c.y + v + jitter(&mut rng),
                            c.z + w + jitter(&mut rng),
                        ));
                    }
                }
            }
            pts.truncate(900);
            (pts, tol)
        })
}

proptest! {
    /// Dense, surface-like clouds (the keypart clouds' shape), with and without a patch far
    /// away: the same components as brute force.
    #[test]
    fn surface_clusters_are_the_connected_components((pts, tol) in surface_cloud()) {
        prop_assert_eq!(euclidean_clusters(&pts, tol, 1).unwrap(), brute_components(&pts, tol));
    }

    /// Chains of points just beyond / just within the tolerance along a random direction:
    /// every point alone, or all one cluster (a cell too large to be "all linked" merges
    /// some of the first).
    #[test]
    fn chains_at_the_tolerance(
        start in point(1.0),
        dir in point(1.0).prop_filter("direction", |d| d.coords.norm() > 0.1),
        tol in 0.01f64..0.1,
    ) {
        let u = dir.coords.normalize();
        let chain = |gap: f64| -> Vec<nalgebra::Point3<f64>> {
            (0..300).map(|i| start + u * (tol * gap * f64::from(i))).collect()
        };
        prop_assert_eq!(euclidean_clusters(&chain(1.001), tol, 1).unwrap().len(), 300);
        prop_assert_eq!(euclidean_clusters(&chain(0.999), tol, 1).unwrap().len(), 1);
    }

    /// One scratch kept across a run of clouds of varied size and extent (stale hash slots,
    /// buffers larger than needed) gives exactly what fresh memory gives.
    #[test]
    fn a_kept_scratch_changes_nothing(
        clouds in prop::collection::vec((surface_cloud(), 0.005f64..0.05), 1..6),
    ) {
        let mut scratch = CloudScratch::default();
        let mut out = Vec::new();
        for ((pts, tol), voxel) in &clouds {
            voxel_filter_with(pts, *voxel, &mut scratch, &mut out).unwrap();
            prop_assert_eq!(&out, &voxel_filter(pts, *voxel).unwrap());
            prop_assert_eq!(
                euclidean_clusters_with(pts, *tol, 1, &mut scratch).unwrap(),
                brute_components(pts, *tol)
            );
        }
    }

    /// Centroids and their order equal a sorted map of voxels, bit for bit, on clouds with
    /// many points per voxel.
    #[test]
    fn voxel_filter_equals_a_map_of_voxels(
        pts in prop::collection::vec(point(0.2), 1..400),
        voxel in 0.005f64..0.1,
        far in prop::bool::ANY,
    ) {
        let mut pts = pts;
        if far {
            // A box too large to pack: the comparison-sort path.
            pts.push(nalgebra::Point3::new(1e9, -2e8, 1.0));
        }
        prop_assert_eq!(voxel_filter(&pts, voxel).unwrap(), reference_voxels(&pts, voxel));
    }

    /// The grid-accelerated clustering finds exactly the connected components of the
    /// "closer than the tolerance" graph.
    #[test]
    fn clusters_are_the_connected_components(
        pts in prop::collection::vec(point(0.5), 0..300),
        tol in 0.02f64..0.2,
    ) {
        prop_assert_eq!(euclidean_clusters(&pts, tol, 1).unwrap(), brute_components(&pts, tol));
    }

    /// Every voxel centroid lies in its voxel, and the number of voxels is the number of
    /// distinct occupied cells.
    #[test]
    fn voxel_centroids_stay_in_their_voxels(pts in prop::collection::vec(point(0.5), 1..300), voxel in 0.01f64..0.3) {
        let out = voxel_filter(&pts, voxel).unwrap();
        let key = |p: &nalgebra::Point3<f64>| ((p.x / voxel).floor() as i64, (p.y / voxel).floor() as i64, (p.z / voxel).floor() as i64);
        let cells: std::collections::BTreeSet<_> = pts.iter().map(key).collect();
        prop_assert_eq!(out.len(), cells.len());
        let centroid_cells: std::collections::BTreeSet<_> = out.iter().map(key).collect();
        prop_assert_eq!(centroid_cells, cells);
    }
}

/// Clouds above 2^16 points take the voxel filter's sort-the-points path, smaller ones its
/// hash path: both give the map of voxels' centroids, bit for bit.
#[test]
fn large_clouds_sort_their_points() {
    let mut rng = hct_core::rng::SplitMix64::new(11);
    let pts: Vec<nalgebra::Point3<f64>> = (0..90_000)
        .map(|_| {
            nalgebra::Point3::new(
                rng.range(-1.0, 1.0),
                rng.range(-0.5, 0.5),
                rng.range(0.0, 0.2),
            )
        })
        .collect();
    for voxel in [0.01, 0.05] {
        let got = voxel_filter(&pts, voxel).unwrap();
        assert_eq!(got, reference_voxels(&pts, voxel));
        // Fewer than 2^16 points: the hash path, same answer for that part of the cloud.
        let small = &pts[..60_000];
        assert_eq!(
            voxel_filter(small, voxel).unwrap(),
            reference_voxels(small, voxel)
        );
    }
}
