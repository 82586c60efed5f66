//! Writing an exported policy as Rust source (feature `std`; for the trainer).
//!
//! An exported policy is one data-only file `controller/src/policies/NAME.rs`:
//!
//! ```text
//! // header comments (what, from which run)
//! pub const OBS: usize = ..;
//! pub static POLICY: controller::Policy<OBS, H> = controller::Policy { .. };
//! pub const META: controller::PolicyMeta<'static> = controller::PolicyMeta { .. };
//! ```
//!
//! plus two lines in `policies/mod.rs` ([`register_policy`]). Floats are written
//! with Rust's shortest round-trip formatting, so the compiled-in values have
//! exactly the bits of the `f32`s exported; the tests check that.
//!
//! The trainer's whole export is [`export_to_dir`]:
//!
//! ```no_run
//! # fn demo(policy: controller::PolicyRef<'_>, meta: controller::PolicyMeta<'_>) -> std::io::Result<()> {
//! controller::export::export_to_dir(std::path::Path::new("controller/src/policies"), &policy, &meta)?;
//! # Ok(()) }
//! ```

use std::fmt::Write as _;
use std::format;
use std::path::{Path, PathBuf};
use std::string::String;

use crate::{PolicyMeta, PolicyRef, Weight};

/// Why a policy cannot be exported.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ExportError {
    /// The name is not a lowercase Rust identifier (`[a-z][a-z0-9_]*`).
    BadName(String),
    /// The metadata disagrees with the weights.
    MetaMismatch(&'static str),
    /// `policies/mod.rs` lacks the `BEGIN`/`END` markers.
    MissingMarkers,
    /// A policy of that name is already registered.
    AlreadyRegistered(String),
}

impl core::fmt::Display for ExportError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ExportError::BadName(n) => write!(
                f,
                "policy name `{n}` must match [a-z][a-z0-9_]* (it becomes a module name)"
            ),
            ExportError::MetaMismatch(field) => {
                write!(f, "metadata field `{field}` disagrees with the weights")
            }
            ExportError::MissingMarkers => {
                f.write_str("policies/mod.rs lacks the BEGIN/END EXPORTED markers")
            }
            ExportError::AlreadyRegistered(n) => write!(f, "policy `{n}` is already registered"),
        }
    }
}

impl std::error::Error for ExportError {}

impl From<ExportError> for std::io::Error {
    fn from(e: ExportError) -> Self {
        std::io::Error::new(std::io::ErrorKind::InvalidInput, e)
    }
}

/// Checks that `name` can be a module name.
pub fn check_name(name: &str) -> Result<(), ExportError> {
    let mut chars = name.chars();
    let ok = matches!(chars.next(), Some('a'..='z'))
        && chars.all(|c| matches!(c, 'a'..='z' | '0'..='9' | '_'));
    if ok {
        Ok(())
    } else {
        Err(ExportError::BadName(name.into()))
    }
}

/// An `f32` as a Rust expression: Debug's shortest form that parses back to the
/// same bits, and the constants for NaN and the infinities, which Debug spells
/// `NaN` and `inf` (not Rust). A distilled run has no training return: NaN.
struct F32Literal(f32);

impl core::fmt::Display for F32Literal {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self.0 {
            v if v.is_nan() => f.write_str("f32::NAN"),
            f32::INFINITY => f.write_str("f32::INFINITY"),
            f32::NEG_INFINITY => f.write_str("f32::NEG_INFINITY"),
            v => write!(f, "{v:?}"),
        }
    }
}

fn floats<W: Weight>(out: &mut String, values: &[W], indent: &str) {
    out.push('[');
    for (i, v) in values.iter().enumerate() {
        if i % 8 == 0 {
            out.push('\n');
            out.push_str(indent);
            out.push_str("    ");
        } else {
            out.push(' ');
        }
        let _ = v.write_literal(out);
        out.push(',');
    }
    out.push('\n');
    out.push_str(indent);
    out.push(']');
}

fn matrix<W: Weight>(out: &mut String, values: &[W], cols: usize, indent: &str) {
    out.push('[');
    for row in values.chunks(cols.max(1)) {
        out.push('\n');
        out.push_str(indent);
        out.push_str("    ");
        floats(out, row, &format!("{indent}    "));
        out.push(',');
    }
    out.push('\n');
    out.push_str(indent);
    out.push(']');
}

fn encoding_path(e: sim::obs::Encoding) -> &'static str {
    use sim::obs::Encoding::*;
    match e {
        Full => "Full",
        Positions => "Positions",
        Mean => "Mean",
        MeanFree => "MeanFree",
        FullBearing => "FullBearing",
        Relative => "Relative",
        Ego => "Ego",
        EgoRays => "EgoRays",
        EgoSorted => "EgoSorted",
        EgoPath => "EgoPath",
        EgoPathLift => "EgoPathLift",
        EgoPathSorted => "EgoPathSorted",
    }
}

/// The source of the exported file for `policy` and `meta` (`meta.name` is the
/// module name). The file holds only data, see the [module docs](self).
///
/// ```
/// # use controller::*;
/// # use controller::sim::obs::Encoding;
/// let (w1, b, w2, w3, mean, var) = ([0.5f32; 12], [0.0f32; 2], [0.0f32; 4], [1.0f32; 2], [0.0f32; 6], [1.0f32; 6]);
/// let p = PolicyRef::new(PolicyParts { encoding: Encoding::Full, swimmers: 1, hidden: 2,
///     w1: &w1, b1: &b, w2: &w2, b2: &b, w3: &w3, b3: 0.0, obs_mean: &mean, obs_var: &var }).unwrap();
/// let meta = PolicyMeta { name: "tiny", preset: "env-0", swimmers: 1, encoding: Encoding::Full,
///     hidden: 2, algorithm: Algorithm::Ppo, seed: 1, total_steps: 10, train_return: 0.0,
///     eval: EvalSummary { episodes: 0, first_seed: 0, mean_absorbed: 0.0, success_rate: 0.0 },
///     reference: ReferenceRollout { seed: 0, target_half_width: None,
///         world: controller::sim::World::OFF, steps: 0, absorbed: 0,
///         digest: 0, first_actions: &[] } };
/// let src = controller::export::write_policy_source(&p, &meta).unwrap();
/// assert!(src.contains("pub static POLICY: controller::Policy<OBS, 2>"));
/// ```
pub fn write_policy_source<W: Weight>(
    policy: &PolicyRef<'_, W>,
    meta: &PolicyMeta<'_>,
) -> Result<String, ExportError> {
    check_name(meta.name)?;
    if meta.swimmers != policy.swimmers() {
        return Err(ExportError::MetaMismatch("swimmers"));
    }
    if meta.encoding != policy.encoding() {
        return Err(ExportError::MetaMismatch("encoding"));
    }
    if meta.hidden != policy.hidden() {
        return Err(ExportError::MetaMismatch("hidden"));
    }
    let p = policy.parts();
    let (obs, h) = (policy.obs_len(), policy.hidden());
    let mut s = String::new();
    let _ = writeln!(
        s,
        "// Exported policy `{}`: written by controller::export, do not edit.\n\
         // {} policy on {}, {} swimmers, `{}` observations, seed {}, {} steps.\n\
         // Data only: the forward pass is controller::policy.\n",
        meta.name,
        meta.algorithm.name(),
        meta.preset,
        meta.swimmers,
        meta.encoding.name(),
        meta.seed,
        meta.total_steps
    );
    let _ = writeln!(
        s,
        "/// Observation length.\npub const OBS: usize = {obs};\n"
    );
    let _ = writeln!(
        s,
        "/// The actor mean network and its frozen observation normalisation.\n\
         pub static POLICY: controller::Policy<OBS, {h}{storage}> = controller::Policy {{",
        storage = if W::RUST_TYPE == "f32" {
            String::new()
        } else {
            format!(", {}", W::RUST_TYPE)
        }
    );
    let _ = writeln!(
        s,
        "    encoding: controller::sim::obs::Encoding::{},",
        encoding_path(p.encoding)
    );
    let _ = writeln!(s, "    swimmers: {},", p.swimmers);
    let field = |s: &mut String, name: &str, v: &[f32]| {
        let _ = write!(s, "    {name}: ");
        floats(s, v, "    ");
        s.push_str(",\n");
    };
    let mat = |s: &mut String, name: &str, v: &[W], cols: usize| {
        let _ = write!(s, "    {name}: ");
        matrix(s, v, cols, "    ");
        s.push_str(",\n");
    };
    field(&mut s, "obs_mean", p.obs_mean);
    field(&mut s, "obs_var", p.obs_var);
    mat(&mut s, "w1", p.w1, h);
    field(&mut s, "b1", p.b1);
    mat(&mut s, "w2", p.w2, h);
    field(&mut s, "b2", p.b2);
    field(&mut s, "w3", p.w3);
    let _ = writeln!(s, "    b3: {:?},\n}};\n", p.b3);

    s.push_str(&meta_source(meta));
    Ok(s)
}

/// The `pub const META` item of an exported file.
fn meta_source(meta: &PolicyMeta<'_>) -> String {
    let mut s = String::new();
    let e = &meta.eval;
    let r = &meta.reference;
    let half_width = match r.target_half_width {
        Some(w) => format!("Some({w:?})"),
        None => "None".into(),
    };
    let mut first = String::from("&[");
    for (i, bits) in r.first_actions.iter().enumerate() {
        if i % 8 == 0 {
            first.push_str("\n            ");
        } else {
            first.push(' ');
        }
        let _ = write!(first, "0x{bits:08x},");
    }
    first.push_str(if r.first_actions.is_empty() {
        "]"
    } else {
        "\n        ]"
    });
    let _ = write!(
        s,
        "/// What training recorded, including the reference rollout.\n\
         pub const META: controller::PolicyMeta<'static> = controller::PolicyMeta {{\n    \
             name: {name:?},\n    preset: {preset:?},\n    swimmers: {n},\n    \
             encoding: controller::sim::obs::Encoding::{enc},\n    hidden: {h},\n    \
             algorithm: controller::Algorithm::{alg},\n    seed: {seed},\n    \
             total_steps: {steps},\n    train_return: {ret},\n    \
             eval: controller::EvalSummary {{\n        episodes: {ee},\n        \
             first_seed: {efs},\n        mean_absorbed: {ema},\n        success_rate: {esr},\n    }},\n    \
             reference: controller::ReferenceRollout {{\n        seed: {rs},\n        \
             target_half_width: {half_width},\n        world: {world},\n        steps: {rst},\n        absorbed: {ra},\n        \
             digest: 0x{rd:016x},\n        first_actions: {first},\n    }},\n}};\n",
        name = meta.name,
        preset = meta.preset,
        n = meta.swimmers,
        h = meta.hidden,
        enc = encoding_path(meta.encoding),
        alg = match meta.algorithm {
            crate::Algorithm::Ppo => "Ppo",
            crate::Algorithm::Rpo => "Rpo",
        },
        seed = meta.seed,
        steps = meta.total_steps,
        ret = F32Literal(meta.train_return),
        ee = e.episodes,
        efs = e.first_seed,
        ema = F32Literal(e.mean_absorbed),
        esr = F32Literal(e.success_rate),
        rs = r.seed,
        world = world_literal(&r.world, "        "),
        rst = r.steps,
        ra = r.absorbed,
        rd = r.digest,
    );
    s
}

/// The source of the exported file of an any-size policy: `pub static POLICY:
/// controller::AnySizePolicy<P, R>` and `META` (its `swimmers` is the reference
/// episode's swarm size; `hidden` is `P`). Data only, as [`write_policy_source`].
pub fn write_anysize_source(
    policy: &crate::AnySizeRef<'_>,
    meta: &PolicyMeta<'_>,
) -> Result<String, ExportError> {
    check_name(meta.name)?;
    let p = policy.parts();
    if meta.hidden != p.phi_hidden {
        return Err(ExportError::MetaMismatch("hidden"));
    }
    if meta.encoding != sim::obs::Encoding::Ego {
        return Err(ExportError::MetaMismatch("encoding"));
    }
    let mut s = String::new();
    let _ = writeln!(
        s,
        "// Exported any-size policy `{}`: written by controller::export, do not edit.\n\
         // {} policy on {}, any swarm size (reference episode: {} swimmers), seed {}, {} steps.\n\
         // Data only: the forward pass is controller::anysize.\n",
        meta.name,
        meta.algorithm.name(),
        meta.preset,
        meta.swimmers,
        meta.seed,
        meta.total_steps
    );
    let _ = writeln!(
        s,
        "/// The any-size actor mean network.\n\
         pub static POLICY: controller::AnySizePolicy<{}, {}> = controller::AnySizePolicy {{",
        p.phi_hidden, p.head_hidden
    );
    let field = |s: &mut String, name: &str, v: &[f32]| {
        let _ = write!(s, "    {name}: ");
        floats(s, v, "    ");
        s.push_str(",\n");
    };
    let mat = |s: &mut String, name: &str, v: &[f32], cols: usize| {
        let _ = write!(s, "    {name}: ");
        matrix(s, v, cols, "    ");
        s.push_str(",\n");
    };
    mat(&mut s, "w1", p.w1, p.phi_hidden);
    field(&mut s, "b1", p.b1);
    mat(&mut s, "w2", p.w2, p.phi_hidden);
    field(&mut s, "b2", p.b2);
    mat(&mut s, "w3_mean", p.w3_mean, p.head_hidden);
    mat(&mut s, "w3_max", p.w3_max, p.head_hidden);
    field(&mut s, "b3", p.b3);
    field(&mut s, "w4", p.w4);
    let _ = writeln!(s, "    b4: {:?},\n}};\n", p.b4);
    s.push_str(&meta_source(meta));
    Ok(s)
}

/// `world` as a Rust constant expression: `controller::sim::World::OFF` for the ideal
/// world, else a `controller::sim::World { .. }` literal of every field, one a line
/// (continuation lines indented by `indent` and four more spaces). Floats are written
/// with Rust's shortest round-trip form, so the compiled-in world has the exact bits.
///
/// ```
/// use controller::sim::World;
/// assert_eq!(controller::export::world_literal(&World::OFF, ""), "controller::sim::World::OFF");
/// let lab = controller::export::world_literal(&World::LAB, "");
/// assert!(lab.contains("speed_spread: controller::sim::world::Level { lo: 0.1, hi: 0.1 },"));
/// assert!(lab.contains("latency: controller::sim::world::Latency { lo: 1, hi: 1 },"));
/// ```
pub fn world_literal(w: &sim::World, indent: &str) -> String {
    use sim::world::{Drift, Level};
    if *w == sim::World::OFF {
        return "controller::sim::World::OFF".into();
    }
    let level = |l: &Level| {
        format!(
            "controller::sim::world::Level {{ lo: {:?}, hi: {:?} }}",
            l.lo, l.hi
        )
    };
    let drift = match w.drift {
        Drift::Fixed { x, y } => {
            format!("controller::sim::world::Drift::Fixed {{ x: {x:?}, y: {y:?} }}")
        }
        Drift::Random { speed } => format!(
            "controller::sim::world::Drift::Random {{ speed: {} }}",
            level(&speed)
        ),
    };
    let fields = [
        ("translational_diffusion", level(&w.translational_diffusion)),
        ("rotational_diffusion", level(&w.rotational_diffusion)),
        ("speed_spread", level(&w.speed_spread)),
        ("drift", drift),
        ("tracking_noise", level(&w.tracking_noise)),
        ("heading_noise", level(&w.heading_noise)),
        (
            "latency",
            format!(
                "controller::sim::world::Latency {{ lo: {}, hi: {} }}",
                w.latency.lo, w.latency.hi
            ),
        ),
    ];
    let mut s = String::from("controller::sim::World {\n");
    for (name, value) in fields {
        let _ = writeln!(s, "{indent}    {name}: {value},");
    }
    s.push_str(indent);
    s.push('}');
    s
}

const MODULES_END: &str = "// END EXPORTED MODULES";

/// Attributes written before each `pub mod NAME;`: the generated data is left
/// as written by rustfmt, and trained weights that happen to look like `pi` or
/// `e` do not trip clippy's lints.
pub const MODULE_ATTRIBUTES: &str =
    "#[rustfmt::skip]\n#[allow(clippy::approx_constant, clippy::excessive_precision)]\n";
const ENTRIES_END: &str = "// END EXPORTED ENTRIES";

/// `mod_rs` (the text of `policies/mod.rs`) with policy `name` registered: a
/// documented `pub mod name;` and an `exported!(name),` entry of `ALL`, each
/// inserted before its `END` marker. For a [`crate::Bf16`] policy use
/// [`register_policy_with`] and `"exported_bf16"`.
///
/// ```
/// let src = "// BEGIN EXPORTED MODULES\n// END EXPORTED MODULES\n\
///            // BEGIN EXPORTED ENTRIES\n    // END EXPORTED ENTRIES\n";
/// let out = controller::export::register_policy(src, "p1", "A test.").unwrap();
/// let module = format!("/// A test.\n{}pub mod p1;\n// END EXPORTED MODULES", controller::export::MODULE_ATTRIBUTES);
/// assert!(out.contains(&module));
/// assert!(out.contains("    exported!(p1),\n    // END EXPORTED ENTRIES"));
/// assert!(controller::export::register_policy(&out, "p1", "again").is_err());
/// ```
pub fn register_policy(mod_rs: &str, name: &str, doc: &str) -> Result<String, ExportError> {
    register_policy_with(mod_rs, name, doc, "exported")
}

/// [`register_policy`] with the registry macro given: `"exported"` for `f32`
/// weights, `"exported_bf16"` for [`crate::Bf16`] ([`Weight::REGISTRY_MACRO`]).
pub fn register_policy_with(
    mod_rs: &str,
    name: &str,
    doc: &str,
    registry_macro: &str,
) -> Result<String, ExportError> {
    register_in(mod_rs, name, doc, registry_macro, ENTRIES_END)
}

const ANYSIZE_ENTRIES_END: &str = "// END ANYSIZE ENTRIES";

/// [`register_policy`] for an any-size policy: its `exported_anysize!(name)` entry
/// goes into `ANYSIZE` (before `// END ANYSIZE ENTRIES`), its module beside the others.
///
/// ```
/// let src = "// BEGIN EXPORTED MODULES\n// END EXPORTED MODULES\n\
///            // BEGIN ANYSIZE ENTRIES\n    // END ANYSIZE ENTRIES\n";
/// let out = controller::export::register_anysize(src, "a1", "Any size.").unwrap();
/// assert!(out.contains("pub mod a1;\n// END EXPORTED MODULES"));
/// assert!(out.contains("    exported_anysize!(a1),\n    // END ANYSIZE ENTRIES"));
/// ```
pub fn register_anysize(mod_rs: &str, name: &str, doc: &str) -> Result<String, ExportError> {
    register_in(mod_rs, name, doc, "exported_anysize", ANYSIZE_ENTRIES_END)
}

fn register_in(
    mod_rs: &str,
    name: &str,
    doc: &str,
    registry_macro: &str,
    entries_end: &str,
) -> Result<String, ExportError> {
    check_name(name)?;
    if mod_rs.contains(&format!("pub mod {name};")) {
        return Err(ExportError::AlreadyRegistered(name.into()));
    }
    let m = mod_rs
        .find(MODULES_END)
        .ok_or(ExportError::MissingMarkers)?;
    let e = mod_rs
        .find(entries_end)
        .ok_or(ExportError::MissingMarkers)?;
    if e < m {
        return Err(ExportError::MissingMarkers);
    }
    // The entry goes at the start of the END line, keeping that line's indent.
    let line_start = mod_rs[..e].rfind('\n').map_or(0, |i| i + 1);
    // Both markers on one line (found by fuzzing): there is no entries line.
    if line_start < m + MODULES_END.len() {
        return Err(ExportError::MissingMarkers);
    }
    let indent = &mod_rs[line_start..e];
    let doc: String = doc.lines().map(|l| format!("/// {l}\n")).collect();
    let mut out = String::with_capacity(mod_rs.len() + 128);
    out.push_str(&mod_rs[..m]);
    out.push_str(&doc);
    out.push_str(MODULE_ATTRIBUTES);
    let _ = writeln!(out, "pub mod {name};");
    out.push_str(&mod_rs[m..line_start]);
    let _ = writeln!(out, "{indent}{registry_macro}!({name}),");
    out.push_str(&mod_rs[line_start..]);
    Ok(out)
}

fn write_atomically(path: &Path, contents: &str) -> std::io::Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let file = path
        .file_name()
        .and_then(|f| f.to_str())
        .unwrap_or("policy");
    let tmp = dir.join(format!(".{file}.{}.tmp", std::process::id()));
    std::fs::write(&tmp, contents)?;
    std::fs::rename(&tmp, path).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}

/// Writes `dir/NAME.rs` ([`write_policy_source`]) and registers it in
/// `dir/mod.rs` ([`register_policy`]), each file atomically (temporary file in
/// the same directory, then rename). Returns the path of the new file.
/// `dir` is `controller/src/policies`.
pub fn export_to_dir<W: Weight>(
    dir: &Path,
    policy: &PolicyRef<'_, W>,
    meta: &PolicyMeta<'_>,
) -> std::io::Result<PathBuf> {
    let source = write_policy_source(policy, meta)?;
    let mod_path = dir.join("mod.rs");
    let mod_rs = std::fs::read_to_string(&mod_path)?;
    let doc = format!(
        "`{}` on `{}`, {} swimmers, seed {} (training return {:.2}, eval mean absorbed {:.2}).",
        meta.algorithm.name(),
        meta.preset,
        meta.swimmers,
        meta.seed,
        meta.train_return,
        meta.eval.mean_absorbed
    );
    let new_mod = register_policy_with(&mod_rs, meta.name, &doc, W::REGISTRY_MACRO)?;
    let path = dir.join(format!("{}.rs", meta.name));
    write_atomically(&path, &source)?;
    write_atomically(&mod_path, &new_mod)?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::F32Literal;
    use std::format;

    fn lit(v: f32) -> std::string::String {
        format!("{}", F32Literal(v))
    }

    #[test]
    fn f32_literals_are_rust_and_keep_the_bits() {
        assert_eq!(lit(f32::NAN), "f32::NAN");
        assert_eq!(lit(f32::INFINITY), "f32::INFINITY");
        assert_eq!(lit(f32::NEG_INFINITY), "f32::NEG_INFINITY");
        for v in [0.0f32, -0.0, 1.0, 0.1, -3.5e-9, f32::MAX, f32::MIN_POSITIVE] {
            let text = lit(v);
            assert_eq!(
                text.parse::<f32>().unwrap().to_bits(),
                v.to_bits(),
                "{text}"
            );
        }
    }
}
