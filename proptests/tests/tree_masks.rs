//! The connected tree (supplementation, joint connectivity), label images (Eq. 13 masks in
//! depth order) and robot-point removal.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::body::{BodyModel, BodyState, Keypart};
use hct_core::cloud::remove_robot;
use hct_core::depth::DiscMean;
use hct_core::geometry::Capsule;
use hct_core::keypart::{LabelImage, Trapezoid};
use hct_core::pipeline::{sense_body, BodySettings};
use hct_core::synth;
use hct_core::tree::{supplement, NodeStatus};
use hct_proptests::point;
use nalgebra::Point2;
use proptest::prelude::*;

/// Every subset of observed keyparts (all 1024) supplements to a tree rooted at the torso:
/// each non-absent node's parent is non-absent, observed nodes stay observed, and a node is
/// supplemented exactly when it is an unobserved ancestor of an observed one.
#[test]
fn supplementation_connects_every_subset() {
    for mask in 0u32..1 << Keypart::COUNT {
        let observed: [bool; Keypart::COUNT] = std::array::from_fn(|i| mask & (1 << i) != 0);
        let nodes = supplement(&observed);
        for part in Keypart::ALL {
            let i = part.index();
            let s = nodes[i];
            assert_eq!(s == NodeStatus::Observed, observed[i]);
            if s != NodeStatus::Absent {
                if let Some(p) = part.parent() {
                    assert_ne!(
                        nodes[p.index()],
                        NodeStatus::Absent,
                        "{mask:b}: {part:?} cut off"
                    );
                }
            }
            let has_observed_descendant = Keypart::ALL.iter().any(|d| {
                observed[d.index()] && {
                    let mut a = d.parent();
                    let mut hit = false;
                    while let Some(x) = a {
                        hit |= x == part;
                        a = x.parent();
                    }
                    hit
                }
            });
            assert_eq!(
                s == NodeStatus::Supplemented,
                !observed[i] && has_observed_descendant,
                "{mask:b}: {part:?}"
            );
        }
    }
}

fn trapezoid() -> impl Strategy<Value = Trapezoid> {
    (
        0usize..10,
        0.0f64..60.0,
        0.0f64..40.0,
        0.0f64..60.0,
        0.0f64..40.0,
        0.5f64..8.0,
        0.5f64..8.0,
        0.3f64..5.0,
    )
        .prop_map(|(p, ux, uy, lx, ly, hu, hl, d)| Trapezoid {
            part: Keypart::from_index(p).unwrap(),
            upper: Point2::new(ux, uy),
            lower: Point2::new(lx, ly),
            upper_half_width: hu,
            lower_half_width: hl,
            depth: d,
        })
}

proptest! {
    /// Each pixel gets at most one keypart, the nearest of the trapezoids covering it; a
    /// pixel no trapezoid covers gets none.
    #[test]
    fn labels_respect_depth_order(traps in prop::collection::vec(trapezoid(), 1..6)) {
        // Distinct depths so "nearest" is unique.
        let traps: Vec<_> = traps.iter().enumerate().map(|(i, t)| Trapezoid { depth: t.depth + 1e-3 * i as f64, ..*t }).collect();
        let img = LabelImage::draw(64, 48, &traps).unwrap();
        for v in 0..48u32 {
            for u in 0..64u32 {
                let px = Point2::new(f64::from(u), f64::from(v));
                let nearest = traps.iter().filter(|t| t.contains(&px)).min_by(|a, b| a.depth.total_cmp(&b.depth));
                prop_assert_eq!(img.get(u, v), nearest.map(|t| t.part), "pixel ({}, {})", u, v);
            }
        }
    }

    /// Robot removal drops exactly the points inside some envelope.
    #[test]
    fn robot_removal_is_exact(
        caps in prop::collection::vec((point(1.0), point(1.0), 0.01f64..0.3), 1..5),
        pts in prop::collection::vec(point(1.5), 0..200),
    ) {
        let caps: Vec<_> = caps.into_iter().map(|(a, b, r)| Capsule::new(a, b, r).unwrap()).collect();
        let kept = remove_robot(&pts, &caps);
        let expected: Vec<_> = pts.iter().copied().filter(|p| caps.iter().all(|c| c.signed_distance(p) > 0.0)).collect();
        prop_assert_eq!(&kept, &expected);
        for p in &kept {
            prop_assert!(caps.iter().all(|c| !c.contains(p)));
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// After hierarchical registration of a random synthetic person, every child's cylinder
    /// starts at its parent's joint (the head's a neck length above it).
    #[test]
    fn registered_tree_stays_connected(seed in 0u64..10_000) {
        let model = BodyModel::default();
        let f = synth::SyntheticFrame::new(seed, 2, 4).unwrap();
        let body = sense_body(&hct_core::pipeline::BodyInput { model: &model, views: &f.views(), keypoints: &f.keypoints, sampler: &DiscMean::default(), robot: &[], previous: &BodyState::default() }, &BodySettings::default()).unwrap();
        let e = body.estimate.unwrap();
        for part in Keypart::ALL.into_iter().skip(1) {
            let joint = part.joint().unwrap().position(&e.pose.keypoints);
            let c = e.pose.cylinder(part);
            let base = if part == Keypart::Head { joint + c.axis.into_inner() * model.neck_length } else { joint };
            prop_assert!((c.base - base).norm() < 1e-9, "{:?}", part);
            // Within the limits the estimate was fitted to, which are the defaults with at
            // most a forearm's twist widened to the twisted range.
            let defaults = hct_core::tree::BodyJointLimits::default();
            let limits = e.limits.of(part).unwrap();
            let d = defaults.of(part).unwrap();
            let wide = defaults.twisted(part).of(part).unwrap();
            prop_assert!(limits == d || limits == wide, "{:?}: {:?}", part, limits);
            let a = e.state.angles(part).unwrap();
            prop_assert!(a[0] >= limits[0].0 - 1e-12 && a[0] <= limits[0].1 + 1e-12);
            prop_assert!(a[1] >= limits[1].0 - 1e-12 && a[1] <= limits[1].1 + 1e-12);
        }
    }
}
