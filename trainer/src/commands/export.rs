//! `trainer export`: a run's policy as a Rust source file for the controller crate, in
//! the controller's own format ([`controller::export::write_policy_source`]), with its
//! metadata and a reference rollout computed with the controller's forward pass.
//!
//! # The reference rollout
//!
//! [`controller::PolicyMeta`] records the preset, swarm size and the run's world, not
//! every physical constant, so the reference episode runs in the environment the metadata
//! describes ([`controller::PolicyMeta::reference_config`]): `EnvConfig::preset(preset,
//! swimmers)` (observations aside: the controller encodes the swarm itself, with the
//! policy's encoding) in the run's own world (its noise on: the replays draw the same
//! numbers), the target half-width `d_f` for a curriculum run, reset with the
//! evaluation's first seed ([`crate::commands::eval::episode_seed`]). The replays in
//! `tests`, `controller`'s tests and the firmware rebuild exactly that environment. A run
//! trained with other physics still exports (its evaluation figures use its own
//! environment), with a note.
//!
//! # Registration
//!
//! When the output file's folder holds a `mod.rs` (as `controller/src/policies/` does),
//! the policy is registered there with [`controller::export::register_policy`]; a policy
//! already registered is left as it is, so exporting again only replaces the file. The
//! policy file is written before `mod.rs`, each atomically, so `mod.rs` never names a
//! missing file.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use controller::{rollout, Algorithm, Controller, EvalSummary, PolicyMeta, ReferenceRollout};
use sim::{EnvConfig, SwarmEnv};

use super::distill::DistillReport;
use super::eval::{episode_seed, evaluate_checkpoint, not_a_controller_policy, EvalReport};
use crate::algo::config::Algo;
use crate::algo::policy::owned_actor;
use crate::rundir::atomic::write_atomic;
use crate::rundir::checkpoint::Checkpoint;

/// Actions whose bits are written out in full beside the digest, for a readable first
/// difference when a replay does not match.
pub const FIRST_ACTIONS: usize = 16;

/// The reference episode the metadata describes, run with `policy`: the preset's
/// environment in `world`, the half-width `half_width` if set, reset with `seed`.
pub fn reference_rollout(
    policy: &dyn Controller,
    preset: sim::Preset,
    swimmers: usize,
    world: sim::World,
    half_width: Option<f32>,
    seed: u64,
    first_actions: &mut [u32],
) -> Result<controller::RolloutSummary> {
    let mut config = EnvConfig::preset(preset, swimmers);
    config.world = world;
    let mut env = SwarmEnv::new(config).context("cannot build the reference environment")?;
    if let Some(w) = half_width {
        env.set_target_half_width(w)
            .context("cannot set the reference target half-width")?;
    }
    rollout(policy, &mut env, seed, first_actions).context("reference rollout")
}

/// What an export wrote.
#[derive(Debug, Clone)]
pub struct ExportSummary {
    /// The policy file.
    pub file: PathBuf,
    /// The `mod.rs` the policy was registered in (newly or already).
    pub registered_in: Option<PathBuf>,
    /// The evaluation recorded in the metadata.
    pub eval: EvalReport,
    /// Reference rollout: steps, absorbed, digest.
    pub reference: (u32, u32, u64),
}

/// Exports the policy of `ck` to `out` under module name `name` (see the module docs).
pub fn export_checkpoint(
    ck: &Checkpoint,
    out: &Path,
    name: &str,
    eval_episodes: u32,
    seed: Option<u64>,
) -> Result<ExportSummary> {
    export_checkpoint_of(ck, out, name, eval_episodes, seed, None)
}

/// [`export_checkpoint`], with the `distill.json` of a distilled run: a run with no RL
/// step is then registered as distilled (its rounds, its teacher's rollout base and its
/// mean steps), not with a training return it does not have.
pub fn export_checkpoint_of(
    ck: &Checkpoint,
    out: &Path,
    name: &str,
    eval_episodes: u32,
    seed: Option<u64>,
    distilled: Option<&DistillReport>,
) -> Result<ExportSummary> {
    controller::export::check_name(name).map_err(|e| anyhow::anyhow!("{e}"))?;
    ck.check_shapes()?;
    let cfg = &ck.config;
    // An MLP policy, or an any-size one (`--net anysize`, exported as
    // `controller::AnySizePolicy`, its reference episode with the run's largest swarm).
    let anysize = cfg.train.anysize.is_some();
    let (mlp, any) = owned_actor(&ck.trainer)?;
    let mlp_ref = mlp
        .as_ref()
        .map(|o| o.as_ref())
        .transpose()
        .map_err(not_a_controller_policy)?;
    let any_ref = any
        .as_ref()
        .map(|o| o.as_ref())
        .transpose()
        .map_err(not_a_controller_policy)?;
    let (policy, hidden): (&dyn Controller, usize) = match (&mlp_ref, &any_ref) {
        (Some(p), _) => (p, p.hidden()),
        (None, Some(p)) => (p, p.parts().phi_hidden),
        (None, None) => bail!("the run has no policy to export"),
    };
    let seed = seed.unwrap_or(cfg.seed());
    let eval = evaluate_checkpoint(ck, eval_episodes, Some(seed), None)?;
    let half_width = cfg.train.curriculum.map(|c| c.d_f);
    let mut first = [0u32; FIRST_ACTIONS];
    let ref_seed = episode_seed(seed, 0);
    let world = cfg.train.env.world;
    let r = reference_rollout(
        policy,
        cfg.preset.preset(),
        cfg.swimmers,
        world,
        half_width,
        ref_seed,
        &mut first,
    )?;
    let used = (r.steps as usize).min(FIRST_ACTIONS);
    let reference = ReferenceRollout {
        seed: ref_seed,
        target_half_width: half_width,
        world,
        steps: r.steps,
        absorbed: r.absorbed,
        digest: r.digest,
        first_actions: &first[..used],
    };
    let mut meta_env = EnvConfig::preset(cfg.preset.preset(), cfg.swimmers);
    meta_env.world = world;
    if let (Some(w), sim::TargetRule::Random { half_width, .. }) =
        (reference.target_half_width, &mut meta_env.target)
    {
        *half_width = w;
    }
    // The encoding is the policy's own (the controller encodes the swarm itself).
    meta_env.encoding = cfg.train.env.encoding;
    let mut run_env = cfg.train.env;
    if let (Some(w), sim::TargetRule::Random { half_width, .. }) =
        (reference.target_half_width, &mut run_env.target)
    {
        *half_width = w;
    }
    if meta_env != run_env {
        eprintln!(
            "note: the run's environment differs from preset {}'s defaults; the reference rollout uses the preset's \
             environment (what the metadata records), the evaluation figures the run's own",
            cfg.preset
        );
    }
    let train_return = ck.return_last100();
    let meta = PolicyMeta {
        name,
        preset: cfg.preset.name(),
        swimmers: cfg.swimmers,
        encoding: cfg.train.env.encoding,
        hidden,
        algorithm: match cfg.algo() {
            Algo::Ppo => Algorithm::Ppo,
            Algo::Rpo => Algorithm::Rpo,
        },
        seed: cfg.seed(),
        total_steps: ck.trainer.global_step(),
        train_return,
        eval: EvalSummary {
            episodes: eval.episodes,
            first_seed: eval.first_seed,
            mean_absorbed: eval.policy.mean_absorbed as f32,
            success_rate: eval.policy.success_rate as f32,
        },
        reference,
    };
    let source = match (&mlp_ref, &any_ref) {
        (Some(p), _) => controller::export::write_policy_source(p, &meta),
        (None, Some(p)) => controller::export::write_anysize_source(p, &meta),
        (None, None) => bail!("the run has no policy to export"),
    }
    .map_err(|e| anyhow::anyhow!("{e}"))?;
    write_atomic(out, source.as_bytes())?;
    let doc = wrap(&registry_doc(&meta, &eval, distilled), 96);
    let registered_in = register(out, &meta, &doc, anysize)?;
    Ok(ExportSummary {
        file: out.to_path_buf(),
        registered_in,
        eval,
        reference: (
            meta.reference.steps,
            meta.reference.absorbed,
            meta.reference.digest,
        ),
    })
}

/// Registers the policy in the `mod.rs` beside `out`, if there is one; idempotent.
fn register(
    out: &Path,
    meta: &PolicyMeta<'_>,
    doc: &str,
    anysize: bool,
) -> Result<Option<PathBuf>> {
    let dir = out
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let mod_path = dir.join("mod.rs");
    if !mod_path.exists() {
        return Ok(None);
    }
    let stem = out.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
    if stem != meta.name {
        bail!(
            "{} would be registered in {} as `{}`, but a module of that name must be in {}.rs",
            out.display(),
            mod_path.display(),
            meta.name,
            meta.name
        );
    }
    let text = std::fs::read_to_string(&mod_path)
        .with_context(|| format!("cannot read {}", mod_path.display()))?;
    if text.contains(&format!("pub mod {};", meta.name)) {
        return Ok(Some(mod_path));
    }
    let new = if anysize {
        controller::export::register_anysize(&text, meta.name, doc)
    } else {
        controller::export::register_policy(&text, meta.name, doc)
    }
    .map_err(|e| anyhow::anyhow!("cannot register the policy in {}: {e}", mod_path.display()))?;
    write_atomic(&mod_path, new.as_bytes())?;
    Ok(Some(mod_path))
}

/// The policy's line in `mod.rs`: the run's training, or, for a distilled run with no RL
/// step, its distillation.
fn registry_doc(
    meta: &PolicyMeta<'_>,
    eval: &EvalReport,
    distilled: Option<&DistillReport>,
) -> String {
    let evaluated = format!(
        "eval mean absorbed {:.2} over {} episodes",
        meta.eval.mean_absorbed, meta.eval.episodes
    );
    match distilled {
        Some(d) if meta.total_steps == 0 => {
            let rounds = d.rounds.len().saturating_sub(1);
            let under = match &d.rollout_under {
                Some(u) => format!(
                    ", the search's copies rolled out under the policy of run `{}` (checkpoint FNV-1a {})",
                    u.name, u.checkpoint_fnv1a
                ),
                None => String::new(),
            };
            format!(
                "`{}`, {} swimmers, seed {}, `{}` observations: distilled (`trainer distill`, {rounds} \
                 DAgger rounds{under}; no RL step, so no training return), {evaluated}, {:.0}% of them \
                 all-in, {:.1} mean steps.",
                meta.preset,
                meta.swimmers,
                meta.seed,
                meta.encoding.name(),
                100.0 * eval.policy.success_rate,
                eval.policy.mean_steps
            )
        }
        _ => format!(
            "`{}` on `{}`, {} swimmers, seed {}, {} steps (training return {:.2}, {evaluated}).",
            meta.algorithm.name(),
            meta.preset,
            meta.swimmers,
            meta.seed,
            meta.total_steps,
            meta.train_return,
        ),
    }
}

/// `text` broken into lines of at most `width` characters at spaces (a longer word
/// stays whole on its own line).
fn wrap(text: &str, width: usize) -> String {
    let mut lines: Vec<String> = Vec::new();
    for word in text.split_whitespace() {
        match lines.last_mut() {
            Some(l) if l.chars().count() + 1 + word.chars().count() <= width => {
                l.push(' ');
                l.push_str(word);
            }
            _ => lines.push(word.to_string()),
        }
    }
    lines.join("\n")
}

/// `trainer export --run DIR --out FILE`: the module name is FILE's stem.
pub fn export_run(
    run: &Path,
    out: &Path,
    eval_episodes: u32,
    seed: Option<u64>,
) -> Result<ExportSummary> {
    if out.extension().and_then(|e| e.to_str()) != Some("rs") {
        bail!(
            "--out must name a Rust source file NAME.rs, got {}",
            out.display()
        );
    }
    let name = out
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or_default()
        .to_string();
    controller::export::check_name(&name)
        .map_err(|e| anyhow::anyhow!("bad --out {}: {e}", out.display()))?;
    if eval_episodes == 0 {
        bail!("--eval-episodes must be at least 1");
    }
    let ck = Checkpoint::load(run)?;
    let distilled = if run.join(super::distill::DISTILL_FILE).exists() {
        Some(DistillReport::read(run)?)
    } else {
        None
    };
    export_checkpoint_of(&ck, out, &name, eval_episodes, seed, distilled.as_ref())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::commands::distill::{distill, DistillOptions};

    /// A distilled run (no RL step) is registered as distilled, with its rounds and
    /// mean steps, not with a training return; the line is wrapped.
    #[test]
    #[cfg_attr(
        debug_assertions,
        ignore = "slow in a debug build; run cargo test --release"
    )]
    fn a_distilled_run_is_registered_as_distilled() {
        use crate::env::options::{EncodingName, PresetName};
        let root = tempfile::tempdir().unwrap();
        let mut spec = crate::commands::distill::tests::test_spec(PresetName::Env0, 4, Algo::Ppo);
        spec.options.eval_episodes = 2;
        spec.options.env.encoding = Some(EncodingName::EgoSorted);
        let (run, _) = distill(&spec, &DistillOptions::small(root.path().join("run"))).unwrap();
        let policies = root.path().join("policies");
        std::fs::create_dir_all(&policies).unwrap();
        std::fs::write(
            policies.join("mod.rs"),
            "// BEGIN EXPORTED MODULES\n// END EXPORTED MODULES\n// BEGIN EXPORTED ENTRIES\n    // END EXPORTED ENTRIES\n",
        )
        .unwrap();
        let summary = export_run(&run, &policies.join("distilled_p.rs"), 3, None).unwrap();
        let text = std::fs::read_to_string(policies.join("mod.rs")).unwrap();
        let doc: String = text
            .lines()
            .filter_map(|l| l.strip_prefix("/// "))
            .collect::<Vec<_>>()
            .join(" ");
        let want = format!(
            "`env-0`, 4 swimmers, seed 1, `ego-sorted` observations: distilled (`trainer distill`, 1 \
             DAgger rounds; no RL step, so no training return), eval mean absorbed {:.2} over 3 \
             episodes, {:.0}% of them all-in, {:.1} mean steps.",
            summary.eval.policy.mean_absorbed,
            100.0 * summary.eval.policy.success_rate,
            summary.eval.policy.mean_steps
        );
        assert_eq!(doc, want, "{text}");
        assert!(text.lines().all(|l| l.chars().count() <= 100), "{text}");
        assert!(!text.contains("NaN"), "{text}");
    }

    #[test]
    fn wrap_breaks_at_spaces_within_the_width() {
        assert_eq!(wrap("aa bb cc", 5), "aa bb\ncc");
        assert_eq!(wrap("a  verylongword b", 4), "a\nverylongword\nb");
        assert_eq!(wrap("", 4), "");
    }
}
