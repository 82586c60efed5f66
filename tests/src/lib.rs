//! Cross-crate checks (the tests live in `tests/tests/`): an exported policy, replayed
//! through `sim` with the controller's forward pass, must reproduce its recorded
//! reference rollout bit for bit.
//!
//! [`replay`] is the check; [`parse_exported`] reads an exported source file back
//! into arrays, so a test can check a freshly exported file without compiling it in.

use controller::{rollout, Controller, OwnedPolicy, PolicyMeta, PolicyRef};
use sim::obs::Encoding;
use sim::world::{Drift, Latency, Level};
use sim::{SwarmEnv, World};

/// How a replay differed from the recorded reference.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mismatch {
    /// The policy's name.
    pub name: String,
    /// What differed, in words (first differing action, steps, absorbed, digest).
    pub what: String,
}

impl std::fmt::Display for Mismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "policy `{}` does not replay its reference rollout: {}",
            self.name, self.what
        )
    }
}

/// Rebuilds the reference environment from `meta` ([`PolicyMeta::reference_config`]:
/// `EnvConfig::preset(preset, swimmers)` with the policy's encoding, the recorded world
/// and target half-width), resets it with the recorded seed, runs the
/// episode with `policy`, and compares steps, absorbed count, the recorded first
/// actions and the digest of every action.
///
/// `policy` is any [`Controller`]: a compiled-in [`controller::ExportedPolicy`]'s
/// stored policy, or a [`PolicyRef`] over arrays read back from a file.
pub fn replay(policy: &dyn Controller, meta: &PolicyMeta<'_>) -> Result<(), Mismatch> {
    let fail = |what: String| Mismatch {
        name: meta.name.to_string(),
        what,
    };
    let r = &meta.reference;
    // The preset's physics and target rule, the recorded world (noise, drift and the
    // camera, drawn from sim's seeded generator) and half-width; the observations are
    // the policy's own (a policy trained with `--encoding` differs from its preset
    // there, and the controller encodes the swarm itself anyway).
    let config = meta
        .reference_config()
        .ok_or_else(|| fail(format!("unknown preset `{}`", meta.preset)))?;
    let mut env = SwarmEnv::new(config).map_err(|e| fail(format!("environment: {e}")))?;
    let mut first = vec![0u32; r.first_actions.len()];
    let got =
        rollout(policy, &mut env, r.seed, &mut first).map_err(|e| fail(format!("rollout: {e}")))?;
    let mut problems = Vec::new();
    if let Some(k) = first.iter().zip(r.first_actions).position(|(a, b)| a != b) {
        problems.push(format!(
            "action {k} is {:e} (bits {:08x}), recorded {:e} (bits {:08x})",
            f32::from_bits(first[k]),
            first[k],
            f32::from_bits(r.first_actions[k]),
            r.first_actions[k]
        ));
    }
    if got.steps != r.steps {
        problems.push(format!("{} steps, recorded {}", got.steps, r.steps));
    }
    if got.absorbed != r.absorbed {
        problems.push(format!(
            "{} absorbed, recorded {}",
            got.absorbed, r.absorbed
        ));
    }
    if got.digest != r.digest {
        problems.push(format!(
            "action digest {:016x}, recorded {:016x}",
            got.digest, r.digest
        ));
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(fail(problems.join("; ")))
    }
}

/// An exported policy file read back: the arrays and the metadata fields the replay needs.
#[derive(Debug, Clone, PartialEq)]
pub struct ParsedPolicy {
    /// Module name.
    pub name: String,
    /// Preset name.
    pub preset: String,
    /// Encoding, swarm size, hidden width, the weights (input-major as exported:
    /// `w1[j * hidden + i]` from input `j` to unit `i`) and the normalisation.
    pub weights: OwnedPolicy,
    /// Reference seed.
    pub ref_seed: u64,
    /// Reference target half-width.
    pub ref_half_width: Option<f32>,
    /// The world of the reference episode.
    pub ref_world: World,
    /// Reference steps.
    pub ref_steps: u32,
    /// Reference absorbed count.
    pub ref_absorbed: u32,
    /// Reference digest.
    pub ref_digest: u64,
    /// Reference first actions (bits).
    pub ref_first_actions: Vec<u32>,
}

/// The text of field `name: ...` up to the next field at the same indent.
fn field<'a>(block: &'a str, name: &str) -> Result<&'a str, String> {
    let key = format!("\n    {name}: ");
    let start = block
        .find(&key)
        .ok_or_else(|| format!("field `{name}` not found"))?
        + key.len();
    let rest = &block[start..];
    // The next field (or the end of the struct) starts a line with 4 spaces and a letter,
    // or with `}`.
    let end = rest
        .match_indices('\n')
        .map(|(i, _)| i)
        .find(|&i| {
            let line = &rest[i + 1..];
            line.starts_with('}')
                || (line.starts_with("    ")
                    && line[4..].starts_with(|c: char| c.is_ascii_lowercase()))
        })
        .unwrap_or(rest.len());
    Ok(rest[..end].trim().trim_end_matches(','))
}

fn floats(text: &str) -> Result<Vec<f32>, String> {
    text.split(|c: char| c == ',' || c == '[' || c == ']' || c.is_whitespace())
        .filter(|t| !t.is_empty())
        .map(|t| t.parse::<f32>().map_err(|e| format!("`{t}`: {e}")))
        .collect()
}

fn number<T: std::str::FromStr>(text: &str) -> Result<T, String>
where
    T::Err: std::fmt::Display,
{
    text.trim().parse().map_err(|e| format!("`{text}`: {e}"))
}

fn hex_u64(text: &str) -> Result<u64, String> {
    u64::from_str_radix(text.trim().trim_start_matches("0x"), 16)
        .map_err(|e| format!("`{text}`: {e}"))
}

/// Reads the `world:` expression `controller::export::world_literal` writes.
fn parse_world(text: &str) -> Result<World, String> {
    if text.trim() == "controller::sim::World::OFF" {
        return Ok(World::OFF);
    }
    // Every number in field order: two per level, two for the drift, two for latency.
    let v: Vec<f32> = text
        .split(|c: char| !(c.is_ascii_alphanumeric() || c == '.' || c == '-'))
        .filter_map(|t| t.parse::<f32>().ok().filter(|x| x.is_finite()))
        .collect();
    let [td0, td1, rd0, rd1, ss0, ss1, d0, d1, tn0, tn1, hn0, hn1, l0, l1] = v[..] else {
        return Err(format!(
            "world: expected 14 numbers, got {}: `{text}`",
            v.len()
        ));
    };
    let drift = if text.contains("Drift::Random") {
        Drift::Random {
            speed: Level::range(d0, d1),
        }
    } else {
        Drift::Fixed { x: d0, y: d1 }
    };
    Ok(World {
        translational_diffusion: Level::range(td0, td1),
        rotational_diffusion: Level::range(rd0, rd1),
        speed_spread: Level::range(ss0, ss1),
        drift,
        tracking_noise: Level::range(tn0, tn1),
        heading_noise: Level::range(hn0, hn1),
        latency: Latency {
            lo: l0 as u32,
            hi: l1 as u32,
        },
    })
}

/// Reads an exported policy file (the format of `controller::export`) back into arrays.
pub fn parse_exported(src: &str) -> Result<ParsedPolicy, String> {
    let p_start = src.find("pub static POLICY").ok_or("no POLICY")?;
    let m_start = src.find("pub const META").ok_or("no META")?;
    let policy = &src[p_start..m_start];
    let meta = &src[m_start..];
    let r_start = meta
        .find("reference: controller::ReferenceRollout")
        .ok_or("no reference")?;
    let (meta_head, reference) = meta.split_at(r_start);
    let reference = reference.replace("\n        ", "\n    ");
    let encoding_name = field(policy, "encoding")?
        .rsplit("::")
        .next()
        .unwrap_or_default()
        .to_string();
    let encoding = match encoding_name.as_str() {
        "Full" => Encoding::Full,
        "Positions" => Encoding::Positions,
        "Mean" => Encoding::Mean,
        "MeanFree" => Encoding::MeanFree,
        "FullBearing" => Encoding::FullBearing,
        "Relative" => Encoding::Relative,
        "Ego" => Encoding::Ego,
        "EgoRays" => Encoding::EgoRays,
        "EgoSorted" => Encoding::EgoSorted,
        "EgoPath" => Encoding::EgoPath,
        "EgoPathLift" => Encoding::EgoPathLift,
        "EgoPathSorted" => Encoding::EgoPathSorted,
        other => return Err(format!("unknown encoding `{other}`")),
    };
    let unquote = |s: &str| s.trim().trim_matches('"').to_string();
    let half_width = field(&reference, "target_half_width")?;
    let ref_half_width = match half_width.strip_prefix("Some(") {
        Some(v) => Some(number::<f32>(v.trim_end_matches(')'))?),
        None => None,
    };
    let first = field(&reference, "first_actions")?;
    let inner = first
        .split_once('[')
        .and_then(|(_, r)| r.split_once(']'))
        .map(|(i, _)| i)
        .ok_or("first_actions is not a slice literal")?;
    let ref_first_actions = inner
        .split(|c: char| c == ',' || c == '[' || c == ']' || c.is_whitespace())
        .filter(|t| !t.is_empty())
        .map(|t| {
            u32::from_str_radix(t.trim_start_matches("0x"), 16).map_err(|e| format!("`{t}`: {e}"))
        })
        .collect::<Result<Vec<u32>, String>>()?;
    Ok(ParsedPolicy {
        name: unquote(field(meta_head, "name")?),
        preset: unquote(field(meta_head, "preset")?),
        weights: OwnedPolicy {
            encoding,
            swimmers: number(field(policy, "swimmers")?)?,
            hidden: number(field(meta_head, "hidden")?)?,
            w1: floats(field(policy, "w1")?)?,
            b1: floats(field(policy, "b1")?)?,
            w2: floats(field(policy, "w2")?)?,
            b2: floats(field(policy, "b2")?)?,
            w3: floats(field(policy, "w3")?)?,
            b3: number(field(policy, "b3")?)?,
            obs_mean: floats(field(policy, "obs_mean")?)?,
            obs_var: floats(field(policy, "obs_var")?)?,
        },
        ref_seed: number(field(&reference, "seed")?)?,
        ref_half_width,
        ref_world: parse_world(field(&reference, "world")?)?,
        ref_steps: number(field(&reference, "steps")?)?,
        ref_absorbed: number(field(&reference, "absorbed")?)?,
        ref_digest: hex_u64(field(&reference, "digest")?)?,
        ref_first_actions,
    })
}

impl ParsedPolicy {
    /// The checked forward pass over the parsed arrays ([`OwnedPolicy::as_ref`]).
    pub fn policy(&self) -> Result<PolicyRef<'_>, controller::PolicyError> {
        self.weights.as_ref()
    }

    /// The metadata fields [`replay`] reads (training figures left at zero).
    pub fn meta(&self) -> PolicyMeta<'_> {
        PolicyMeta {
            name: &self.name,
            preset: &self.preset,
            swimmers: self.weights.swimmers,
            encoding: self.weights.encoding,
            hidden: self.weights.hidden,
            algorithm: controller::Algorithm::Ppo,
            seed: 0,
            total_steps: 0,
            train_return: 0.0,
            eval: controller::EvalSummary {
                episodes: 0,
                first_seed: 0,
                mean_absorbed: 0.0,
                success_rate: 0.0,
            },
            reference: controller::ReferenceRollout {
                seed: self.ref_seed,
                target_half_width: self.ref_half_width,
                world: self.ref_world,
                steps: self.ref_steps,
                absorbed: self.ref_absorbed,
                digest: self.ref_digest,
                first_actions: &self.ref_first_actions,
            },
        }
    }
}
