//! The user's own property tests of their parts, against their definitions.

use hct_core::depth::{DepthImage, DepthSampler};
use hct_core::fusion::{KeypointFuser, KeypointObservation};
use hct_user::{MostConfident, NearQuartile};
use nalgebra::{Point2, Point3};
use proptest::prelude::*;

proptest! {
    /// The sample is the first quartile of the depths the disc sees (at or nearer than its
    /// median); `None` exactly when the disc sees no valid depth.
    #[test]
    fn near_quartile_is_a_near_depth_of_the_disc(
        cells in proptest::collection::vec(prop_oneof![Just(0.0f32), 0.3f32..5.0], 64),
        u in 0.0f64..8.0,
        v in 0.0f64..8.0,
    ) {
        let image = DepthImage::new(8, 8, cells.clone()).unwrap();
        let sampler = NearQuartile { radius: 2.0 };
        let (cu, cv) = (u.round(), v.round());
        let mut disc: Vec<f32> = (0..64)
            .filter(|i| {
                let (x, y) = (f64::from(i % 8), f64::from(i / 8));
                (x - cu).powi(2) + (y - cv).powi(2) <= 4.0 && cells[*i as usize] > 0.0
            })
            .map(|i| cells[i as usize])
            .collect();
        disc.sort_by(f32::total_cmp);
        match sampler.sample(&image, &Point2::new(u, v)).unwrap() {
            None => prop_assert!(disc.is_empty()),
            Some(d) => {
                // The first quartile of what the disc sees: no farther than its median.
                prop_assert_eq!(d, f64::from(disc[disc.len() / 4]));
                prop_assert!(d <= f64::from(disc[disc.len() / 2]));
            }
        }
    }

    /// The fused point is the most confident camera's; nothing fused without a confident one.
    #[test]
    fn most_confident_takes_the_most_confident_view(
        obs in proptest::collection::vec((-2.0f64..2.0, -2.0f64..2.0, 0.0f64..1.0), 0..5),
    ) {
        let observations: Vec<KeypointObservation> = obs
            .iter()
            .enumerate()
            .map(|(camera, &(x, y, confidence))| KeypointObservation {
                camera,
                position: Point3::new(x, y, 1.0),
                confidence,
            })
            .collect();
        let best = observations.iter().map(|o| o.confidence).fold(0.0, f64::max);
        match MostConfident.fuse(&observations).unwrap() {
            None => prop_assert!(best == 0.0),
            Some(f) => {
                prop_assert_eq!(f.confidence, best);
                prop_assert!(observations
                    .iter()
                    .any(|o| o.confidence == best && o.position == f.position));
            }
        }
    }
}
