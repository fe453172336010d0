//! Presence (Eq. 5) and the depth slice (Eq. 6).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_core::depth::{DepthImage, DepthSampler, DiscMean, DiscMedian};
use hct_core::presence::{PresenceSettings, PresenceWindow};
use hct_proptests::confidence;
use nalgebra::Point2;
use proptest::prelude::*;

fn settings() -> impl Strategy<Value = PresenceSettings> {
    (1usize..8, 0.05f64..0.95).prop_flat_map(|(window, gamma)| {
        (Just(window), Just(gamma), 0.01f64..(window as f64 - 0.01)).prop_map(
            |(window, gamma, alpha)| PresenceSettings {
                window,
                gamma,
                alpha,
            },
        )
    })
}

proptest! {
    /// The decision flips exactly at α: a score equal to α is absent, any α below it present.
    #[test]
    fn presence_flips_exactly_at_alpha(
        s in settings(),
        history in prop::collection::vec(confidence(), 1..20),
    ) {
        let mut w = PresenceWindow::new(s).unwrap();
        for &c in &history { w.push(c).unwrap(); }
        let score = w.score();
        prop_assume!(score > 1e-6 && score < s.window as f64);
        let at = PresenceSettings { alpha: score, ..s };
        let below = PresenceSettings { alpha: score * (1.0 - 1e-9), ..s };
        for (settings, expect) in [(at, false), (below, true)] {
            let mut w2 = PresenceWindow::new(settings).unwrap();
            for &c in &history { w2.push(c).unwrap(); }
            prop_assert_eq!(w2.is_present(), expect);
        }
    }

    /// Only the last M + 1 confidences matter; a full window of c scores c · Σγ^m; raising
    /// the newest confidence never lowers the score.
    #[test]
    fn window_forgets_and_is_monotone(
        s in settings(),
        past_a in prop::collection::vec(confidence(), 0..10),
        past_b in prop::collection::vec(confidence(), 0..10),
        recent in prop::collection::vec(confidence(), 8..9),
        c in confidence(),
        bump in 0.0f64..0.5,
    ) {
        let recent = &recent[recent.len() - (s.window + 1).min(recent.len())..];
        let mut a = PresenceWindow::new(s).unwrap();
        let mut b = PresenceWindow::new(s).unwrap();
        for &x in past_a.iter().chain(recent) { a.push(x).unwrap(); }
        for &x in past_b.iter().chain(recent) { b.push(x).unwrap(); }
        if recent.len() == s.window + 1 {
            prop_assert!((a.score() - b.score()).abs() < 1e-12);
        }
        let mut full = PresenceWindow::new(s).unwrap();
        for _ in 0..=s.window { full.push(c).unwrap(); }
        prop_assert!((full.score() - c * s.full_weight()).abs() < 1e-9);
        prop_assert!(full.score() <= s.full_weight() + 1e-12);
        let mut lo = a.clone();
        let mut hi = a.clone();
        lo.push(c).unwrap();
        hi.push((c + bump).min(1.0)).unwrap();
        prop_assert!(hi.score() >= lo.score());
    }

    /// The depth slice of a constant patch is that constant, whatever holes it has.
    #[test]
    fn depth_slice_of_constant_patch_ignores_holes(
        d in 0.2f32..10.0,
        holes in prop::collection::vec((0u32..32, 0u32..24, 0u8..3), 0..200),
        cx in 2.0f64..30.0, cy in 2.0f64..22.0, r in 0.8f64..6.0,
    ) {
        let mut img = DepthImage::filled(32, 24, d).unwrap();
        for (u, v, kind) in holes {
            img.set(u, v, [0.0, f32::NAN, -1.0][kind as usize]);
        }
        let centre = Point2::new(cx, cy);
        for got in [
            DiscMean::new(r).unwrap().sample(&img, &centre).unwrap(),
            DiscMedian::new(r).unwrap().sample(&img, &centre).unwrap(),
        ] {
            match got {
                Some(x) => prop_assert_eq!(x, f64::from(d)),
                None => {
                    // Only when every pixel of the disc is a hole.
                    let mut any = false;
                    img.for_each_in_disc(&centre, r, |_| any = true).unwrap();
                    prop_assert!(!any);
                }
            }
        }
    }

    /// The depth slice lies between the smallest and largest valid depth of the disc and is
    /// never NaN, whatever the image holds.
    #[test]
    fn depth_slice_is_bounded_and_never_nan(
        values in prop::collection::vec(prop_oneof![Just(0.0f32), Just(f32::NAN), 0.2f32..10.0], 16 * 12),
        cx in -5.0f64..20.0, cy in -5.0f64..17.0, r in 0.5f64..8.0,
    ) {
        let img = DepthImage::new(16, 12, values).unwrap();
        let centre = Point2::new(cx, cy);
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        img.for_each_in_disc(&centre, r, |x| { lo = lo.min(f64::from(x)); hi = hi.max(f64::from(x)); }).unwrap();
        let got = DiscMean::new(r).unwrap().sample(&img, &centre).unwrap();
        match got {
            Some(x) => prop_assert!(x.is_finite() && x >= lo - 1e-6 && x <= hi + 1e-6),
            None => prop_assert!(lo.is_infinite()),
        }
    }
}
