//! Small numeric helpers shared by the hot loops.

/// `floor(x)` as an integer without a libm call (baseline x86-64 has no rounding
/// instruction, so `f64::floor` is a function call); saturates like `as` outside `i64`.
#[inline]
pub fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) > x {
        // Saturating: below i64::MIN, `t` is i64::MIN already (found by the fuzz target).
        t.saturating_sub(1)
    } else {
        t
    }
}

/// `ceil(x)` as an integer without a libm call; saturates like `as` outside `i64`.
#[inline]
pub fn ceil_i64(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) < x {
        t.saturating_add(1)
    } else {
        t
    }
}

/// `floor(x)` for `|x| < 2^51`, branch-free: adding `1.5·2^52` rounds `x` to the nearest
/// integer exactly and leaves it in the low mantissa bits; one compare corrects the rounding
/// to a floor. Callers guarantee the range (outside it the result is meaningless, though
/// never undefined).
#[inline]
pub fn floor_bounded(x: f64) -> i64 {
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    let y = x + MAGIC;
    let nearest = y - MAGIC;
    (y.to_bits() as i64).wrapping_sub(MAGIC.to_bits() as i64) - i64::from(nearest > x)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Found by the fuzz target (`proptests/tests/fuzz.rs`, a trapezoid corner at -9e18 px
    /// in `LabelImage::draw`): below `i64::MIN` the correction overflowed.
    #[test]
    fn floor_and_ceil_saturate_far_outside_i64() {
        assert_eq!(floor_i64(-1e19), i64::MIN);
        assert_eq!(floor_i64(f64::NEG_INFINITY), i64::MIN);
        assert_eq!(ceil_i64(1e19), i64::MAX);
        assert_eq!(ceil_i64(f64::INFINITY), i64::MAX);
        assert_eq!(floor_i64(f64::NAN), 0);
        assert_eq!((floor_i64(-2.5), ceil_i64(-2.5)), (-3, -2));
    }

    #[test]
    fn bounded_floor_matches_libm() {
        let mut xs = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.5,
            -1.5,
            2.5,
            -2.5,
            1e-300,
            -1e-300,
            1125899906842623.5,
            -1125899906842623.5,
            2251799813685247.0,
            -2251799813685247.0,
        ];
        for k in -2000..2000 {
            let b = f64::from(k) * 0.37;
            xs.extend([
                b,
                b.next_up(),
                b.next_down(),
                f64::from(k),
                f64::from(k).next_down(),
            ]);
        }
        for x in xs {
            assert_eq!(floor_bounded(x), x.floor() as i64, "{x:e}");
        }
    }

    #[test]
    fn matches_libm() {
        for x in [
            -2.5,
            -2.0,
            -1e-300,
            -0.0,
            0.0,
            0.3,
            1.0,
            1.5,
            1e15 + 0.5,
            -7.999999,
        ] {
            assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
            assert_eq!(ceil_i64(x), x.ceil() as i64, "{x}");
        }
    }
}
