//! Closed intervals of reals with outward rounding: every operation's result contains every value
//! the exact operation takes on its arguments' intervals.
//!
//! The field operations and `sqrt` round each endpoint in the safe direction exactly, with
//! error-free transformations (TwoSum, and the residual of an FMA): an endpoint is moved by one
//! ulp only where the rounded result is on the wrong side of the exact one. So exact results stay
//! thin (`[0, 1] - 1` is `[-1, 0]`, not `[-1 - ulp, ulp]`), which is what lets a box that ends at a
//! kink of `sat` or `abs` see only one side of it. Near underflow, where the error terms are not
//! exact, the endpoint is widened by one ulp unconditionally.
//!
//! `sin cos tan tanh exp log` come from the platform's libm, which does not round correctly:
//! their endpoints are widened by [`LIBM_ULPS`] ulps each way (see there why that many).
//! Unbounded intervals have infinite endpoints (the reals they hold are finite, so `0 * [-inf,
//! inf]` is `[0, 0]`).

/// Ulps each endpoint of `sin cos tan tanh exp log` is widened by. glibc documents its largest
/// known errors for these functions on x86_64 and aarch64 as at most 2 ulps (tanh; 1 for the
/// others); 4 covers twice that, so that an error counted in ulps of the neighbouring binade (half
/// as wide, where the exact result lies across a power of two from the rounded one) is covered
/// too.
#[cfg(all(
    target_os = "linux",
    target_env = "gnu",
    any(target_arch = "x86_64", target_arch = "aarch64")
))]
pub const LIBM_ULPS: u32 = 4;

/// Ulps each endpoint of `sin cos tan tanh exp log` is widened by, on a platform whose libm is
/// not glibc on x86_64 or aarch64 (whose table of known errors the 4 ulps there rest on). musl's
/// and Apple's libms derive from FreeBSD's msun, documented below 1 ulp for these functions; 16
/// is an order of magnitude above that, and rests on those libms' documentation as the 4 ulps
/// rest on glibc's. It costs a certificate nothing it shows: 3.6e-15 relative on an endpoint.
#[cfg(not(all(
    target_os = "linux",
    target_env = "gnu",
    any(target_arch = "x86_64", target_arch = "aarch64")
)))]
pub const LIBM_ULPS: u32 = 16;

/// Results below this magnitude may have underflowed, where TwoSum and FMA residuals are no
/// longer exact: their endpoints are widened by an ulp unconditionally.
const TINY: f64 = 1e-290;

/// A closed interval `[lo, hi]` of reals, `lo <= hi`; endpoints may be infinite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    /// The lower endpoint.
    pub lo: f64,
    /// The upper endpoint.
    pub hi: f64,
}

/// Why an interval operation has no bounded result to give.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DomainError {
    /// The divisor's interval contains 0.
    #[error("it divides by an interval that contains 0")]
    DivisionByZero,
    /// `log` of an interval reaching 0 or below.
    #[error("it takes log of an interval reaching 0 or below")]
    LogDomain,
    /// `sqrt` of an interval reaching below 0.
    #[error("it takes sqrt of an interval reaching below 0")]
    SqrtDomain,
    /// `tan` of an interval that may contain a pole.
    #[error("it takes tan of an interval that may contain a pole (pi/2 + k pi)")]
    TanPole,
    /// A negative power of an interval that contains 0.
    #[error("it raises an interval that contains 0 to a negative power")]
    NegativePowerOfZero,
    /// An endpoint came out NaN (e.g. `inf - inf` from two unbounded terms).
    #[error("its value is not a number there (an unbounded term minus another)")]
    NotANumber,
}

impl Interval {
    /// The interval of one real.
    pub const fn point(v: f64) -> Self {
        Interval { lo: v, hi: v }
    }

    /// `[lo, hi]`; the caller keeps `lo <= hi`.
    pub const fn new(lo: f64, hi: f64) -> Self {
        Interval { lo, hi }
    }

    /// All reals.
    pub const ENTIRE: Interval = Interval::new(f64::NEG_INFINITY, f64::INFINITY);

    /// The interval around an `f64` that stands for a decimal literal: one ulp each way, since
    /// the literal's exact value lies within half an ulp of its nearest `f64`.
    pub fn around(v: f64) -> Self {
        Interval::new(v.next_down(), v.next_up())
    }

    /// `hi - lo`, rounded up.
    pub fn width(self) -> f64 {
        sub_up(self.hi, self.lo)
    }

    /// Whether `v` lies in the interval.
    pub fn contains(self, v: f64) -> bool {
        self.lo <= v && v <= self.hi
    }

    /// The largest magnitude, `max(|lo|, |hi|)`.
    pub fn mag(self) -> f64 {
        self.lo.abs().max(self.hi.abs())
    }

    /// The midpoint (any point of the interval would do; this one is finite when the interval
    /// is bounded).
    pub fn mid(self) -> f64 {
        let m = 0.5 * self.lo + 0.5 * self.hi;
        m.clamp(self.lo, self.hi)
    }

    /// Whether both endpoints are finite.
    pub fn is_bounded(self) -> bool {
        self.lo.is_finite() && self.hi.is_finite()
    }

    fn checked(self) -> Result<Self, DomainError> {
        if self.lo.is_nan() || self.hi.is_nan() {
            Err(DomainError::NotANumber)
        } else {
            Ok(self)
        }
    }

    /// `-self`.
    pub fn negated(self) -> Self {
        Interval::new(-self.hi, -self.lo)
    }

    /// `self + o`.
    pub fn plus(self, o: Self) -> Result<Self, DomainError> {
        Interval::new(add_down(self.lo, o.lo), add_up(self.hi, o.hi)).checked()
    }

    /// `self - o`.
    pub fn minus(self, o: Self) -> Result<Self, DomainError> {
        self.plus(o.negated())
    }

    /// `self * o`.
    pub fn times(self, o: Self) -> Result<Self, DomainError> {
        self.corner_hull(o, mul_both)
    }

    /// `self / o`; an error where `o` contains 0.
    pub fn over(self, o: Self) -> Result<Self, DomainError> {
        if o.lo <= 0.0 && o.hi >= 0.0 {
            return Err(DomainError::DivisionByZero);
        }
        self.corner_hull(o, div_both)
    }

    /// The hull of `op` over the four corners of `self` x `o`, each corner's result rounded
    /// down and up by `op`: the whole range of `*` and of `/` (away from 0) on two intervals.
    fn corner_hull(self, o: Self, op: fn(f64, f64) -> (f64, f64)) -> Result<Self, DomainError> {
        let (lo, hi) = [
            (self.lo, o.lo),
            (self.lo, o.hi),
            (self.hi, o.lo),
            (self.hi, o.hi),
        ]
        .iter()
        .map(|&(a, b)| op(a, b))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (d, u)| {
            (lo.min(d), hi.max(u))
        });
        Interval::new(lo, hi).checked()
    }

    /// `self^k` for an integer `k` (even powers are never negative).
    pub fn powi(self, k: i32) -> Result<Self, DomainError> {
        if k == 0 {
            return Ok(Interval::point(1.0));
        }
        if k < 0 {
            if self.contains(0.0) {
                return Err(DomainError::NegativePowerOfZero);
            }
            return Interval::point(1.0).over(self.powi(-k)?);
        }
        let k = k as u32;
        // Powers of magnitudes, rounded each way by repeated multiplication.
        let pow = |m: f64, down: bool| -> f64 {
            let mut acc = m;
            for _ in 1..k {
                acc = if down {
                    mul_down(acc, m)
                } else {
                    mul_up(acc, m)
                };
            }
            acc
        };
        let (a, b) = (self.lo, self.hi);
        let r = if a >= 0.0 {
            Interval::new(pow(a, true), pow(b, false))
        } else if b <= 0.0 {
            if k.is_multiple_of(2) {
                Interval::new(pow(-b, true), pow(-a, false))
            } else {
                Interval::new(-pow(-a, false), -pow(-b, true))
            }
        } else if k.is_multiple_of(2) {
            Interval::new(0.0, pow(a.abs().max(b), false))
        } else {
            Interval::new(-pow(-a, false), pow(b, false))
        };
        r.checked()
    }

    /// `sqrt(self)`; an error where `self` reaches below 0.
    pub fn sqrt(self) -> Result<Self, DomainError> {
        if self.lo < 0.0 {
            return Err(DomainError::SqrtDomain);
        }
        Interval::new(sqrt_down(self.lo), sqrt_up(self.hi)).checked()
    }

    /// `|self|`.
    pub fn abs(self) -> Self {
        if self.lo >= 0.0 {
            self
        } else if self.hi <= 0.0 {
            self.negated()
        } else {
            Interval::new(0.0, self.mag())
        }
    }

    /// `min(self, o)`.
    pub fn min(self, o: Self) -> Self {
        Interval::new(self.lo.min(o.lo), self.hi.min(o.hi))
    }

    /// `max(self, o)`.
    pub fn max(self, o: Self) -> Self {
        Interval::new(self.lo.max(o.lo), self.hi.max(o.hi))
    }

    /// `sat(self)`: clamped to `[-1, 1]`.
    pub fn sat(self) -> Self {
        Interval::new(self.lo.clamp(-1.0, 1.0), self.hi.clamp(-1.0, 1.0))
    }

    /// The union of `self` and `o` (the smallest interval holding both).
    pub fn hull(self, o: Self) -> Self {
        Interval::new(self.lo.min(o.lo), self.hi.max(o.hi))
    }

    /// `Some(value)` where `self` is the one point `at`: the values IEC 60559 (C99 Annex F)
    /// requires to be exact (`sin(0) = 0`, `exp(0) = 1`, `log(1) = 0`, ...), kept thin so that
    /// `f(t, 0) = 0` can be proven by evaluating `f` at the origin.
    fn exact_at(self, at: f64, value: f64) -> Option<Self> {
        (self.lo == at && self.hi == at).then_some(Interval::point(value))
    }

    /// `exp(self)`.
    pub fn exp(self) -> Self {
        if let Some(one) = self.exact_at(0.0, 1.0) {
            return one;
        }
        Interval::new(widen_down(self.lo.exp()).max(0.0), widen_up(self.hi.exp()))
    }

    /// `log(self)`; an error where `self` reaches 0 or below.
    pub fn log(self) -> Result<Self, DomainError> {
        if self.lo <= 0.0 {
            return Err(DomainError::LogDomain);
        }
        if let Some(zero) = self.exact_at(1.0, 0.0) {
            return Ok(zero);
        }
        Ok(Interval::new(
            widen_down(self.lo.ln()),
            widen_up(self.hi.ln()),
        ))
    }

    /// `tanh(self)`.
    pub fn tanh(self) -> Self {
        if let Some(zero) = self.exact_at(0.0, 0.0) {
            return zero;
        }
        Interval::new(
            widen_down(self.lo.tanh()).max(-1.0),
            widen_up(self.hi.tanh()).min(1.0),
        )
    }

    /// `sin(self)`.
    pub fn sin(self) -> Self {
        if let Some(zero) = self.exact_at(0.0, 0.0) {
            return zero;
        }
        // sin has its maxima at pi/2 + 2 k pi and its minima at -pi/2 + 2 k pi.
        self.periodic(f64::sin, std::f64::consts::FRAC_PI_2)
    }

    /// `cos(self)`.
    pub fn cos(self) -> Self {
        if let Some(one) = self.exact_at(0.0, 1.0) {
            return one;
        }
        // cos has its maxima at 2 k pi and its minima at pi + 2 k pi.
        self.periodic(f64::cos, 0.0)
    }

    /// A `2 pi`-periodic function with its maximum 1 at `peak + 2 k pi` and its minimum -1 half a
    /// period later, monotone between: the endpoints' values, widened, and 1 or -1 wherever an
    /// extremum may lie in the interval. "May" has a margin far above the error of locating
    /// `k` in floating point, so an extremum is never missed (one just outside is sometimes
    /// counted, which only widens the result).
    fn periodic(self, f: fn(f64) -> f64, peak: f64) -> Self {
        let (a, b) = (self.lo, self.hi);
        if !self.is_bounded() || b - a >= std::f64::consts::TAU || a.abs().max(b.abs()) > 1e12 {
            return Interval::new(-1.0, 1.0);
        }
        let (fa, fb) = (f(a), f(b));
        let mut lo = widen_down(fa.min(fb)).max(-1.0);
        let mut hi = widen_up(fa.max(fb)).min(1.0);
        let margin = 1e-9 * (1.0 + a.abs().max(b.abs()));
        if extremum_within(a, b, peak, margin) {
            hi = 1.0;
        }
        if extremum_within(a, b, peak + std::f64::consts::PI, margin) {
            lo = -1.0;
        }
        Interval::new(lo, hi)
    }

    /// `tan(self)`; an error where the interval may contain a pole.
    pub fn tan(self) -> Result<Self, DomainError> {
        if let Some(zero) = self.exact_at(0.0, 0.0) {
            return Ok(zero);
        }
        let (a, b) = (self.lo, self.hi);
        if !self.is_bounded() || b - a >= std::f64::consts::PI || a.abs().max(b.abs()) > 1e12 {
            return Err(DomainError::TanPole);
        }
        let margin = 1e-9 * (1.0 + a.abs().max(b.abs()));
        let half = std::f64::consts::FRAC_PI_2;
        if extremum_within(a, b, half, margin)
            || extremum_within(a, b, half + std::f64::consts::PI, margin)
        {
            return Err(DomainError::TanPole);
        }
        Ok(Interval::new(widen_down(a.tan()), widen_up(b.tan())))
    }
}

/// Whether some `phase + 2 k pi` lies within `margin` of `[a, b]`.
fn extremum_within(a: f64, b: f64, phase: f64, margin: f64) -> bool {
    let tau = std::f64::consts::TAU;
    let k = ((a - margin - phase) / tau).ceil();
    k * tau + phase <= b + margin
}

fn widen_down(v: f64) -> f64 {
    (0..LIBM_ULPS).fold(v, |v, _| v.next_down())
}

fn widen_up(v: f64) -> f64 {
    (0..LIBM_ULPS).fold(v, |v, _| v.next_up())
}

/// Whether the rounded result `r` of finite arguments may have lost exactness to underflow or
/// overflowed: then its error term is not exact.
fn inexact_range(r: f64) -> bool {
    r.abs() < TINY || r.is_infinite()
}

/// `a + b` rounded down: TwoSum's error term says on which side of the exact sum the rounded one
/// lies.
pub fn add_down(a: f64, b: f64) -> f64 {
    let s = a + b;
    if !a.is_finite() || !b.is_finite() {
        return s;
    }
    if s.is_infinite() {
        return if s > 0.0 { f64::MAX } else { s };
    }
    if s.abs() < TINY && s != 0.0 {
        return s.next_down();
    }
    let bb = s - a;
    let err = (a - (s - bb)) + (b - bb);
    if err < 0.0 {
        s.next_down()
    } else {
        s
    }
}

/// `a + b` rounded up.
pub fn add_up(a: f64, b: f64) -> f64 {
    -add_down(-a, -b)
}

/// `a - b` rounded up.
pub fn sub_up(a: f64, b: f64) -> f64 {
    add_up(a, -b)
}

/// `a * b` rounded down and rounded up, with `0 * inf = 0` (the reals an interval holds are
/// finite): one product and the exact error term of an FMA say on which side the exact one lies.
fn mul_both(a: f64, b: f64) -> (f64, f64) {
    if a == 0.0 || b == 0.0 {
        return (0.0, 0.0);
    }
    let p = a * b;
    if !a.is_finite() || !b.is_finite() {
        return (p, p);
    }
    if inexact_range(p) {
        return widened(p);
    }
    let err = fused(a, b, -p);
    (
        if err < 0.0 { p.next_down() } else { p },
        if err > 0.0 { p.next_up() } else { p },
    )
}

/// `a / b` (`b` nonzero) rounded down and up: `a - q b` is exact, and the exact quotient is
/// `q + (a - q b) / b`. The remainder is exact only where `a` is far from underflow (its last
/// bit is then above those of `q b`): a tiny dividend, even with a quotient of ordinary size
/// (`2^-1074 / 3 2^-1074`), is widened instead.
fn div_both(a: f64, b: f64) -> (f64, f64) {
    let q = a / b;
    if a == 0.0 || !a.is_finite() || !b.is_finite() {
        return (q, q);
    }
    if inexact_range(q) || a.abs() < TINY {
        return widened(q);
    }
    let r = fused(-q, b, a);
    let above = r != 0.0 && (r > 0.0) == (b > 0.0);
    let below = r != 0.0 && !above;
    (
        if below { q.next_down() } else { q },
        if above { q.next_up() } else { q },
    )
}

/// An overflowed or possibly underflowed result of finite arguments, widened by an ulp each way
/// (an overflow to infinity is the largest `f64` on its finite side).
fn widened(r: f64) -> (f64, f64) {
    let down = if r == f64::INFINITY {
        f64::MAX
    } else {
        r.next_down()
    };
    let up = if r == f64::NEG_INFINITY {
        -f64::MAX
    } else {
        r.next_up()
    };
    (down, up)
}

/// `a * b` rounded down.
pub fn mul_down(a: f64, b: f64) -> f64 {
    mul_both(a, b).0
}

/// `a * b` rounded up.
pub fn mul_up(a: f64, b: f64) -> f64 {
    mul_both(a, b).1
}

/// `a * b + c` with one rounding. Rust's `mul_add` is exact everywhere, but without the CPU
/// feature at compile time it is a call to a software FMA, which made a third of the
/// certifier's time: the hardware instruction is used where the CPU has it (the same result).
#[inline]
fn fused(a: f64, b: f64, c: f64) -> f64 {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU has just been seen to support FMA.
            return unsafe { fused_in_hardware(a, b, c) };
        }
    }
    a.mul_add(b, c)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "fma")]
fn fused_in_hardware(a: f64, b: f64, c: f64) -> f64 {
    a.mul_add(b, c)
}

fn sqrt_down(x: f64) -> f64 {
    let s = x.sqrt();
    if x == 0.0 || x.is_infinite() {
        return s;
    }
    if s < 1e-140 {
        return s.next_down().max(0.0);
    }
    if fused(-s, s, x) < 0.0 {
        s.next_down()
    } else {
        s
    }
}

fn sqrt_up(x: f64) -> f64 {
    let s = x.sqrt();
    if x == 0.0 || x.is_infinite() {
        return s;
    }
    if s < 1e-140 {
        return s.next_up();
    }
    if fused(-s, s, x) > 0.0 {
        s.next_up()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_results_stay_thin() {
        let r = Interval::new(0.0, 1.0).minus(Interval::point(1.0)).unwrap();
        assert_eq!(r, Interval::new(-1.0, 0.0));
        let p = Interval::point(3.0).times(Interval::point(0.5)).unwrap();
        assert_eq!(p, Interval::point(1.5));
        assert_eq!(Interval::point(4.0).sqrt().unwrap(), Interval::point(2.0));
    }

    #[test]
    fn inexact_results_enclose_the_exact_one() {
        // 1/3 is not an f64: the interval must hold it strictly.
        let q = Interval::point(1.0).over(Interval::point(3.0)).unwrap();
        assert!(q.lo < q.hi && q.lo * 3.0 <= 1.0 && q.hi * 3.0 >= 1.0);
        // 0.1 + 0.2 rounds up to 0.30000000000000004; the exact sum of the two f64 is below it.
        let s = Interval::point(0.1).plus(Interval::point(0.2)).unwrap();
        assert!(s.lo < 0.1 + 0.2 && s.hi >= 0.1 + 0.2);
        let r = Interval::point(2.0).sqrt().unwrap();
        assert!(r.lo < r.hi && r.lo * r.lo <= 2.0 && r.hi * r.hi >= 2.0);
    }

    #[test]
    fn unbounded_and_zero_times_unbounded() {
        let z = Interval::point(0.0).times(Interval::ENTIRE).unwrap();
        assert_eq!(z, Interval::point(0.0));
        assert_eq!(Interval::ENTIRE.sat(), Interval::new(-1.0, 1.0));
        assert_eq!(Interval::ENTIRE.sin(), Interval::new(-1.0, 1.0));
        assert!(Interval::ENTIRE
            .minus(Interval::ENTIRE)
            .unwrap()
            .lo
            .is_infinite());
    }

    #[test]
    fn values_exact_by_iec_60559_stay_thin() {
        let (zero, one) = (Interval::point(0.0), Interval::point(1.0));
        assert_eq!(
            (zero.sin(), zero.cos(), zero.tanh(), zero.exp()),
            (zero, one, zero, one)
        );
        assert_eq!((zero.tan().unwrap(), one.log().unwrap()), (zero, zero));
        let near = Interval::point(1e-300);
        assert!(
            near.sin().lo < near.sin().hi,
            "only the exact points are thin"
        );
    }

    #[test]
    fn domain_errors() {
        let e = Interval::new(-1.0, 1.0);
        assert_eq!(
            Interval::point(1.0).over(e),
            Err(DomainError::DivisionByZero)
        );
        assert_eq!(Interval::new(0.0, 1.0).log(), Err(DomainError::LogDomain));
        assert_eq!(
            Interval::new(-1e-300, 1.0).sqrt(),
            Err(DomainError::SqrtDomain)
        );
        assert_eq!(Interval::new(1.0, 2.0).tan(), Err(DomainError::TanPole));
        assert_eq!(e.powi(-2), Err(DomainError::NegativePowerOfZero));
    }

    /// A quotient whose dividend is subnormal: the remainder `a - q b` is below the smallest
    /// subnormal, so the FMA cannot give it exactly, and it must not be read as "q is exact".
    /// The dividends and divisors are `k 2^-1074`, so the quotient's exact value is that of the
    /// integers `ka / kb`, checked by the sign of an FMA on the integers (exact in sign).
    #[test]
    fn quotients_of_subnormals_enclose_the_exact_one() {
        let unit = f64::from_bits(1);
        for ka in 1..120u32 {
            for kb in 1..120u32 {
                let (a, b) = (f64::from(ka), f64::from(kb));
                let q = Interval::point(a * unit)
                    .over(Interval::point(b * unit))
                    .unwrap();
                assert!(
                    q.lo.mul_add(b, -a) <= 0.0 && q.hi.mul_add(b, -a) >= 0.0,
                    "{ka} ulp / {kb} ulp = {q:?}"
                );
                // A normal divisor too: the dividend's smallness alone decides.
                let big = Interval::point(b * 2f64.powi(-1000));
                let q = Interval::point(a * unit).over(big).unwrap();
                let (qs_lo, qs_hi) = (q.lo * 2f64.powi(74), q.hi * 2f64.powi(74));
                assert!(
                    qs_lo.mul_add(b, -a) <= 0.0 && qs_hi.mul_add(b, -a) >= 0.0,
                    "{ka} ulp / {kb} 2^-1000 = {q:?}"
                );
            }
        }
    }

    /// A product below the normal range: its FMA residual is below the smallest subnormal and
    /// cannot be exact, so it is widened. The factors are `ka 2^-560` and `kb 2^-530`, so the
    /// exact product is `ka kb 2^-1090`, checked after scaling by `2^1090` (exact).
    #[test]
    fn products_below_the_normal_range_enclose_the_exact_one() {
        let (scale_a, scale_b) = (2f64.powi(-560), 2f64.powi(-530));
        for ka in (1..4000u32).step_by(37) {
            for kb in (1..4000u32).step_by(41) {
                let (a, b) = (f64::from(ka), f64::from(kb));
                let p = Interval::point(a * scale_a)
                    .times(Interval::point(b * scale_b))
                    .unwrap();
                let (lo, hi) = (
                    p.lo * 2f64.powi(545) * 2f64.powi(545),
                    p.hi * 2f64.powi(545) * 2f64.powi(545),
                );
                assert!(
                    lo <= a * b && a * b <= hi,
                    "{ka} 2^-560 * {kb} 2^-530 = {p:?}"
                );
            }
        }
    }

    #[test]
    fn functions_enclose_sampled_values() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..2000 {
            let a = 20.0 * next() - 10.0;
            let b = a + 5.0 * next();
            let x = Interval::new(a, b);
            for s in 0..=8 {
                let v = a + (b - a) * s as f64 / 8.0;
                assert!(x.sin().contains(v.sin()), "sin on {x:?} at {v}");
                assert!(x.cos().contains(v.cos()), "cos on {x:?} at {v}");
                assert!(x.exp().contains(v.exp()));
                assert!(x.tanh().contains(v.tanh()));
                assert!(x.sat().contains(v.clamp(-1.0, 1.0)));
                assert!(x.abs().contains(v.abs()));
                for k in 1..5 {
                    assert!(x.powi(k).unwrap().contains(v.powi(k)), "{x:?}^{k} at {v}");
                }
                if let Ok(t) = x.tan() {
                    assert!(t.contains(v.tan()), "tan on {x:?} at {v}");
                }
                if a > 0.0 {
                    assert!(x.log().unwrap().contains(v.ln()));
                    assert!(x.sqrt().unwrap().contains(v.sqrt()));
                }
            }
        }
    }
}
