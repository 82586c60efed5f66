//! The quantiser (feature `std`): turns an f32 [`PolicyRef`] into a
//! [`QuantPolicy`](super::QuantPolicy), and writes it as Rust source.
//!
//! What is decided where:
//!
//! - **Inputs.** Each observation value has a fixed quantum (2^-8 um for
//!   positions, 2^-16 rad for angles, 1 for an absorbed flag; [`Quantum`]). The
//!   frozen normalisation `(o - mean) / sqrtf(var + 1e-8)` and the clip to
//!   `[-10, 10]` become an integer offset, a clip range, and a multiplier and
//!   shift per input, chosen so that `|d * mult| < 2^31` (no calibration
//!   needed: the clip fixes the range, and 16-bit activations resolve 3e-4
//!   standard deviations).
//! - **Weights.** int8, one scale per output channel for `w1` and `w2`, one for
//!   `w3`. The scale is `c * max|w| / 127` where the clip ratio `c` (from
//!   [`CLIP_RATIOS`]) minimises, on the calibration observations, the mean
//!   squared error of that channel's pre-activation: a large outlier weight
//!   may be clipped when that buys resolution for all the others.
//! - **Activations.** Fixed formats (normalised inputs `z * 32767 / 10`,
//!   `tanh` input Q12, hidden units Q15, output Q16 rad), so requantisation is
//!   a multiplier and shift per channel derived from the weight scales alone.
//!   The calibration observations also give the activation ranges seen
//!   ([`Calibration`]), reported by the example to show there is headroom.
//! - **Biases** in each channel's accumulator scale, rounded.

use std::fmt::Write as _;
use std::string::String;
use std::vec::Vec;
use std::{format, vec};

use sim::obs::{Encoding, SwarmView};
use sim::{EnvConfig, Preset, SwarmEnv, Target};

use super::anysize::{QuantAnySizeRef, FEATURE_FRAC};
use super::fixed::{ACT_MAX, ANGLE_FRAC, POS_FRAC, TANH_IN_FRAC};
use super::{QuantError, QuantMeta, QuantRef, BIAS_LIMIT};
use crate::anysize::{AnySizeParts, FEATURES};
use crate::{AnySizeRef, Controller, PolicyRef, OBS_CLIP, OBS_EPS};

/// The clip ratios tried for each channel's weight scale.
pub const CLIP_RATIOS: [f64; 8] = [1.0, 0.95, 0.9, 0.85, 0.8, 0.75, 0.7, 0.6];

/// The quantum of one observation value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantum {
    /// Position or radius: 2^-8 um.
    Position,
    /// Angle: 2^-16 rad.
    Angle,
    /// Absorbed flag: 1.
    Unit,
}

impl Quantum {
    /// The value of one integer step.
    pub fn step(self) -> f64 {
        match self {
            Quantum::Position => 1.0 / f64::from(1u32 << POS_FRAC),
            Quantum::Angle => 1.0 / f64::from(1u32 << ANGLE_FRAC),
            Quantum::Unit => 1.0,
        }
    }

    /// The quantum of value `j` of `encoding` for `n` swimmers (`None` for
    /// encodings without an integer encoder).
    pub fn of(encoding: Encoding, n: usize, j: usize) -> Option<Quantum> {
        Some(match encoding {
            Encoding::Full | Encoding::FullBearing => {
                if j < 2 * n || (3 * n..3 * n + 3).contains(&j) {
                    Quantum::Position
                } else {
                    Quantum::Angle
                }
            }
            Encoding::Positions => Quantum::Position,
            Encoding::Relative | Encoding::Ego => {
                if j < 3 * n && j % 3 == 2 {
                    Quantum::Unit
                } else {
                    Quantum::Position
                }
            }
            Encoding::Mean
            | Encoding::MeanFree
            | Encoding::EgoRays
            | Encoding::EgoSorted
            | Encoding::EgoPath
            | Encoding::EgoPathLift
            | Encoding::EgoPathSorted => return None,
        })
    }
}

/// A raw swarm state recorded for calibration and tests.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedState {
    /// Positions x (um).
    pub x: Vec<f32>,
    /// Positions y (um).
    pub y: Vec<f32>,
    /// Orientations (rad).
    pub phi: Vec<f32>,
    /// Absorbed flags.
    pub absorbed: Vec<bool>,
    /// The target.
    pub target: Target,
}

impl RecordedState {
    /// The state as a [`SwarmView`].
    pub fn view(&self) -> SwarmView<'_> {
        SwarmView {
            x: &self.x,
            y: &self.y,
            phi: &self.phi,
            absorbed: &self.absorbed,
            target: self.target,
        }
    }
}

/// The environment of an exported policy's evaluation and reference episodes:
/// its preset with its own encoding, and the half-width the record names.
pub fn eval_env(
    preset: &str,
    swimmers: usize,
    encoding: Encoding,
    half_width: Option<f32>,
) -> Result<SwarmEnv, String> {
    let p = Preset::from_name(preset).ok_or_else(|| format!("unknown preset `{preset}`"))?;
    let mut config = EnvConfig::preset(p, swimmers);
    config.encoding = encoding;
    let mut env = SwarmEnv::new(config).map_err(|e| format!("environment: {e}"))?;
    if let Some(w) = half_width {
        env.set_target_half_width(w)
            .map_err(|e| format!("half-width: {e}"))?;
    }
    Ok(env)
}

/// Every state of `episodes` episodes of `controller` in `env` (seeds
/// `first_seed + k`), in order.
pub fn record_states(
    controller: &dyn Controller,
    env: &mut SwarmEnv,
    first_seed: u64,
    episodes: u32,
) -> Result<Vec<RecordedState>, String> {
    let mut out = Vec::new();
    for k in 0..u64::from(episodes) {
        env.reset(Some(first_seed + k))
            .map_err(|e| format!("reset: {e}"))?;
        loop {
            let s = env.state();
            out.push(RecordedState {
                x: s.x().to_vec(),
                y: s.y().to_vec(),
                phi: s.phi().to_vec(),
                absorbed: s.absorbed().to_vec(),
                target: s.view().target,
            });
            let a = controller.act_view(&s.view());
            let step = env.step(a.theta_m).map_err(|e| format!("step: {e}"))?;
            if step.terminated || step.truncated {
                break;
            }
        }
    }
    Ok(out)
}

/// The mean absorbed count and success rate of `controller` over `episodes`
/// episodes (seeds `first_seed + k`), as the trainer's evaluation computes them.
pub fn evaluate(
    controller: &dyn Controller,
    env: &mut SwarmEnv,
    first_seed: u64,
    episodes: u32,
) -> Result<crate::EvalSummary, String> {
    let (mut absorbed, mut wins) = (0u64, 0u32);
    for k in 0..u64::from(episodes) {
        let r = crate::rollout(controller, env, first_seed + k, &mut [])
            .map_err(|e| format!("episode {k}: {e}"))?;
        absorbed += u64::from(r.absorbed);
        wins += u32::from(r.all_absorbed);
    }
    let n = f64::from(episodes.max(1));
    Ok(crate::EvalSummary {
        episodes,
        first_seed,
        mean_absorbed: (absorbed as f64 / n) as f32,
        success_rate: (f64::from(wins) / n) as f32,
    })
}

/// An owned quantised policy (the quantiser's output), viewed as a
/// [`QuantRef`] to run it or write it.
#[derive(Debug, Clone, PartialEq, Eq)]
#[allow(missing_docs)]
pub struct QuantOwned {
    pub encoding: Encoding,
    pub swimmers: usize,
    pub hidden: usize,
    pub in_offset: Vec<i32>,
    pub in_range: Vec<i32>,
    pub in_mult: Vec<i16>,
    pub in_shift: Vec<u8>,
    pub in_bias: Vec<i16>,
    pub w1: Vec<i8>,
    pub b1: Vec<i32>,
    pub rq1_mult: Vec<i16>,
    pub rq1_shift: Vec<u8>,
    pub w2: Vec<i8>,
    pub b2: Vec<i32>,
    pub rq2_mult: Vec<i16>,
    pub rq2_shift: Vec<u8>,
    pub w3: Vec<i8>,
    pub b3: i32,
    pub rq3_mult: i16,
    pub rq3_shift: u8,
}

impl QuantOwned {
    /// The borrowed form, which runs the forward pass.
    pub fn as_ref(&self) -> QuantRef<'_> {
        QuantRef {
            encoding: self.encoding,
            swimmers: self.swimmers,
            hidden: self.hidden,
            in_offset: &self.in_offset,
            in_range: &self.in_range,
            in_mult: &self.in_mult,
            in_shift: &self.in_shift,
            in_bias: &self.in_bias,
            w1: &self.w1,
            b1: &self.b1,
            rq1_mult: &self.rq1_mult,
            rq1_shift: &self.rq1_shift,
            w2: &self.w2,
            b2: &self.b2,
            rq2_mult: &self.rq2_mult,
            rq2_shift: &self.rq2_shift,
            w3: &self.w3,
            b3: self.b3,
            rq3_mult: self.rq3_mult,
            rq3_shift: self.rq3_shift,
        }
    }
}

/// Activation ranges seen on the calibration observations (float model).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Calibration {
    /// Observations used.
    pub samples: usize,
    /// Largest `|z|` (normalised input, clip 10).
    pub max_z: f64,
    /// Fraction of normalised inputs at the clip.
    pub clipped_z: f64,
    /// Largest `|pre-activation|` of the first hidden layer.
    pub max_pre1: f64,
    /// Largest `|pre-activation|` of the second hidden layer.
    pub max_pre2: f64,
    /// Largest `|network output|` (rad, before the clip to pi).
    pub max_out: f64,
}

/// Why a policy cannot be quantised.
#[derive(Debug, Clone, PartialEq)]
pub enum QuantiseError {
    /// The encoding has no integer encoder.
    UnsupportedEncoding(Encoding),
    /// A real multiplier cannot be written as a 15-bit multiplier and a shift in 1..=62.
    Scale(&'static str, usize, f64),
    /// The result fails [`QuantRef::check`].
    Check(QuantError),
    /// No calibration observation.
    NoCalibration,
}

impl core::fmt::Display for QuantiseError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            QuantiseError::UnsupportedEncoding(e) => {
                write!(f, "encoding `{}` has no integer encoder", e.name())
            }
            QuantiseError::Scale(what, i, v) => {
                write!(
                    f,
                    "{what}[{i}]: factor {v:e} cannot be a multiplier and shift"
                )
            }
            QuantiseError::Check(e) => write!(f, "quantised policy fails its check: {e}"),
            QuantiseError::NoCalibration => f.write_str("no calibration observation"),
        }
    }
}

impl std::error::Error for QuantiseError {}

/// `f = mult / 2^shift` with `mult` in `[2^14, 2^15)`.
fn mult_shift(what: &'static str, i: usize, f: f64) -> Result<(i16, u8), QuantiseError> {
    if !(f.is_finite() && f > 0.0) {
        return Err(QuantiseError::Scale(what, i, f));
    }
    let mut s = 14 - f.log2().floor() as i64;
    let mut m = (f * 2f64.powi(s as i32)).round();
    if m >= 32_768.0 {
        m = (m / 2.0).round();
        s -= 1;
    }
    if !(1..=62).contains(&s) {
        return Err(QuantiseError::Scale(what, i, f));
    }
    Ok((m as i16, s as u8))
}

/// The input stage of one observation value: offset, range, multiplier,
/// shift, bias.
fn input_stage(mean: f32, var: f32, quantum: f64) -> (i32, i32, i16, u8, i16) {
    let sd = f64::from(libm::sqrtf(var + OBS_EPS));
    let s_z = f64::from(OBS_CLIP) / f64::from(ACT_MAX);
    let f = quantum / (sd * s_z);
    let exact = (f64::from(mean) / quantum).clamp(-2.6e8, 2.6e8);
    let offset = exact.round();
    // The true difference is d + (offset - exact): that part goes into the bias.
    let residual = offset - exact;
    let range = ((f64::from(ACT_MAX) / f).ceil() + 1.0).min(f64::from(1 << 29)) as i64;
    let bias = |m: i64| (residual * m as f64).round() as i64;
    for s in (0..=30u32).rev() {
        let m = (f * f64::from(1u32 << s)).round() as i64;
        if (1..32_768).contains(&m)
            && (range + 1) * m + bias(m).abs() + (1i64 << s) < i64::from(i32::MAX)
        {
            return (
                offset as i32,
                range as i32,
                m as i16,
                s as u8,
                bias(m) as i16,
            );
        }
    }
    // One step is 10 standard deviations or more (a constant input): any
    // difference saturates, as in float.
    (
        offset as i32,
        range as i32,
        i16::MAX,
        0,
        bias(32_767) as i16,
    )
}

/// One output channel's int8 weights from its float weights `w` (one per
/// input) and the calibration inputs `xs` (row-major `samples x inputs`): the
/// scale whose clip ratio minimises the pre-activation's squared error.
fn quantise_channel(w: &[f64], xs: &[f64], inputs: usize) -> (Vec<i8>, f64) {
    let max = w.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if max == 0.0 {
        return (vec![0; w.len()], 1.0);
    }
    let mut best: Option<(f64, Vec<i8>, f64)> = None;
    for c in CLIP_RATIOS {
        let scale = c * max / 127.0;
        let q: Vec<i8> = w
            .iter()
            .map(|&v| (v / scale).round().clamp(-127.0, 127.0) as i8)
            .collect();
        let dw: Vec<f64> = q
            .iter()
            .zip(w)
            .map(|(&qi, &wi)| f64::from(qi) * scale - wi)
            .collect();
        let err: f64 = xs
            .chunks_exact(inputs)
            .map(|x| {
                let e: f64 = dw.iter().zip(x).map(|(a, b)| a * b).sum();
                e * e
            })
            .sum();
        if best.as_ref().is_none_or(|(b, _, _)| err < *b) {
            best = Some((err, q, scale));
        }
    }
    let (_, q, scale) = best.unwrap_or((0.0, vec![0; w.len()], 1.0));
    (q, scale)
}

/// Quantises `policy` with the calibration states `calibration` (from `sim`
/// episodes; [`record_states`]). Returns the integer policy and the
/// activation ranges seen.
pub fn quantise(
    policy: &PolicyRef<'_>,
    calibration: &[RecordedState],
) -> Result<(QuantOwned, Calibration), QuantiseError> {
    let p = policy.parts();
    let (n, h, obs) = (p.swimmers, p.hidden, policy.obs_len());
    let quanta: Vec<f64> = (0..obs)
        .map(|j| Quantum::of(p.encoding, n, j).map(Quantum::step))
        .collect::<Option<_>>()
        .ok_or(QuantiseError::UnsupportedEncoding(p.encoding))?;
    if calibration.is_empty() {
        return Err(QuantiseError::NoCalibration);
    }
    // Float activations of the calibration states, at most 4000 of them.
    let stride = calibration.len().div_ceil(4000);
    let mut z = Vec::new();
    let mut h1 = Vec::new();
    let mut cal = Calibration::default();
    let (mut clipped, mut total) = (0usize, 0usize);
    let mut buf = vec![0.0f32; obs];
    for s in calibration.iter().step_by(stride) {
        if sim::obs::encode(p.encoding, &s.view(), &mut buf).is_err() {
            continue;
        }
        let zs: Vec<f64> = buf
            .iter()
            .zip(p.obs_mean)
            .zip(p.obs_var)
            .map(|((&o, &m), &v)| {
                let z = (o - m) / libm::sqrtf(v + OBS_EPS);
                f64::from(z.clamp(-OBS_CLIP, OBS_CLIP))
            })
            .collect();
        for &v in &zs {
            cal.max_z = cal.max_z.max(v.abs());
            clipped += usize::from(v.abs() >= f64::from(OBS_CLIP));
            total += 1;
        }
        let pre1: Vec<f64> = (0..h)
            .map(|i| {
                f64::from(p.b1[i])
                    + (0..obs)
                        .map(|j| f64::from(p.w1[j * h + i]) * zs[j])
                        .sum::<f64>()
            })
            .collect();
        let a1: Vec<f64> = pre1.iter().map(|v| v.tanh()).collect();
        let pre2: Vec<f64> = (0..h)
            .map(|i| {
                f64::from(p.b2[i])
                    + (0..h)
                        .map(|j| f64::from(p.w2[j * h + i]) * a1[j])
                        .sum::<f64>()
            })
            .collect();
        let a2: Vec<f64> = pre2.iter().map(|v| v.tanh()).collect();
        let out = f64::from(p.b3) + (0..h).map(|j| f64::from(p.w3[j]) * a2[j]).sum::<f64>();
        cal.max_pre1 = pre1.iter().fold(cal.max_pre1, |m, v| m.max(v.abs()));
        cal.max_pre2 = pre2.iter().fold(cal.max_pre2, |m, v| m.max(v.abs()));
        cal.max_out = cal.max_out.max(out.abs());
        z.extend(zs);
        h1.extend(a1);
        cal.samples += 1;
    }
    if cal.samples == 0 {
        return Err(QuantiseError::NoCalibration);
    }
    cal.clipped_z = clipped as f64 / total.max(1) as f64;

    let mut q = QuantOwned {
        encoding: p.encoding,
        swimmers: n,
        hidden: h,
        in_offset: Vec::new(),
        in_range: Vec::new(),
        in_mult: Vec::new(),
        in_shift: Vec::new(),
        in_bias: Vec::new(),
        w1: Vec::new(),
        b1: Vec::new(),
        rq1_mult: Vec::new(),
        rq1_shift: Vec::new(),
        w2: Vec::new(),
        b2: Vec::new(),
        rq2_mult: Vec::new(),
        rq2_shift: Vec::new(),
        w3: Vec::new(),
        b3: 0,
        rq3_mult: 0,
        rq3_shift: 0,
    };
    for (j, &quantum) in quanta.iter().enumerate() {
        let (o, r, m, s, b) = input_stage(p.obs_mean[j], p.obs_var[j], quantum);
        q.in_offset.push(o);
        q.in_range.push(r);
        q.in_mult.push(m);
        q.in_shift.push(s);
        q.in_bias.push(b);
    }
    let s_z = f64::from(OBS_CLIP) / f64::from(ACT_MAX);
    let s_h = 1.0 / 32768.0;
    let tanh_in = f64::from(1u32 << TANH_IN_FRAC);
    let bias = |b: f32, s: f64| {
        (f64::from(b) / s)
            .round()
            .clamp(-f64::from(BIAS_LIMIT), f64::from(BIAS_LIMIT)) as i32
    };
    // Layer 1 and 2: one scale per output channel.
    for i in 0..h {
        let w: Vec<f64> = (0..obs).map(|j| f64::from(p.w1[j * h + i])).collect();
        let (wq, s_w) = quantise_channel(&w, &z, obs);
        q.w1.extend(wq);
        let s_acc = s_w * s_z;
        q.b1.push(bias(p.b1[i], s_acc));
        let (m, s) = mult_shift("rq1", i, s_acc * tanh_in)?;
        q.rq1_mult.push(m);
        q.rq1_shift.push(s);
    }
    for i in 0..h {
        let w: Vec<f64> = (0..h).map(|j| f64::from(p.w2[j * h + i])).collect();
        let (wq, s_w) = quantise_channel(&w, &h1, h);
        q.w2.extend(wq);
        let s_acc = s_w * s_h;
        q.b2.push(bias(p.b2[i], s_acc));
        let (m, s) = mult_shift("rq2", i, s_acc * tanh_in)?;
        q.rq2_mult.push(m);
        q.rq2_shift.push(s);
    }
    // Output: one scale; calibrated on the float second layer's activations.
    let h2: Vec<f64> = h1
        .chunks_exact(h)
        .flat_map(|a1| {
            (0..h).map(move |i| {
                (f64::from(p.b2[i])
                    + (0..h)
                        .map(|j| f64::from(p.w2[j * h + i]) * a1[j])
                        .sum::<f64>())
                .tanh()
            })
        })
        .collect();
    let w: Vec<f64> = p.w3.iter().map(|&v| f64::from(v)).collect();
    let (wq, s_w) = quantise_channel(&w, &h2, h);
    q.w3 = wq;
    let s_acc = s_w * s_h;
    q.b3 = bias(p.b3, s_acc);
    (q.rq3_mult, q.rq3_shift) = mult_shift("rq3", 0, s_acc * f64::from(1u32 << ANGLE_FRAC))?;
    q.as_ref().check().map_err(QuantiseError::Check)?;
    Ok((q, cal))
}

/// Angular distance between two angles (rad), in `[0, pi]`.
pub fn angle_distance(a: f32, b: f32) -> f64 {
    let d = (f64::from(a) - f64::from(b)).rem_euclid(std::f64::consts::TAU);
    d.min(std::f64::consts::TAU - d)
}

fn ints<T: core::fmt::Display>(out: &mut String, v: &[T], indent: &str) {
    out.push('[');
    for (i, x) in v.iter().enumerate() {
        if i % 16 == 0 {
            out.push('\n');
            out.push_str(indent);
            out.push_str("    ");
        } else {
            out.push(' ');
        }
        let _ = write!(out, "{x},");
    }
    out.push('\n');
    out.push_str(indent);
    out.push(']');
}

fn encoding_path(e: Encoding) -> &'static str {
    match e {
        Encoding::Full => "Full",
        Encoding::Positions => "Positions",
        Encoding::Mean => "Mean",
        Encoding::MeanFree => "MeanFree",
        Encoding::FullBearing => "FullBearing",
        Encoding::Relative => "Relative",
        Encoding::Ego => "Ego",
        Encoding::EgoRays => "EgoRays",
        Encoding::EgoSorted => "EgoSorted",
        Encoding::EgoPath => "EgoPath",
        Encoding::EgoPathLift => "EgoPathLift",
        Encoding::EgoPathSorted => "EgoPathSorted",
    }
}

/// The source of a quantised policy file: `OBS`, `POLICY` and `META`, data
/// only, like `controller::export` writes for float policies.
pub fn write_quant_source(q: &QuantRef<'_>, meta: &QuantMeta<'_>) -> String {
    let (obs, h) = (q.obs_len(), q.hidden);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "// Quantised policy `{}`: written by controller::quant::quantise \
         (examples/quantize.rs), do not edit.\n\
         // int8 weights, integer-only forward pass, from the f32 policy `{}`.\n",
        meta.name, meta.source
    );
    let _ = writeln!(
        s,
        "/// Observation length.\npub const OBS: usize = {obs};\n"
    );
    let _ = writeln!(
        s,
        "/// The integer policy.\n\
         pub static POLICY: controller::quant::QuantPolicy<OBS, {h}> = controller::quant::QuantPolicy {{\n    \
         encoding: controller::sim::obs::Encoding::{},\n    swimmers: {},",
        encoding_path(q.encoding),
        q.swimmers
    );
    let field = |s: &mut String, name: &str, f: &dyn Fn(&mut String)| {
        let _ = write!(s, "    {name}: ");
        f(s);
        s.push_str(",\n");
    };
    let matrix = |s: &mut String, v: &[i8], cols: usize| {
        s.push('[');
        for row in v.chunks(cols.max(1)) {
            s.push_str("\n        ");
            ints(s, row, "        ");
            s.push(',');
        }
        s.push_str("\n    ]");
    };
    field(&mut s, "in_offset", &|s| ints(s, q.in_offset, "    "));
    field(&mut s, "in_range", &|s| ints(s, q.in_range, "    "));
    field(&mut s, "in_mult", &|s| ints(s, q.in_mult, "    "));
    field(&mut s, "in_shift", &|s| ints(s, q.in_shift, "    "));
    field(&mut s, "in_bias", &|s| ints(s, q.in_bias, "    "));
    field(&mut s, "w1", &|s| matrix(s, q.w1, obs));
    field(&mut s, "b1", &|s| ints(s, q.b1, "    "));
    field(&mut s, "rq1_mult", &|s| ints(s, q.rq1_mult, "    "));
    field(&mut s, "rq1_shift", &|s| ints(s, q.rq1_shift, "    "));
    field(&mut s, "w2", &|s| matrix(s, q.w2, h));
    field(&mut s, "b2", &|s| ints(s, q.b2, "    "));
    field(&mut s, "rq2_mult", &|s| ints(s, q.rq2_mult, "    "));
    field(&mut s, "rq2_shift", &|s| ints(s, q.rq2_shift, "    "));
    field(&mut s, "w3", &|s| ints(s, q.w3, "    "));
    let _ = writeln!(
        s,
        "    b3: {},\n    rq3_mult: [{}],\n    rq3_shift: [{}],\n}};\n",
        q.b3, q.rq3_mult, q.rq3_shift
    );
    write_meta(&mut s, meta);
    s
}

/// The `META` item of a quantised file (per-N or any-size).
fn write_meta(s: &mut String, meta: &QuantMeta<'_>) {
    let eval = |e: &crate::EvalSummary| {
        format!(
            "controller::EvalSummary {{\n        episodes: {},\n        first_seed: {},\n        \
             mean_absorbed: {:?},\n        success_rate: {:?},\n    }}",
            e.episodes, e.first_seed, e.mean_absorbed, e.success_rate
        )
    };
    let r = &meta.reference;
    let mut first = String::from("&[");
    for (i, bits) in r.first_actions.iter().enumerate() {
        first.push_str(if i % 8 == 0 { "\n            " } else { " " });
        let _ = write!(first, "0x{bits:08x},");
    }
    first.push_str(if r.first_actions.is_empty() {
        "]"
    } else {
        "\n        ]"
    });
    let half_width = match r.target_half_width {
        Some(w) => format!("Some({w:?})"),
        None => "None".into(),
    };
    let _ = write!(
        s,
        "/// What the quantiser recorded, including the reference rollout.\n\
         pub const META: controller::quant::QuantMeta<'static> = controller::quant::QuantMeta {{\n    \
         name: {:?},\n    source: {:?},\n    preset: {:?},\n    calibration_episodes: {},\n    \
         calibration_first_seed: {},\n    calibration_max_error: {:?},\n    \
         calibration_mean_error: {:?},\n    eval: {},\n    float_eval: {},\n    \
         reference: controller::ReferenceRollout {{\n        seed: {},\n        \
         target_half_width: {half_width},\n        world: {world},\n        steps: {},\n        absorbed: {},\n        \
         digest: 0x{:016x},\n        first_actions: {first},\n    }},\n}};\n",
        meta.name,
        meta.source,
        meta.preset,
        meta.calibration_episodes,
        meta.calibration_first_seed,
        meta.calibration_max_error,
        meta.calibration_mean_error,
        eval(&meta.eval),
        eval(&meta.float_eval),
        r.seed,
        r.steps,
        r.absorbed,
        r.digest,
        world = crate::export::world_literal(&r.world, "        "),
    );
}

/// An owned integer any-size policy (the quantiser's output), viewed as a
/// [`QuantAnySizeRef`] to run it or write it.
#[derive(Debug, Clone, PartialEq, Eq)]
#[allow(missing_docs)]
pub struct QuantAnySizeOwned {
    pub phi_hidden: usize,
    pub head_hidden: usize,
    pub w1: Vec<i8>,
    pub b1: Vec<i32>,
    pub rq1_mult: Vec<i16>,
    pub rq1_shift: Vec<u8>,
    pub w2: Vec<i8>,
    pub b2: Vec<i32>,
    pub rq2_mult: Vec<i16>,
    pub rq2_shift: Vec<u8>,
    pub w3: Vec<i8>,
    pub b3: Vec<i32>,
    pub rq3_mult: Vec<i16>,
    pub rq3_shift: Vec<u8>,
    pub w4: Vec<i8>,
    pub b4: i32,
    pub rq4_mult: i16,
    pub rq4_shift: u8,
}

impl QuantAnySizeOwned {
    /// The borrowed form, which runs the forward pass.
    pub fn as_ref(&self) -> QuantAnySizeRef<'_> {
        QuantAnySizeRef {
            phi_hidden: self.phi_hidden,
            head_hidden: self.head_hidden,
            w1: &self.w1,
            b1: &self.b1,
            rq1_mult: &self.rq1_mult,
            rq1_shift: &self.rq1_shift,
            w2: &self.w2,
            b2: &self.b2,
            rq2_mult: &self.rq2_mult,
            rq2_shift: &self.rq2_shift,
            w3: &self.w3,
            b3: &self.b3,
            rq3_mult: &self.rq3_mult,
            rq3_shift: &self.rq3_shift,
            w4: &self.w4,
            b4: self.b4,
            rq4_mult: self.rq4_mult,
            rq4_shift: self.rq4_shift,
        }
    }
}

/// Activation ranges of the f32 any-size network seen on the calibration
/// states (in the float model's units).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AnySizeCalibration {
    /// Swarm states used.
    pub states: usize,
    /// Swimmer rows used (features, `phi`).
    pub rows: usize,
    /// Largest `|feature|` (the integer features saturate at 64).
    pub max_feature: f64,
    /// Largest `|pre-activation|` of `phi`'s first layer.
    pub max_pre1: f64,
    /// ... of its second layer.
    pub max_pre2: f64,
    /// ... of the head.
    pub max_pre3: f64,
    /// Largest `|network output|` (rad, before the clip to pi).
    pub max_out: f64,
}

/// The f32 any-size network in `f64` on one state: feature rows, `phi`'s first
/// layer, the pooled `[mean; max]`, the head, the output (calibration only).
struct AnySizeTrace {
    rows: Vec<[f64; FEATURES]>,
    a1: Vec<Vec<f64>>,
    pre: [f64; 3],
    pooled: Vec<f64>,
    h: Vec<f64>,
    out: f64,
}

fn anysize_trace(p: &AnySizeParts<'_>, s: &RecordedState) -> Option<AnySizeTrace> {
    let (ph, rh) = (p.phi_hidden, p.head_hidden);
    let mut buf = vec![[0.0f32; FEATURES]; s.x.len()];
    let n = crate::anysize::features(&s.view(), &mut buf).ok()?;
    let rows: Vec<[f64; FEATURES]> = buf[..n].iter().map(|r| r.map(f64::from)).collect();
    let layer = |w: &[f32], b: &[f32], x: &[f64], h: usize, pre: &mut f64| -> Vec<f64> {
        (0..h)
            .map(|i| {
                let v = f64::from(b[i])
                    + x.iter()
                        .enumerate()
                        .map(|(j, &xj)| f64::from(w[j * h + i]) * xj)
                        .sum::<f64>();
                *pre = pre.max(v.abs());
                v.tanh()
            })
            .collect()
    };
    let mut pre = [0.0f64; 3];
    let mut a1 = Vec::with_capacity(n);
    let (mut sum, mut max) = (vec![0.0f64; ph], vec![f64::NEG_INFINITY; ph]);
    for f in &rows {
        let a = layer(p.w1, p.b1, f, ph, &mut pre[0]);
        let e = layer(p.w2, p.b2, &a, ph, &mut pre[1]);
        for k in 0..ph {
            sum[k] += e[k];
            max[k] = max[k].max(e[k]);
        }
        a1.push(a);
    }
    let pooled: Vec<f64> = sum.iter().map(|v| v / n as f64).chain(max).collect();
    // The head's weights as one input-major [2P][R] matrix, mean first.
    let w3: Vec<f32> = p.w3_mean.iter().chain(p.w3_max).copied().collect();
    let h = layer(&w3, p.b3, &pooled, rh, &mut pre[2]);
    let out = f64::from(p.b4)
        + h.iter()
            .zip(p.w4)
            .map(|(&x, &w)| x * f64::from(w))
            .sum::<f64>();
    Some(AnySizeTrace {
        rows,
        a1,
        pre,
        pooled,
        h,
        out,
    })
}

/// Quantises the f32 any-size policy `policy` ([`crate::anysize`]) with the
/// calibration states `calibration` (from `sim` episodes of several swarm
/// sizes; [`record_states`]): int8 weights with one scale per output channel
/// (chosen as for the per-N policies, [`CLIP_RATIOS`]), fixed activation
/// formats (features Q14, `tanh` input Q12, activations Q15, output Q16 rad).
pub fn quantise_anysize(
    policy: &AnySizeRef<'_>,
    calibration: &[RecordedState],
) -> Result<(QuantAnySizeOwned, AnySizeCalibration), QuantiseError> {
    let p = policy.parts();
    let (ph, rh) = (p.phi_hidden, p.head_hidden);
    // At most 4000 states, and 8000 swimmer rows for the weight scales.
    let stride = calibration.len().div_ceil(4000).max(1);
    let traces: Vec<AnySizeTrace> = calibration
        .iter()
        .step_by(stride)
        .filter_map(|s| anysize_trace(p, s))
        .collect();
    if traces.is_empty() {
        return Err(QuantiseError::NoCalibration);
    }
    let mut cal = AnySizeCalibration {
        states: traces.len(),
        ..AnySizeCalibration::default()
    };
    let all_rows: Vec<(&[f64; FEATURES], &Vec<f64>)> = traces
        .iter()
        .flat_map(|t| t.rows.iter().zip(&t.a1))
        .collect();
    cal.rows = all_rows.len();
    for t in &traces {
        cal.max_pre1 = cal.max_pre1.max(t.pre[0]);
        cal.max_pre2 = cal.max_pre2.max(t.pre[1]);
        cal.max_pre3 = cal.max_pre3.max(t.pre[2]);
        cal.max_out = cal.max_out.max(t.out.abs());
        for r in &t.rows {
            cal.max_feature = r.iter().fold(cal.max_feature, |m, v| m.max(v.abs()));
        }
    }
    let row_stride = all_rows.len().div_ceil(8000).max(1);
    let (mut x1, mut x2) = (Vec::new(), Vec::new());
    for (f, a) in all_rows.iter().step_by(row_stride) {
        x1.extend_from_slice(&f[..]);
        x2.extend_from_slice(a);
    }
    let x3: Vec<f64> = traces.iter().flat_map(|t| t.pooled.clone()).collect();
    let x4: Vec<f64> = traces.iter().flat_map(|t| t.h.clone()).collect();

    let tanh_in = f64::from(1u32 << TANH_IN_FRAC);
    let s_f = 1.0 / f64::from(1u32 << FEATURE_FRAC);
    let s_h = 1.0 / 32768.0;
    let bias = |b: f32, s: f64| {
        (f64::from(b) / s)
            .round()
            .clamp(-f64::from(BIAS_LIMIT), f64::from(BIAS_LIMIT)) as i32
    };
    // One layer, output-major int8 with per-channel scales: (w, b, mult, shift).
    type Layer = (Vec<i8>, Vec<i32>, Vec<i16>, Vec<u8>);
    let layer = |what: &'static str,
                 w_in_major: &dyn Fn(usize, usize) -> f32,
                 b: &[f32],
                 inputs: usize,
                 xs: &[f64],
                 s_x: f64,
                 out_scale: f64|
     -> Result<Layer, QuantiseError> {
        let mut l: Layer = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        // One output channel per bias.
        for (i, &bi) in b.iter().enumerate() {
            let w: Vec<f64> = (0..inputs).map(|j| f64::from(w_in_major(j, i))).collect();
            let (wq, s_w) = quantise_channel(&w, xs, inputs);
            l.0.extend(wq);
            let s_acc = s_w * s_x;
            l.1.push(bias(bi, s_acc));
            let (m, s) = mult_shift(what, i, s_acc * out_scale)?;
            l.2.push(m);
            l.3.push(s);
        }
        Ok(l)
    };
    let (w1, b1, rq1_mult, rq1_shift) = layer(
        "rq1",
        &|j, i| p.w1[j * ph + i],
        p.b1,
        FEATURES,
        &x1,
        s_f,
        tanh_in,
    )?;
    let (w2, b2, rq2_mult, rq2_shift) =
        layer("rq2", &|j, i| p.w2[j * ph + i], p.b2, ph, &x2, s_h, tanh_in)?;
    let w3_in = |j: usize, i: usize| {
        if j < ph {
            p.w3_mean[j * rh + i]
        } else {
            p.w3_max[(j - ph) * rh + i]
        }
    };
    let (w3, b3, rq3_mult, rq3_shift) = layer("rq3", &w3_in, p.b3, 2 * ph, &x3, s_h, tanh_in)?;
    let (w4, b4, rq4_mult, rq4_shift) = layer(
        "rq4",
        &|j, _| p.w4[j],
        &[p.b4],
        rh,
        &x4,
        s_h,
        f64::from(1u32 << ANGLE_FRAC),
    )?;
    let q = QuantAnySizeOwned {
        phi_hidden: ph,
        head_hidden: rh,
        w1,
        b1,
        rq1_mult,
        rq1_shift,
        w2,
        b2,
        rq2_mult,
        rq2_shift,
        w3,
        b3,
        rq3_mult,
        rq3_shift,
        w4,
        b4: b4[0],
        rq4_mult: rq4_mult[0],
        rq4_shift: rq4_shift[0],
    };
    q.as_ref().check().map_err(QuantiseError::Check)?;
    Ok((q, cal))
}

/// The source of a quantised any-size policy file: `POLICY` and `META`, data
/// only, as [`write_quant_source`] writes for the per-N policies.
pub fn write_quant_anysize_source(q: &QuantAnySizeRef<'_>, meta: &QuantMeta<'_>) -> String {
    let (ph, rh) = (q.phi_hidden, q.head_hidden);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "// Quantised any-size policy `{}`: written by controller::quant::quantise \
         (examples/quantize.rs), do not edit.\n\
         // int8 weights, integer-only forward pass (controller::quant::anysize), from the \
         f32 policy `{}`.\n",
        meta.name, meta.source
    );
    let _ = writeln!(
        s,
        "/// The integer any-size policy.\n\
         pub static POLICY: controller::quant::anysize::QuantAnySize<{ph}, {rh}> = \
         controller::quant::anysize::QuantAnySize {{"
    );
    let rows = |s: &mut String, name: &str, v: &[i8], cols: usize, group: usize| {
        let _ = write!(s, "    {name}: [");
        for unit in v.chunks(cols * group) {
            s.push_str("\n        ");
            if group > 1 {
                s.push('[');
                for part in unit.chunks(cols) {
                    s.push_str("\n            ");
                    ints(s, part, "            ");
                    s.push(',');
                }
                s.push_str("\n        ]");
            } else {
                ints(s, unit, "        ");
            }
            s.push(',');
        }
        s.push_str("\n    ],\n");
    };
    let list = |s: &mut String, name: &str, f: &dyn Fn(&mut String)| {
        let _ = write!(s, "    {name}: ");
        f(s);
        s.push_str(",\n");
    };
    rows(&mut s, "w1", q.w1, FEATURES, 1);
    list(&mut s, "b1", &|s| ints(s, q.b1, "    "));
    list(&mut s, "rq1_mult", &|s| ints(s, q.rq1_mult, "    "));
    list(&mut s, "rq1_shift", &|s| ints(s, q.rq1_shift, "    "));
    rows(&mut s, "w2", q.w2, ph, 1);
    list(&mut s, "b2", &|s| ints(s, q.b2, "    "));
    list(&mut s, "rq2_mult", &|s| ints(s, q.rq2_mult, "    "));
    list(&mut s, "rq2_shift", &|s| ints(s, q.rq2_shift, "    "));
    rows(&mut s, "w3", q.w3, ph, 2);
    list(&mut s, "b3", &|s| ints(s, q.b3, "    "));
    list(&mut s, "rq3_mult", &|s| ints(s, q.rq3_mult, "    "));
    list(&mut s, "rq3_shift", &|s| ints(s, q.rq3_shift, "    "));
    list(&mut s, "w4", &|s| ints(s, q.w4, "    "));
    let _ = writeln!(
        s,
        "    b4: {},\n    rq4_mult: [{}],\n    rq4_shift: [{}],\n}};\n",
        q.b4, q.rq4_mult, q.rq4_shift
    );
    write_meta(&mut s, meta);
    s
}
