//! Dormand-Prince 8(5,3), Hairer's DOP853: the step with its error estimate and step control, and
//! the 7th-order dense output `contd8`, for [`Integrator`](super::Integrator) with
//! [`Method::Dop853`](super::Method::Dop853).
//!
//! Coefficients: E. Hairer, S. P. Norsett, G. Wanner, *Solving Ordinary Differential Equations I*,
//! 2nd ed., Springer 1993, Section II.10 (the method of Dormand and Prince, 1980, and its dense
//! output), as published in Hairer's Fortran code `dop853.f` (version of 2004-10-11, the
//! `dop853_coefficients` of SciPy carry the same digits), typed in with every digit published.
//! The nodes `c_i` are not needed: the plants are autonomous, `x' = f(x)`.

// The digits are kept as published, beyond what an f64 holds, so they can be checked against
// the source line by line.
#![allow(clippy::excessive_precision)]

use super::{DenseSegment, Integrator, StepError};
use crate::model::{Plant, State};

// The 12 stages: a_ij of stage i (1-based, Hairer's names), then the weights b_i of the
// 8th-order solution (row 13 of the tableau).
const A2_1: f64 = 5.26001519587677318785587544488e-2;
const A3_1: f64 = 1.97250569845378994544595329183e-2;
const A3_2: f64 = 5.91751709536136983633785987549e-2;
const A4_1: f64 = 2.95875854768068491816892993775e-2;
const A4_3: f64 = 8.87627564304205475450678981324e-2;
const A5_1: f64 = 2.41365134159266685502369798665e-1;
const A5_3: f64 = -8.84549479328286085344864962717e-1;
const A5_4: f64 = 9.24834003261792003115737966543e-1;
const A6_1: f64 = 3.7037037037037037037037037037e-2;
const A6_4: f64 = 1.70828608729473871279604482173e-1;
const A6_5: f64 = 1.25467687566822425016691814123e-1;
const A7_1: f64 = 3.7109375e-2;
const A7_4: f64 = 1.70252211019544039314978060272e-1;
const A7_5: f64 = 6.02165389804559606850219397283e-2;
const A7_6: f64 = -1.7578125e-2;
const A8_1: f64 = 3.70920001185047927108779319836e-2;
const A8_4: f64 = 1.70383925712239993810214054705e-1;
const A8_5: f64 = 1.07262030446373284651809199168e-1;
const A8_6: f64 = -1.53194377486244017527936158236e-2;
const A8_7: f64 = 8.27378916381402288758473766002e-3;
const A9_1: f64 = 6.24110958716075717114429577812e-1;
const A9_4: f64 = -3.36089262944694129406857109825;
const A9_5: f64 = -8.68219346841726006818189891453e-1;
const A9_6: f64 = 2.75920996994467083049415600797e1;
const A9_7: f64 = 2.01540675504778934086186788979e1;
const A9_8: f64 = -4.34898841810699588477366255144e1;
const A10_1: f64 = 4.77662536438264365890433908527e-1;
const A10_4: f64 = -2.48811461997166764192642586468;
const A10_5: f64 = -5.90290826836842996371446475743e-1;
const A10_6: f64 = 2.12300514481811942347288949897e1;
const A10_7: f64 = 1.52792336328824235832596922938e1;
const A10_8: f64 = -3.32882109689848629194453265587e1;
const A10_9: f64 = -2.03312017085086261358222928593e-2;
const A11_1: f64 = -9.3714243008598732571704021658e-1;
const A11_4: f64 = 5.18637242884406370830023853209;
const A11_5: f64 = 1.09143734899672957818500254654;
const A11_6: f64 = -8.14978701074692612513997267357;
const A11_7: f64 = -1.85200656599969598641566180701e1;
const A11_8: f64 = 2.27394870993505042818970056734e1;
const A11_9: f64 = 2.49360555267965238987089396762;
const A11_10: f64 = -3.0467644718982195003823669022;
const A12_1: f64 = 2.27331014751653820792359768449;
const A12_4: f64 = -1.05344954667372501984066689879e1;
const A12_5: f64 = -2.00087205822486249909675718444;
const A12_6: f64 = -1.79589318631187989172765950534e1;
const A12_7: f64 = 2.79488845294199600508499808837e1;
const A12_8: f64 = -2.85899827713502369474065508674;
const A12_9: f64 = -8.87285693353062954433549289258;
const A12_10: f64 = 1.23605671757943030647266201528e1;
const A12_11: f64 = 6.43392746015763530355970484046e-1;
const B1: f64 = 5.42937341165687622380535766363e-2;
const B6: f64 = 4.45031289275240888144113950566;
const B7: f64 = 1.89151789931450038304281599044;
const B8: f64 = -5.8012039600105847814672114227;
const B9: f64 = 3.1116436695781989440891606237e-1;
const B10: f64 = -1.52160949662516078556178806805e-1;
const B11: f64 = 2.01365400804030348374776537501e-1;
const B12: f64 = 4.47106157277725905176885569043e-2;
// The 3rd-order embedded solution's weights (bhh1..bhh3, on stages 1, 9 and 12).
const BHH1: f64 = 0.244094488188976377952755905512; // stage 1
const BHH2: f64 = 0.733846688281611857341361741547; // stage 9
const BHH3: f64 = 0.220588235294117647058823529412e-1; // stage 12
                                                       // The 5th-order error estimate's weights (er1, er6..er12).
const ER1: f64 = 0.1312004499419488073250102996e-1;
const ER6: f64 = -0.1225156446376204440720569753e+1;
const ER7: f64 = -0.4957589496572501915214079952;
const ER8: f64 = 0.1664377182454986536961530415e+1;
const ER9: f64 = -0.3503288487499736816886487290;
const ER10: f64 = 0.3341791187130174790297318841;
const ER11: f64 = 0.8192320648511571246570742613e-1;
const ER12: f64 = -0.2235530786388629525884427845e-1;
// The dense output's three extra stages (14..16; stage 13 is f at the step's end).
const A14_1: f64 = 5.61675022830479523392909219681e-2;
const A14_7: f64 = 2.53500210216624811088794765333e-1;
const A14_8: f64 = -2.46239037470802489917441475441e-1;
const A14_9: f64 = -1.24191423263816360469010140626e-1;
const A14_10: f64 = 1.5329179827876569731206322685e-1;
const A14_11: f64 = 8.20105229563468988491666602057e-3;
const A14_12: f64 = 7.56789766054569976138603589584e-3;
const A14_13: f64 = -8.298e-3;
const A15_1: f64 = 3.18346481635021405060768473261e-2;
const A15_6: f64 = 2.83009096723667755288322961402e-2;
const A15_7: f64 = 5.35419883074385676223797384372e-2;
const A15_8: f64 = -5.49237485713909884646569340306e-2;
const A15_11: f64 = -1.08347328697249322858509316994e-4;
const A15_12: f64 = 3.82571090835658412954920192323e-4;
const A15_13: f64 = -3.40465008687404560802977114492e-4;
const A15_14: f64 = 1.41312443674632500278074618366e-1;
const A16_1: f64 = -4.28896301583791923408573538692e-1;
const A16_6: f64 = -4.69762141536116384314449447206;
const A16_7: f64 = 7.68342119606259904184240953878;
const A16_8: f64 = 4.06898981839711007970213554331;
const A16_9: f64 = 3.56727187455281109270669543021e-1;
const A16_13: f64 = -1.39902416515901462129418009734e-3;
const A16_14: f64 = 2.9475147891527723389556272149;
const A16_15: f64 = -9.15095847217987001081870187138;
// The dense output's coefficients d_ij of cont(5..8) (Hairer's d4j..d7j).
const D4_1: f64 = -0.84289382761090128651353491142e+1;
const D4_6: f64 = 0.56671495351937776962531783590;
const D4_7: f64 = -0.30689499459498916912797304727e+1;
const D4_8: f64 = 0.23846676565120698287728149680e+1;
const D4_9: f64 = 0.21170345824450282767155149946e+1;
const D4_10: f64 = -0.87139158377797299206789907490;
const D4_11: f64 = 0.22404374302607882758541771650e+1;
const D4_12: f64 = 0.63157877876946881815570249290;
const D4_13: f64 = -0.88990336451333310820698117400e-1;
const D4_14: f64 = 0.18148505520854727256656404962e+2;
const D4_15: f64 = -0.91946323924783554000451984436e+1;
const D4_16: f64 = -0.44360363875948939664310572000e+1;
const D5_1: f64 = 0.10427508642579134603413151009e+2;
const D5_6: f64 = 0.24228349177525818288430175319e+3;
const D5_7: f64 = 0.16520045171727028198505394887e+3;
const D5_8: f64 = -0.37454675472269020279518312152e+3;
const D5_9: f64 = -0.22113666853125306036270938578e+2;
const D5_10: f64 = 0.77334326684722638389603898808e+1;
const D5_11: f64 = -0.30674084731089398182061213626e+2;
const D5_12: f64 = -0.93321305264302278729567221706e+1;
const D5_13: f64 = 0.15697238121770843886131091075e+2;
const D5_14: f64 = -0.31139403219565177677282850411e+2;
const D5_15: f64 = -0.93529243588444783865713862664e+1;
const D5_16: f64 = 0.35816841486394083752465898540e+2;
const D6_1: f64 = 0.19985053242002433820987653617e+2;
const D6_6: f64 = -0.38703730874935176555105901742e+3;
const D6_7: f64 = -0.18917813819516756882830838328e+3;
const D6_8: f64 = 0.52780815920542364900561016686e+3;
const D6_9: f64 = -0.11573902539959630126141871134e+2;
const D6_10: f64 = 0.68812326946963000169666922661e+1;
const D6_11: f64 = -0.10006050966910838403183860980e+1;
const D6_12: f64 = 0.77771377980534432092869265740;
const D6_13: f64 = -0.27782057523535084065932004339e+1;
const D6_14: f64 = -0.60196695231264120758267380846e+2;
const D6_15: f64 = 0.84320405506677161018159903784e+2;
const D6_16: f64 = 0.11992291136182789328035130030e+2;
const D7_1: f64 = -0.25693933462703749003312586129e+2;
const D7_6: f64 = -0.15418974869023643374053993627e+3;
const D7_7: f64 = -0.23152937917604549567536039109e+3;
const D7_8: f64 = 0.35763911791061412378285349910e+3;
const D7_9: f64 = 0.93405324183624310003907691704e+2;
const D7_10: f64 = -0.37458323136451633156875139351e+2;
const D7_11: f64 = 0.10409964950896230045147246184e+3;
const D7_12: f64 = 0.29840293426660503123344363579e+2;
const D7_13: f64 = -0.43533456590011143754432175058e+2;
const D7_14: f64 = 0.96324553959188282948394950600e+2;
const D7_15: f64 = -0.39177261675615439165231486172e+2;
const D7_16: f64 = -0.14972683625798562581422125276e+3;

// Step-size control as in Hairer's DOP853 defaults: safety factor 0.9, the step grows at most
// 6-fold and shrinks at most 3-fold, no Lund stabilisation (beta = 0).
const SAFETY: f64 = 0.9;
const MAX_GROWTH: f64 = 6.0;
const MAX_SHRINK: f64 = 1.0 / 0.333;
const EXPO1: f64 = 1.0 / 8.0;

/// One step's twelve stages.
struct Stages<const N: usize> {
    k: [State<N>; 12],
}

impl<const N: usize, const K: usize> Integrator<N, K> {
    /// The twelve stages of a step of size `h` from `(x, k1)`.
    fn dop853_stages<P: Plant<N>>(&mut self, plant: &P, x: &State<N>, h: f64) -> Stages<N> {
        let mut k = [State::zeros(); 12];
        k[0] = self.dx;
        let stage = |me: &mut Self, k: &mut [State<N>; 12], i: usize, incr: State<N>| {
            let mut out = State::zeros();
            me.eval(plant, &(x + incr * h), &mut out);
            k[i] = out;
        };
        let i2 = k[0] * A2_1;
        stage(self, &mut k, 1, i2);
        let i3 = k[0] * A3_1 + k[1] * A3_2;
        stage(self, &mut k, 2, i3);
        let i4 = k[0] * A4_1 + k[2] * A4_3;
        stage(self, &mut k, 3, i4);
        let i5 = k[0] * A5_1 + k[2] * A5_3 + k[3] * A5_4;
        stage(self, &mut k, 4, i5);
        let i6 = k[0] * A6_1 + k[3] * A6_4 + k[4] * A6_5;
        stage(self, &mut k, 5, i6);
        let i7 = k[0] * A7_1 + k[3] * A7_4 + k[4] * A7_5 + k[5] * A7_6;
        stage(self, &mut k, 6, i7);
        let i8 = k[0] * A8_1 + k[3] * A8_4 + k[4] * A8_5 + k[5] * A8_6 + k[6] * A8_7;
        stage(self, &mut k, 7, i8);
        let i9 = k[0] * A9_1 + k[3] * A9_4 + k[4] * A9_5 + k[5] * A9_6 + k[6] * A9_7 + k[7] * A9_8;
        stage(self, &mut k, 8, i9);
        let i10 = k[0] * A10_1
            + k[3] * A10_4
            + k[4] * A10_5
            + k[5] * A10_6
            + k[6] * A10_7
            + k[7] * A10_8
            + k[8] * A10_9;
        stage(self, &mut k, 9, i10);
        let i11 = k[0] * A11_1
            + k[3] * A11_4
            + k[4] * A11_5
            + k[5] * A11_6
            + k[6] * A11_7
            + k[7] * A11_8
            + k[8] * A11_9
            + k[9] * A11_10;
        stage(self, &mut k, 10, i11);
        let i12 = k[0] * A12_1
            + k[3] * A12_4
            + k[4] * A12_5
            + k[5] * A12_6
            + k[6] * A12_7
            + k[7] * A12_8
            + k[8] * A12_9
            + k[9] * A12_10
            + k[10] * A12_11;
        stage(self, &mut k, 11, i12);
        Stages { k }
    }

    /// The error norm of a step of size `h` from `x` to `x_new` (`incr = (x_new - x) / h`):
    /// Hairer's blend of the 5th- and 3rd-order estimates, which keeps the 8th-order step's
    /// estimate reliable where the 5th-order one alone would underestimate it.
    fn dop853_error(
        &self,
        s: &Stages<N>,
        incr: &State<N>,
        x: &State<N>,
        x_new: &State<N>,
        h: f64,
    ) -> f64 {
        let k = &s.k;
        let err5 = k[0] * ER1
            + k[5] * ER6
            + k[6] * ER7
            + k[7] * ER8
            + k[8] * ER9
            + k[9] * ER10
            + k[10] * ER11
            + k[11] * ER12;
        let err3 = incr - k[0] * BHH1 - k[8] * BHH2 - k[11] * BHH3;
        let sk = self.error_scale(x, x_new);
        let e5 = err5.component_div(&sk).norm_squared();
        let e3 = err3.component_div(&sk).norm_squared();
        let deno = e5 + 0.01 * e3;
        let deno = if deno > 0.0 { deno } else { 1.0 };
        h.abs() * e5 * (1.0 / (N as f64 * deno)).sqrt()
    }

    /// The accepted step's `contd8` coefficients; `k13 = f(x_new)`. Takes the three extra
    /// evaluations of `f` the 7th-order interpolant needs.
    fn dop853_dense<P: Plant<N>>(
        &mut self,
        plant: &P,
        s: &Stages<N>,
        x: &State<N>,
        x_new: &State<N>,
        k13: &State<N>,
        h: f64,
    ) -> [State<N>; 8] {
        let k = &s.k;
        let mut k14 = State::zeros();
        let mut k15 = State::zeros();
        let mut k16 = State::zeros();
        let i14 = k[0] * A14_1
            + k[6] * A14_7
            + k[7] * A14_8
            + k[8] * A14_9
            + k[9] * A14_10
            + k[10] * A14_11
            + k[11] * A14_12
            + k13 * A14_13;
        self.eval(plant, &(x + i14 * h), &mut k14);
        let i15 = k[0] * A15_1
            + k[5] * A15_6
            + k[6] * A15_7
            + k[7] * A15_8
            + k[10] * A15_11
            + k[11] * A15_12
            + k13 * A15_13
            + k14 * A15_14;
        self.eval(plant, &(x + i15 * h), &mut k15);
        let i16 = k[0] * A16_1
            + k[5] * A16_6
            + k[6] * A16_7
            + k[7] * A16_8
            + k[8] * A16_9
            + k13 * A16_13
            + k14 * A16_14
            + k15 * A16_15;
        self.eval(plant, &(x + i16 * h), &mut k16);
        let ydiff = x_new - x;
        let bspl = k[0] * h - ydiff;
        let d = |d1: f64, d: [f64; 11]| {
            (k[0] * d1
                + k[5] * d[0]
                + k[6] * d[1]
                + k[7] * d[2]
                + k[8] * d[3]
                + k[9] * d[4]
                + k[10] * d[5]
                + k[11] * d[6]
                + k13 * d[7]
                + k14 * d[8]
                + k15 * d[9]
                + k16 * d[10])
                * h
        };
        [
            *x,
            ydiff,
            bspl,
            ydiff - k13 * h - bspl,
            d(
                D4_1,
                [
                    D4_6, D4_7, D4_8, D4_9, D4_10, D4_11, D4_12, D4_13, D4_14, D4_15, D4_16,
                ],
            ),
            d(
                D5_1,
                [
                    D5_6, D5_7, D5_8, D5_9, D5_10, D5_11, D5_12, D5_13, D5_14, D5_15, D5_16,
                ],
            ),
            d(
                D6_1,
                [
                    D6_6, D6_7, D6_8, D6_9, D6_10, D6_11, D6_12, D6_13, D6_14, D6_15, D6_16,
                ],
            ),
            d(
                D7_1,
                [
                    D7_6, D7_7, D7_8, D7_9, D7_10, D7_11, D7_12, D7_13, D7_14, D7_15, D7_16,
                ],
            ),
        ]
    }

    /// One accepted DOP853 step that ends no later than `t_stop`, as
    /// [`Integrator::step_toward`](super::Integrator::step_toward) describes.
    pub(super) fn step_dop853<P: Plant<N>>(
        &mut self,
        plant: &P,
        t_stop: f64,
    ) -> Result<DenseSegment<N, K>, StepError> {
        debug_assert!(t_stop > self.t);
        let mut h = self.h;
        let mut rejected = false;
        loop {
            let lands_on_stop = self.t + h >= t_stop;
            if lands_on_stop {
                h = t_stop - self.t;
            }
            if h <= self.t.abs().max(1.0) * f64::EPSILON * 4.0 && !lands_on_stop {
                return Err(StepError::StepSizeUnderflow { t: self.t, h });
            }
            let x = self.x;
            let s = self.dop853_stages(plant, &x, h);
            let k = &s.k;
            let incr = k[0] * B1
                + k[5] * B6
                + k[6] * B7
                + k[7] * B8
                + k[8] * B9
                + k[9] * B10
                + k[10] * B11
                + k[11] * B12;
            let x_new = x + incr * h;
            if !x_new.iter().all(|v| v.is_finite()) {
                return Err(StepError::NonFinite { t: self.t });
            }
            let err = self.dop853_error(&s, &incr, &x, &x_new, h);
            let growth_base = err.powf(EXPO1);
            if err <= 1.0 {
                let mut k13 = State::zeros();
                self.eval(plant, &x_new, &mut k13);
                if !k13.iter().all(|v| v.is_finite()) {
                    return Err(StepError::NonFinite { t: self.t });
                }
                let fac = (growth_base / SAFETY).clamp(1.0 / MAX_GROWTH, MAX_SHRINK);
                self.err_old = err.max(1e-4);
                let coefficients = self.dop853_dense(plant, &s, &x, &x_new, &k13, h);
                let t_new = if lands_on_stop { t_stop } else { self.t + h };
                let segment = DenseSegment {
                    t0: self.t,
                    t1: t_new,
                    h,
                    coefficients: Self::fitted(coefficients),
                };
                // After a rejection the step does not grow at once (Hairer's DOP853); a step
                // clipped to the stop time keeps the larger proposal, as in DOPRI5.
                let mut h_next = h / fac;
                if rejected {
                    h_next = h_next.min(h);
                }
                self.h = if lands_on_stop {
                    h_next.max(self.h)
                } else {
                    h_next
                };
                self.t = t_new;
                self.x = x_new;
                self.dx = k13;
                self.stats.steps += 1;
                self.last = Some(segment);
                return Ok(segment);
            }
            rejected = true;
            self.stats.rejected += 1;
            h /= (growth_base / SAFETY).min(MAX_SHRINK);
            self.h = h;
        }
    }
}
