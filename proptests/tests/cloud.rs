//! Euclidean clustering against brute-force connected components; the voxel filter's
//! centroids.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::cloud::{euclidean_clusters, voxel_filter};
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

proptest! {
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
