//! The body estimate measured as safety needs it (issue 14): the separation error against
//! the TRUE person and the coverage of the true person's surface.
//!
//! * `d_true`: least distance between the arm's unpadded link envelopes and the simulator's
//!   own body solids ([`hct_sim::person::human_shapes`]).
//! * `d_est`: least distance between the same envelopes and the estimated body — its 17
//!   envelope cylinders (`BodyPose::envelope`: the ten keyparts, the four hands and feet, the
//!   neck and the two girdles), each grown by the padding the estimate reports for its owner
//!   ([`TreeEstimate::padding`]).
//! * separation error `d_est − d_true`: positive means the estimate claims clearance that is
//!   not there.
//! * coverage: the fraction of points sampled on the true surface (by area, points inside
//!   another body solid dropped) that lie inside the padded estimate.

use nalgebra::Point3;

use hct_core::body::{BodyPose, Keypart};
use hct_core::query::{capsule_cylinder_distance, capsule_solid_distance};
use hct_core::rng::SplitMix64;
use hct_core::shape::{Capsule, Cylinder, Solid};
use hct_core::tree::TreeEstimate;

/// Surface samples per square metre of true body surface (about 1,600 points for an adult).
pub const SAMPLES_PER_M2: f64 = 900.0;

/// Points on the outer surface of `solids`: about `density` per m² of each solid, those
/// inside another solid left out.
pub fn surface_samples(solids: &[Solid], density: f64, rng: &mut SplitMix64) -> Vec<Point3<f64>> {
    let mut out = Vec::new();
    for (i, s) in solids.iter().enumerate() {
        let n = (s.surface_area() * density).ceil() as usize;
        for p in s.surface_samples(n, rng) {
            let buried = solids
                .iter()
                .enumerate()
                .any(|(j, o)| j != i && o.signed_distance(&p) < -1e-6);
            if !buried {
                out.push(p);
            }
        }
    }
    out
}

/// Least distance between the link envelopes and the solids (`∞` if either is empty).
pub fn true_separation(links: &[Capsule], solids: &[Solid]) -> f64 {
    links
        .iter()
        .flat_map(|l| solids.iter().map(move |s| capsule_solid_distance(l, s)))
        .fold(f64::INFINITY, f64::min)
}

/// The estimate's 17 cylinders ([`BodyPose::envelope`]: 10 keyparts, the hands and feet,
/// the neck and the two girdles), each with the padding of the keypart that owns it.
pub fn padded_cylinders(est: &TreeEstimate) -> Vec<(Cylinder, f64)> {
    est.pose
        .envelope()
        .map(|(c, part)| (c, est.padding[part.index()]))
        .collect()
}

/// Least distance between the link envelopes and the padded estimate.
pub fn estimated_separation(links: &[Capsule], est: &TreeEstimate) -> f64 {
    let cyls = padded_cylinders(est);
    links
        .iter()
        .flat_map(|l| {
            cyls.iter()
                .map(move |(c, p)| capsule_cylinder_distance(l, c, *p))
        })
        .fold(f64::INFINITY, f64::min)
}

/// Fraction of `samples` inside the padded estimate (0 without samples).
pub fn coverage(samples: &[Point3<f64>], est: &TreeEstimate) -> f64 {
    if samples.is_empty() {
        return 0.0;
    }
    let cyls = padded_cylinders(est);
    let inside = samples
        .iter()
        .filter(|p| cyls.iter().any(|(c, pad)| c.signed_distance(p) <= *pad))
        .count();
    inside as f64 / samples.len() as f64
}

/// Per keypart, the padding its estimated cylinders would need to contain the true surface
/// samples nearest its true cylinders (of [`BodyPose::envelope`]: a hand or foot counts for
/// its lower limb, the neck for the head, the girdles for the torso); `None` for a keypart
/// no sample is nearest.
pub fn needed_padding(
    samples: &[Point3<f64>],
    truth: &BodyPose,
    est: &BodyPose,
) -> [Option<f64>; Keypart::COUNT] {
    let all = |pose: &BodyPose| -> Vec<(Cylinder, Keypart)> { pose.envelope().collect() };
    let (tc, ec) = (all(truth), all(est));
    let mut out = [None; Keypart::COUNT];
    for p in samples {
        let nearest = (0..tc.len())
            .min_by(|&a, &b| {
                tc[a]
                    .0
                    .signed_distance(p)
                    .total_cmp(&tc[b].0.signed_distance(p))
            })
            .unwrap_or(0);
        let need = ec[nearest].0.signed_distance(p);
        let j = ec[nearest].1.index();
        out[j] = Some(out[j].map_or(need, |v: f64| v.max(need)));
    }
    out
}
