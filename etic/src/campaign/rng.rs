//! The campaign's random numbers: SplitMix64 (Steele, Lea and Flood's generator, as Vigna's
//! `splitmix64.c` writes it), one stream per system and purpose derived from the seed alone, so
//! that a system is the same whichever thread, shard or trigger selection draws it.

/// SplitMix64: 64 bits of state, a Weyl sequence through a bijective mixer. Small, fast, and
/// passes BigCrush; the campaign needs reproducible draws, not cryptographic ones.
#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
}

/// The mixer of SplitMix64 (a bijection of `u64`): also what derives one stream's seed from
/// another's.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

const GOLDEN_GAMMA: u64 = 0x9e37_79b9_7f4a_7c15;

/// What a stream is for: the plant of a system, or the trigger parameters of one trigger.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// The plant (family, dimension, matrices or formulas).
    Plant,
    /// The parameters of one trigger (its index in etm1, etm2, etm3), so a trigger's rows do not
    /// change when others are selected too.
    Trigger(u64),
}

impl SplitMix64 {
    /// The generator started at `seed` (as `splitmix64.c` with `x = seed`).
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// The stream of system `index` of the campaign with `seed`, for `stream`: a function of the
    /// three values only.
    pub fn for_system(seed: u64, index: u64, stream: Stream) -> Self {
        let purpose = match stream {
            Stream::Plant => 0,
            Stream::Trigger(k) => 1 + k,
        };
        let key = mix(mix(mix(seed ^ GOLDEN_GAMMA).wrapping_add(index)).wrapping_add(purpose));
        Self::new(key)
    }

    /// The next 64 bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GOLDEN_GAMMA);
        mix(self.state)
    }

    /// Uniform in `[0, 1)`, from the top 53 bits.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Log-uniform in `[lo, hi)` (both positive): every decade as likely.
    pub fn log_uniform(&mut self, lo: f64, hi: f64) -> f64 {
        (lo.ln() + (hi.ln() - lo.ln()) * self.unit()).exp()
    }

    /// Uniform among `0..n` (`n > 0`; the bias of the modulo is below 2^-50 for the small `n`
    /// the campaign draws).
    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n
    }

    /// `true` with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }

    /// A standard normal value (Box-Muller; the logarithm of `1 - u` never sees 0).
    pub fn normal(&mut self) -> f64 {
        let u = 1.0 - self.unit();
        let v = self.unit();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }

    /// A direction uniform on the unit sphere of dimension `n`.
    pub fn direction(&mut self, n: usize) -> Vec<f64> {
        loop {
            let v: Vec<f64> = (0..n).map(|_| self.normal()).collect();
            let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm > 1e-9 {
                return v.into_iter().map(|x| x / norm).collect();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix64_gives_the_reference_sequence() {
        // The published test vector of splitmix64.c for seed 1234567.
        let mut rng = SplitMix64::new(1_234_567);
        let expected = [
            0x599E_D017_FB08_FC85u64,
            0x2C73_F084_5854_0FA5,
            0x883E_BCE5_A3F2_7C77,
            0x3FBE_F740_E917_7B3F,
            0xE3B8_3467_08CB_5ECD,
        ];
        for e in expected {
            assert_eq!(rng.next_u64(), e);
        }
    }

    #[test]
    fn streams_depend_on_seed_index_and_purpose_only() {
        let first = |seed, index, stream| SplitMix64::for_system(seed, index, stream).next_u64();
        assert_eq!(first(1, 7, Stream::Plant), first(1, 7, Stream::Plant));
        let all = [
            first(1, 7, Stream::Plant),
            first(2, 7, Stream::Plant),
            first(1, 8, Stream::Plant),
            first(1, 7, Stream::Trigger(0)),
            first(1, 7, Stream::Trigger(1)),
        ];
        for (i, a) in all.iter().enumerate() {
            for b in &all[i + 1..] {
                assert_ne!(a, b);
            }
        }
    }

    #[test]
    fn draws_stay_in_their_ranges() {
        let mut rng = SplitMix64::new(3);
        for _ in 0..1000 {
            let u = rng.unit();
            assert!((0.0..1.0).contains(&u));
            let l = rng.log_uniform(0.1, 10.0);
            assert!((0.1..10.0 + 1e-12).contains(&l), "{l}");
            assert!(rng.below(5) < 5);
            let d = rng.direction(3);
            let n: f64 = d.iter().map(|x| x * x).sum();
            assert!((n - 1.0).abs() < 1e-12);
        }
    }
}
