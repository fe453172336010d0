//! Small numeric helpers shared by the hot loops.

/// `floor(x)` as an integer without a libm call (baseline x86-64 has no rounding
/// instruction, so `f64::floor` is a function call); saturates like `as` outside `i64`.
#[inline]
pub fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) > x {
        t - 1
    } else {
        t
    }
}

/// `ceil(x)` as an integer without a libm call; saturates like `as` outside `i64`.
#[inline]
pub fn ceil_i64(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) < x {
        t + 1
    } else {
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
