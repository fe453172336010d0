//! Injected validity checking (OMPL's `StateValidityChecker` and `MotionValidator`).

/// Whether a configuration is valid (within limits, collision-free, ...).
pub trait StateValidator {
    /// `true` if `q` is valid.
    fn is_valid(&self, q: &[f64]) -> bool;
}

/// A closure as a [`StateValidator`].
#[derive(Debug, Clone, Copy)]
pub struct FnState<F>(pub F);

impl<F: Fn(&[f64]) -> bool> StateValidator for FnState<F> {
    fn is_valid(&self, q: &[f64]) -> bool {
        (self.0)(q)
    }
}

impl<T: StateValidator + ?Sized> StateValidator for &T {
    fn is_valid(&self, q: &[f64]) -> bool {
        (**self).is_valid(q)
    }
}

impl<T: StateValidator + ?Sized> StateValidator for Box<T> {
    fn is_valid(&self, q: &[f64]) -> bool {
        (**self).is_valid(q)
    }
}

/// Whether the straight joint-space motion between two valid configurations is valid.
pub trait MotionValidator {
    /// `true` if every configuration on the segment `a`–`b` is valid.
    fn is_valid_motion(&self, a: &[f64], b: &[f64]) -> bool;
}

/// A motion validator that checks states along the segment at most `resolution` apart
/// (joint-space Euclidean, radians), endpoints included, bisection order (so a collision in
/// the middle is found early). A segment that would need more than [`MAX_MOTION_STEPS`]
/// states at that resolution, or whose length or resolution is not a finite positive
/// number, is invalid (it cannot be checked; conservative), so a motion across 10^12 rad
/// neither allocates gigabytes nor runs for hours.
#[derive(Debug, Clone, Copy)]
pub struct DiscreteMotion<V> {
    /// The state validator.
    pub state: V,
    /// Largest step between checked states.
    pub resolution: f64,
}

/// The most states [`DiscreteMotion`] checks on one segment.
pub const MAX_MOTION_STEPS: usize = 1 << 20;

impl<V: StateValidator> MotionValidator for DiscreteMotion<V> {
    fn is_valid_motion(&self, a: &[f64], b: &[f64]) -> bool {
        if a.len() != b.len() {
            return false;
        }
        let dist = a
            .iter()
            .zip(b)
            .map(|(x, y)| (x - y) * (x - y))
            .sum::<f64>()
            .sqrt();
        let ratio = dist / self.resolution;
        let resolution_ok = self.resolution.is_finite() && self.resolution > 0.0;
        if !(dist.is_finite() && resolution_ok && ratio <= MAX_MOTION_STEPS as f64) {
            return false;
        }
        let steps = (ratio.ceil() as usize).max(1);
        if !self.state.is_valid(b) {
            return false;
        }
        let mut q = vec![0.0; a.len()];
        // Bisection order over the interior points 1..steps.
        let mut queue = std::collections::VecDeque::from([(0usize, steps)]);
        while let Some((lo, hi)) = queue.pop_front() {
            if hi - lo < 2 {
                continue;
            }
            let mid = (lo + hi) / 2;
            let t = mid as f64 / steps as f64;
            for ((qi, x), y) in q.iter_mut().zip(a).zip(b) {
                *qi = x + (y - x) * t;
            }
            if !self.state.is_valid(&q) {
                return false;
            }
            queue.push_back((lo, mid));
            queue.push_back((mid, hi));
        }
        true
    }
}

/// State and motion validity together, as planners receive them.
pub struct Validity<'a> {
    /// States.
    pub state: &'a dyn StateValidator,
    /// Motions.
    pub motion: &'a dyn MotionValidator,
}
