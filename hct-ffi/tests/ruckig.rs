//! ruckig retiming, for real: limits at every sample, ends at the goal at rest, starts from
//! a moving state, never a colliding sample (stops at waypoints where passing through would
//! cut a corner), bad input rejected.
#![cfg(feature = "ruckig")]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use hct_ffi::ruckig::RuckigSmoother;
use hct_plan::smooth::limit_ratio;
use hct_plan::{FnState, JointState, KinematicLimits, SmoothStatus, TrajectorySmoother};

fn free(_: &[f64]) -> bool {
    true
}

const BEND: [[f64; 2]; 3] = [[0.0, 0.0], [0.0, 1.0], [0.8, 1.6]];

/// A corridor 2 cm wide around the polyline `BEND` (a 37° bend): anything that leaves the
/// straight segments by more than 1 cm collides.
fn corridor(q: &[f64]) -> bool {
    BEND.windows(2).any(|w| {
        let (a, b) = (w[0], w[1]);
        let d = [b[0] - a[0], b[1] - a[1]];
        let t = (((q[0] - a[0]) * d[0] + (q[1] - a[1]) * d[1]) / (d[0] * d[0] + d[1] * d[1]))
            .clamp(0.0, 1.0);
        (q[0] - a[0] - t * d[0]).hypot(q[1] - a[1] - t * d[1]) <= 0.01
    })
}

fn check_trajectory(
    t: &hct_plan::TimedTrajectory,
    limits: &KinematicLimits,
    goal: &[f64],
    valid: fn(&[f64]) -> bool,
) {
    let (v, a, j) = limit_ratio(t, limits);
    assert!(
        v <= 1.0 + 1e-6 && a <= 1.0 + 1e-6,
        "velocity {v}, acceleration {a}"
    );
    // Jerk by finite differences of accelerations one period apart.
    assert!(j <= 1.0 + 1e-3, "jerk {j}");
    let end = t.samples.last().unwrap();
    for (x, g) in end.position.iter().zip(goal) {
        assert!(
            (x - g).abs() < 1e-9,
            "ends at {:?}, goal {goal:?}",
            end.position
        );
    }
    assert!(end
        .velocity
        .iter()
        .chain(&end.acceleration)
        .all(|x| x.abs() < 1e-9));
    assert!(t.samples.iter().all(|s| valid(&s.position)));
    let n = t.samples.len();
    assert!(
        ((n - 2) as f64) * t.period <= t.duration + 1e-9 && t.duration <= (n as f64) * t.period
    );
}

#[test]
fn passes_through_waypoints_within_limits_and_ends_at_rest() {
    let path = vec![
        vec![0.0, 0.0],
        vec![0.5, 0.1],
        vec![1.0, 0.0],
        vec![1.2, 0.6],
    ];
    let limits = KinematicLimits::uniform(2, 1.0, 2.0, 10.0);
    let r = RuckigSmoother::default()
        .retime(
            &path,
            &JointState::at_rest(&path[0]),
            &limits,
            0.004,
            &FnState(free),
        )
        .unwrap();
    assert_eq!(r.status, SmoothStatus::Smooth);
    check_trajectory(&r.trajectory, &limits, &path[3], free);
    // Passing through is faster than stopping at every waypoint.
    let stop_all = RuckigSmoother { pass_through: 1e-9 }
        .retime(
            &path,
            &JointState::at_rest(&path[0]),
            &limits,
            0.004,
            &FnState(free),
        )
        .unwrap();
    assert!(r.trajectory.duration < stop_all.trajectory.duration);
}

#[test]
fn starts_from_a_moving_state() {
    let path = vec![
        vec![0.0, 0.0, 0.0],
        vec![0.4, -0.3, 0.2],
        vec![0.8, 0.1, -0.1],
    ];
    let limits = KinematicLimits {
        velocity: vec![1.0, 1.5, 2.0],
        acceleration: vec![3.0, 3.0, 4.0],
        jerk: vec![20.0, 30.0, 40.0],
    };
    let start = JointState {
        position: path[0].clone(),
        velocity: vec![-0.5, 0.8, 0.3],
        acceleration: vec![0.5, -1.0, 0.0],
    };
    let r = RuckigSmoother::default()
        .retime(&path, &start, &limits, 0.002, &FnState(free))
        .unwrap();
    assert!(r.status.is_executable());
    check_trajectory(&r.trajectory, &limits, &path[2], free);
    let s0 = &r.trajectory.samples[0];
    assert_eq!(s0.velocity, start.velocity);
}

#[test]
fn stops_at_a_corner_rather_than_cutting_it() {
    // Passing through the bend at speed leaves the 2 cm corridor.
    let path: Vec<Vec<f64>> = BEND.iter().map(|p| p.to_vec()).collect();
    let limits = KinematicLimits::uniform(2, 2.0, 3.0, 50.0);
    let smoother = &mut RuckigSmoother { pass_through: 1.0 };
    let r = smoother
        .retime(
            &path,
            &JointState::at_rest(&path[0]),
            &limits,
            0.002,
            &FnState(corridor),
        )
        .unwrap();
    assert_eq!(r.status, SmoothStatus::StopsAt(vec![1]));
    check_trajectory(&r.trajectory, &limits, &path[2], corridor);
}

#[test]
fn bad_input_is_an_error() {
    let limits = KinematicLimits::uniform(2, 1.0, 1.0, 1.0);
    let s = &mut RuckigSmoother::default();
    let at = JointState::at_rest(&[0.0, 0.0]);
    let ok = vec![vec![0.0, 0.0], vec![1.0, 1.0]];
    assert!(s.retime(&[], &at, &limits, 0.01, &FnState(free)).is_err());
    assert!(s.retime(&ok, &at, &limits, 0.0, &FnState(free)).is_err());
    assert!(s
        .retime(
            &ok,
            &JointState::at_rest(&[0.5, 0.0]),
            &limits,
            0.01,
            &FnState(free)
        )
        .is_err());
    assert!(s
        .retime(
            &[vec![0.0, 0.0], vec![1.0]],
            &at,
            &limits,
            0.01,
            &FnState(free)
        )
        .is_err());
    let zero = KinematicLimits::uniform(2, 1.0, 0.0, 1.0);
    assert!(s.retime(&ok, &at, &zero, 0.01, &FnState(free)).is_err());
    let nan = vec![vec![0.0, 0.0], vec![f64::NAN, 1.0]];
    assert!(s.retime(&nan, &at, &limits, 0.01, &FnState(free)).is_err());
    assert!(RuckigSmoother { pass_through: 1.5 }
        .retime(&ok, &at, &limits, 0.01, &FnState(free))
        .is_err());
}

#[test]
fn rest_to_rest_segments_are_straight_whatever_the_limits() {
    // The fallback relies on rest-to-rest segments staying on the checked path.
    let limits = KinematicLimits {
        velocity: vec![2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61],
        acceleration: vec![5.0; 7],
        jerk: vec![50.0; 7],
    };
    let mut rng = hct_geom::rng::SplitMix64::new(3);
    for _ in 0..50 {
        let a: Vec<f64> = (0..7).map(|_| rng.range(-2.0, 2.0)).collect();
        let b: Vec<f64> = (0..7).map(|_| rng.range(-2.0, 2.0)).collect();
        let path = vec![a.clone(), b.clone()];
        let r = RuckigSmoother::default()
            .retime(
                &path,
                &JointState::at_rest(&a),
                &limits,
                0.004,
                &FnState(free),
            )
            .unwrap();
        let ab: Vec<f64> = a.iter().zip(&b).map(|(x, y)| y - x).collect();
        let l2: f64 = ab.iter().map(|x| x * x).sum();
        for s in &r.trajectory.samples {
            let aq: Vec<f64> = a.iter().zip(&s.position).map(|(x, y)| y - x).collect();
            let t = ab.iter().zip(&aq).map(|(x, y)| x * y).sum::<f64>() / l2;
            let off = ab
                .iter()
                .zip(&aq)
                .map(|(x, y)| (y - t * x).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(off < 1e-9, "{off} rad off the segment");
        }
    }
}
