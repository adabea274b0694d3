//! Gaussian interval masses: the 1-D landing distribution of a noisy,
//! clipped move on a lattice of points.
//!
//! `std` has no `erfc`: it comes from `libm` (a port of musl's, accurate
//! to about 1 ulp).

use std::f64::consts::FRAC_1_SQRT_2;

use libm::erfc;

/// P(Z > z) for a standard normal Z (z may be infinite).
fn upper_tail(z: f64) -> f64 {
    0.5 * erfc(z * FRAC_1_SQRT_2)
}

/// P(a <= X <= b) for X ~ N(mu, sigma^2), sigma > 0; `a` may be -inf and `b`
/// +inf. Computed from the tail on the side of the interval away from the
/// mean, so far-tail masses keep their relative precision.
pub(crate) fn interval_mass(a: f64, b: f64, mu: f64, sigma: f64) -> f64 {
    let za = (a - mu) / sigma;
    let zb = (b - mu) / sigma;
    let m = if za >= 0.0 {
        upper_tail(za) - upper_tail(zb)
    } else if zb <= 0.0 {
        upper_tail(-zb) - upper_tail(-za)
    } else {
        1.0 - upper_tail(-za) - upper_tail(zb)
    };
    m.max(0.0)
}

/// The distribution of `round(clip(c + delta + N(0, sigma^2)) / step)` over
/// the points `0..points` of a 1-D lattice of spacing `step` covering
/// `[0, (points - 1) step]`: the mass of the cell of width `step` around each
/// point, the clipped tails lumped onto the two border points. Entries with
/// no mass are left out; with `sigma == 0` it is the single nearest point.
pub(crate) fn landing_1d(c: f64, delta: f64, sigma: f64, step: f64, points: usize) -> Vec<(usize, f64)> {
    let last = points.saturating_sub(1);
    let max = last as f64 * step;
    let mu = c + delta;
    if sigma == 0.0 {
        let u = (mu.max(0.0).min(max) / step).round() as usize;
        return vec![(u.min(last), 1.0)];
    }
    (0..points)
        .filter_map(|u| {
            let a = if u == 0 {
                f64::NEG_INFINITY
            } else {
                (u as f64 - 0.5) * step
            };
            let b = if u == last {
                f64::INFINITY
            } else {
                (u as f64 + 0.5) * step
            };
            let m = interval_mass(a, b, mu, sigma);
            (m > 0.0).then_some((u, m))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs().max(1e-300)
    }

    #[test]
    fn erfc_matches_reference_values() {
        let cases = [
            (0.0, 1.0),
            (0.5, 0.479_500_122_186_953_5),
            (1.0, 0.157_299_207_050_285_13),
            (2.0, 0.004_677_734_981_047_266),
            (2.5, 0.000_406_952_017_444_959),
            (3.0, 2.209_049_699_858_544e-5),
            (5.0, 1.537_459_794_428_035e-12),
            (10.0, 2.088_487_583_762_545e-45),
            (-1.0, 1.842_700_792_949_715),
        ];
        for (x, want) in cases {
            let got = erfc(x);
            assert!(close(got, want, 1e-13), "erfc({x}) = {got:e}, want {want:e}");
        }
        assert_eq!(erfc(f64::INFINITY), 0.0);
        assert_eq!(erfc(f64::NEG_INFINITY), 2.0);
    }

    #[test]
    fn landing_masses_sum_to_one_and_lump_the_tails() {
        let d = landing_1d(3.8, 1.0, 0.25, 0.25, 17);
        let total: f64 = d.iter().map(|(_, m)| m).sum();
        assert!((total - 1.0).abs() < 1e-14, "{total}");
        // mu = 4.8 is past the border 4: the border point takes P(X > 3.875).
        let border = d.iter().find(|(u, _)| *u == 16).map(|(_, m)| *m).unwrap_or(0.0);
        assert!(close(border, upper_tail((3.875 - 4.8) / 0.25), 1e-12), "{border}");
        // Noise-free: the nearest point of the clipped target.
        assert_eq!(landing_1d(1.0, 1.0, 0.0, 0.5, 9), vec![(4, 1.0)]);
        assert_eq!(landing_1d(3.9, 1.0, 0.0, 0.5, 9), vec![(8, 1.0)]);
    }
}
