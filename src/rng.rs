//! A small, portable pseudo-random generator (xoshiro256++ seeded by SplitMix64).
//!
//! bftq promises that the same seed gives the same training run, the same
//! evaluation and the same served actions, across restarts and across
//! versions of this crate. The stream is therefore defined here, in a few
//! lines, rather than borrowed from a generator whose output may change
//! between releases of a dependency.

/// xoshiro256++ (Blackman and Vigna), seeded through SplitMix64.
#[derive(Debug, Clone)]
pub struct Rng {
    s: [u64; 4],
}

/// One SplitMix64 step: used for seeding and for mixing seeds with stream ids.
pub fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Rng {
    /// A generator for `seed`.
    pub fn new(seed: u64) -> Self {
        let mut sm = seed;
        let s = [
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm),
        ];
        Rng { s }
    }

    /// An independent generator for sub-stream `stream` of `seed` (a tree index,
    /// an episode step, a worker): the same pair always gives the same stream.
    pub fn stream(seed: u64, stream: u64) -> Self {
        let mut sm = seed ^ 0xD1B5_4A32_D192_ED03;
        let a = splitmix64(&mut sm);
        let mut sm2 = stream.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ a;
        Rng::new(splitmix64(&mut sm2))
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1), with 53 bits of precision.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn uniform_in(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Uniform integer in 0..n (n > 0), without modulo bias (Lemire's method).
    pub fn below(&mut self, n: usize) -> usize {
        debug_assert!(n > 0);
        let n = n as u64;
        loop {
            let m = (self.next_u64() as u128) * (n as u128);
            let low = m as u64;
            if low >= n.wrapping_neg() % n {
                return (m >> 64) as usize;
            }
        }
    }

    /// A standard normal draw (Box-Muller; one of the pair is discarded so a
    /// draw depends only on the stream position, never on cached state).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// Index drawn from the probability vector `p` (which need not be exactly
    /// normalised: the last positive entry takes the rounding remainder).
    pub fn categorical(&mut self, p: &[f64]) -> usize {
        let total: f64 = p.iter().filter(|x| **x > 0.0).sum();
        let mut u = self.uniform() * total;
        let mut last = 0;
        for (i, &pi) in p.iter().enumerate() {
            if pi > 0.0 {
                last = i;
                if u < pi {
                    return i;
                }
                u -= pi;
            }
        }
        last
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The published outputs of the reference `splitmix64.c` (Vigna) for
    /// the state 1234567.
    #[test]
    fn splitmix64_gives_the_reference_outputs() {
        let mut state = 1_234_567;
        let got: Vec<u64> = (0..5).map(|_| splitmix64(&mut state)).collect();
        assert_eq!(
            got,
            [
                6_457_827_717_110_365_317,
                3_203_168_211_198_807_973,
                9_817_491_932_198_370_423,
                4_593_380_528_125_082_431,
                16_408_922_859_458_223_821,
            ]
        );
    }

    /// The outputs of the reference `xoshiro256plusplus.c` (Blackman and
    /// Vigna) from the state (0, 0, 0, 1).
    #[test]
    fn xoshiro256plusplus_gives_the_reference_outputs() {
        let mut r = Rng { s: [0, 0, 0, 1] };
        let got: Vec<u64> = (0..10).map(|_| r.next_u64()).collect();
        assert_eq!(
            got,
            [
                0x0000_0000_0080_0000,
                0x0000_0000_0080_0011,
                0x0002_2000_0080_0011,
                0x0002_2000_4400_0020,
                0x0002_2000_4480_08a1,
                0x0110_2100_8022_08a0,
                0x0114_0022_8420_0880,
                0x0402_8966_44a6_4095,
                0x8a14_a0a2_44ac_c891,
                0x8c88_ba46_80b2_0495,
            ]
        );
    }

    /// The streams bftq's seeds name, pinned: a change here changes every
    /// training run, evaluation and served action of every seed.
    #[test]
    fn the_seeded_streams_are_pinned() {
        let firsts = [
            Rng::new(0).next_u64(),
            Rng::stream(0, 0).next_u64(),
            Rng::stream(7, 3).next_u64(),
        ];
        assert_eq!(
            firsts,
            [
                5_987_356_902_031_041_503,
                3_413_931_625_797_219_771,
                10_511_972_432_663_503_012
            ]
        );
    }

    #[test]
    fn same_seed_same_stream_and_streams_differ() {
        let a: Vec<u64> = (0..4).map(|_| Rng::new(7).next_u64()).collect();
        assert!(a.iter().all(|x| *x == a[0]));
        let mut r1 = Rng::stream(7, 0);
        let mut r2 = Rng::stream(7, 1);
        assert_ne!(r1.next_u64(), r2.next_u64());
    }

    #[test]
    fn moments_are_right() {
        let mut r = Rng::new(42);
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let x = r.normal();
            s += x;
            s2 += x * x;
        }
        let mean = s / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.01, "var {var}");
        let mut counts = [0usize; 3];
        for _ in 0..30_000 {
            counts[r.below(3)] += 1;
        }
        assert!(counts.iter().all(|c| (*c as i64 - 10_000).abs() < 400), "{counts:?}");
    }

    #[test]
    fn categorical_respects_zero_probabilities() {
        let mut r = Rng::new(1);
        for _ in 0..1000 {
            assert_eq!(r.categorical(&[0.0, 1.0, 0.0]), 1);
        }
        let hits = (0..20_000).filter(|_| r.categorical(&[0.25, 0.0, 0.75]) == 2).count();
        assert!((hits as f64 / 20_000.0 - 0.75).abs() < 0.02);
    }
}
