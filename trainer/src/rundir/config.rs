//! What a run is configured with, as values: [`RunSpec`] (the cell: preset, swarm size,
//! algorithm, and every option in [`RunOptions`]) becomes the stored [`RunConfig`] in
//! one checked step, [`RunConfig::new`].
//!
//! Why values and not the command line: `trainer train` parses a [`RunSpec`] (every
//! type here derives `clap::Args`, each setting declared once with its default and its
//! doc), and `trainer table` builds one per cell from the sweep-wide [`RunOptions`];
//! neither re-parses argv, and the core never sees it.

use clap::Args;
use serde::{Deserialize, Serialize};

use super::container::FORMAT_VERSION;
use crate::algo::config::{Algo, AlgoConfig, RpoConfig, TrainConfig};
use crate::algo::error::TrainError;
use crate::algo::net::NetKind;
use crate::algo::nn::{Mlp, HIDDEN, WIDTHS};
use crate::algo::trainer::Trainer;
use crate::env::anysize::AnySizeEnv;
use crate::env::options::{env_config, EnvOptions, OptionError, PresetName};

/// Everything that defines a run, stored in `config.json` and in every checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunConfig {
    /// Version of the trainer that started the run.
    pub trainer_version: String,
    /// Checkpoint format version ([`FORMAT_VERSION`]).
    pub checkpoint_format: u32,
    /// Run name (the default directory name).
    pub name: String,
    /// The preset the run started from.
    pub preset: PresetName,
    /// Number of swimmers.
    pub swimmers: usize,
    /// Checkpoint every this many iterations.
    pub checkpoint_every: u64,
    /// Evaluation episodes for the exported controller at the end.
    pub eval_episodes: u32,
    /// Algorithm, hyperparameters (seed included), environment and curriculum.
    pub train: TrainConfig,
}

/// Every option of a run besides its cell: what `trainer train` takes after the preset,
/// swarm size and algorithm, and what `trainer table` gives every run of a sweep.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
pub struct RunOptions {
    /// Hyperparameters (RPO's alpha applies to --algo rpo only).
    #[command(flatten)]
    pub hyper: RpoConfig,
    /// Observations, reward shaping, physics, target and curriculum.
    #[command(flatten)]
    pub env: EnvOptions,
    /// The actor's and critic's network: `mlp` (cleanRL's, on the whole observation) or
    /// `anysize` (one network per swimmer in the `ego` frame, mean and max pooling, a
    /// head: one policy for any swarm size; see --swimmers-range, --dropout).
    #[arg(long, value_enum, default_value_t, help_heading = "Hyperparameters")]
    #[serde(default)]
    pub net: NetKind,
    /// Units in each hidden layer of the actor and critic (`--net mlp`): 32, 64
    /// (cleanRL's, the default), 96 or 128. The controller runs up to 128; a 16-swimmer
    /// `ego-sorted` actor's weights take 30 KiB of flash at 64, 55 KiB at 96 and 90 KiB
    /// at 128 (half with bf16 weight matrices). The width lives in the networks, so
    /// `--resume` keeps it; `config.json` names it when it is not 64.
    #[arg(long, default_value_t = HIDDEN, value_parser = parse_width, help_heading = "Hyperparameters")]
    #[serde(default = "cleanrl_width")]
    pub hidden: usize,
    /// Write a checkpoint (and refresh the metrics files) every this many iterations, and at the end
    /// (one checkpoint of a 1M-step env-0 run costs ~20 ms, mostly fsync and the metrics rewrite;
    /// every 50 iterations keeps that near 1% of the run).
    #[arg(long, default_value_t = 50, help_heading = "Run")]
    pub checkpoint_every: u64,
    /// Deterministic evaluation episodes at the end (the exported controller's metadata; and
    /// `trainer table`'s evaluation of each run).
    #[arg(long, default_value_t = 100, help_heading = "Run")]
    pub eval_episodes: u32,
}

/// `--hidden`: one of [`WIDTHS`].
fn parse_width(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(h) if WIDTHS.contains(&h) => Ok(h),
        _ => Err(format!("must be one of {WIDTHS:?}, got {s:?}")),
    }
}

/// The width of options stored before `--hidden` was a run option: cleanRL's 64.
fn cleanrl_width() -> usize {
    HIDDEN
}

/// The text of `config.json`: the run's configuration, and the width of `trainer`'s
/// networks (`hidden`) when it is not cleanRL's 64, so that a default run's file reads
/// as before. The width is not a field of [`RunConfig`]: it lives in the networks, and
/// the checkpoint (which holds a [`RunConfig`]) keeps its layout.
pub fn config_json(config: &RunConfig, trainer: &Trainer) -> serde_json::Result<String> {
    #[derive(Serialize)]
    struct ConfigFile<'a> {
        #[serde(flatten)]
        config: &'a RunConfig,
        #[serde(skip_serializing_if = "is_cleanrl_width")]
        hidden: usize,
    }
    fn is_cleanrl_width(h: &usize) -> bool {
        *h == HIDDEN
    }
    let hidden = trainer.actor().as_mlp().map_or(HIDDEN, Mlp::hidden);
    serde_json::to_string_pretty(&ConfigFile { config, hidden })
}

/// A run to start: its cell and its options.
#[derive(Debug, Clone, PartialEq, Args, Serialize, Deserialize)]
pub struct RunSpec {
    /// Environment preset (a row of the paper's Table 1).
    #[arg(long, value_enum, default_value_t)]
    pub preset: PresetName,
    /// Number of swimmers (1..=64).
    #[arg(long, default_value_t = 4)]
    pub swimmers: usize,
    /// Learning algorithm.
    #[arg(long, value_enum, default_value_t)]
    pub algo: Algo,
    /// Everything else.
    #[command(flatten)]
    pub options: RunOptions,
}

/// Why a run's configuration is not usable; each names the option at fault.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// An option is out of range or does not apply.
    #[error("{option} {why}")]
    Invalid {
        /// The option, as spelt on the command line.
        option: &'static str,
        /// What is wrong with it.
        why: String,
    },
    /// An environment option.
    #[error(transparent)]
    Env(#[from] OptionError),
    /// The trainer rejects the configuration (hyperparameter ranges, a fixed target
    /// over a swimmer).
    #[error("bad training configuration: {0}")]
    Train(#[from] TrainError),
}

impl RunConfig {
    /// Builds and validates the configuration of `spec`. Every range is checked here (the
    /// trainer and the simulator are asked too), before any file is written.
    pub fn new(spec: &RunSpec) -> Result<RunConfig, ConfigError> {
        let RunSpec {
            preset,
            swimmers,
            algo,
            options,
        } = spec;
        let invalid = |option, why: String| Err(ConfigError::Invalid { option, why });
        if *swimmers == 0 {
            return invalid("--swimmers", "must be at least 1, got 0".into());
        }
        if *swimmers > sim::MAX_SWIMMERS {
            return invalid(
                "--swimmers",
                format!("must be at most {}, got {swimmers}", sim::MAX_SWIMMERS),
            );
        }
        if options.checkpoint_every == 0 {
            return invalid("--checkpoint-every", "must be at least 1".into());
        }
        let mut hyper = options.hyper.clone();
        if hyper.ppo.num_envs.is_none() {
            hyper.ppo.num_envs = Some(preset.preset().num_envs());
        }
        let algo_config = match algo {
            Algo::Rpo => AlgoConfig::Rpo(hyper),
            Algo::Ppo => {
                if hyper.rpo_alpha != RpoConfig::DEFAULT.rpo_alpha {
                    return invalid("--rpo-alpha", "applies to --algo rpo only".into());
                }
                AlgoConfig::Ppo(hyper.ppo)
            }
        };
        let e = &options.env;
        let anysize = match options.net {
            NetKind::Mlp => {
                if e.swimmers_range.is_some() {
                    return invalid("--swimmers-range", "applies to --net anysize only".into());
                }
                if e.dropout != 0.0 {
                    return invalid("--dropout", "applies to --net anysize only".into());
                }
                None
            }
            NetKind::AnySize => {
                if let Some(enc) = e.encoding {
                    if sim::obs::Encoding::from(enc) != sim::obs::Encoding::Ego {
                        return invalid(
                            "--encoding",
                            "must be ego (or unset) with --net anysize: the set network reads the ego frame".into(),
                        );
                    }
                }
                let (lo, hi) = e.swimmers_range.unwrap_or((*swimmers, *swimmers));
                let spec = AnySizeEnv {
                    min_swimmers: lo,
                    max_swimmers: hi,
                    dropout: e.dropout,
                    dropout_return: e.dropout_return,
                };
                if let Err((option, why)) = spec.validate() {
                    return invalid(option, why);
                }
                Some(spec)
            }
        };
        // An any-size run's environments hold its largest swarm (the observation's
        // capacity) and are reset with a drawn size each episode.
        let env_swimmers = anysize.map_or(*swimmers, |a| a.max_swimmers);
        let (mut env, curriculum) = env_config(preset.preset(), env_swimmers, &options.env)?;
        if anysize.is_some() {
            env.encoding = sim::obs::Encoding::Ego;
        }
        let train = TrainConfig {
            algo: algo_config,
            env,
            curriculum,
            shaping: options.env.shaping,
            shaping_metric: options.env.shaping_metric,
            step_cost: options.env.step_cost,
            action_range: options.env.action_range,
            anysize,
            obs_norm: options.env.obs_norm,
        };
        // The trainer's own checks (hyperparameter ranges, a fixed target over a swimmer,
        // the width of the networks).
        Trainer::with_hidden(train.clone(), options.hidden).map_err(|e| match e {
            TrainError::Config {
                field: "hidden",
                why,
            } => ConfigError::Invalid {
                option: "--hidden",
                why,
            },
            other => other.into(),
        })?;
        Ok(RunConfig {
            trainer_version: env!("CARGO_PKG_VERSION").to_string(),
            checkpoint_format: FORMAT_VERSION,
            name: match anysize {
                None => run_name(*preset, *swimmers, *algo, train.algo.ppo().seed),
                Some(a) => format!(
                    "{}-anysize-n{}-{}-{}-s{}",
                    preset.name(),
                    a.min_swimmers,
                    a.max_swimmers,
                    algo.name(),
                    train.algo.ppo().seed
                ),
            },
            preset: *preset,
            swimmers: env_swimmers,
            checkpoint_every: options.checkpoint_every,
            eval_episodes: options.eval_episodes,
            train,
        })
    }

    /// The algorithm.
    pub fn algo(&self) -> Algo {
        self.train.algo.algo()
    }

    /// The run's seed.
    pub fn seed(&self) -> u64 {
        self.train.algo.ppo().seed
    }
}

/// The default run name: `<preset>-n<swimmers>-<algo>-s<seed>`.
pub fn run_name(preset: PresetName, swimmers: usize, algo: Algo, seed: u64) -> String {
    format!("{}-n{swimmers}-{}-s{seed}", preset.name(), algo.name())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::{Command as ClapCommand, FromArgMatches};

    fn spec(args: &[&str]) -> Result<RunSpec, clap::Error> {
        let m = RunSpec::augment_args(ClapCommand::new("t"))
            .try_get_matches_from(std::iter::once("t").chain(args.iter().copied()))?;
        RunSpec::from_arg_matches(&m)
    }

    #[test]
    fn anysize_options_are_checked_and_off_by_default() {
        let err = |a: &[&str]| RunConfig::new(&spec(a).unwrap()).unwrap_err().to_string();
        let any = ["--net", "anysize", "--preset", "env-2"];
        let with = |extra: &[&'static str]| [&any[..], extra].concat();
        assert!(err(&["--swimmers-range", "4..25"]).contains("applies to --net anysize only"));
        assert!(err(&["--dropout", "0.1"]).contains("--dropout applies to --net anysize only"));
        assert!(err(&with(&["--swimmers-range", "9..4"])).contains("--swimmers-range"));
        assert!(err(&with(&["--swimmers-range", "4..65"])).contains("at most at 64"));
        assert!(err(&with(&["--encoding", "full"])).contains("--encoding must be ego"));
        assert!(
            err(&with(&["--dropout", "0.1", "--dropout-return", "0"])).contains("--dropout-return")
        );
        assert!(err(&with(&["--dropout", "1.5"])).contains("--dropout must be a probability"));
        assert!(spec(&with(&["--swimmers-range", "four"])).is_err());
        let ok = RunConfig::new(&spec(&with(&["--swimmers-range", "4..25"])).unwrap()).unwrap();
        assert_eq!(ok.swimmers, 25);
        assert_eq!(ok.train.env.encoding, sim::obs::Encoding::Ego);
        assert_eq!(ok.train.obs_len(), 25 * crate::env::anysize::SLOT);
        assert_eq!(ok.name, "env-2-anysize-n4-25-ppo-s1");
        // Off by default: an MLP run has no any-size part.
        let plain = RunConfig::new(&spec(&[]).unwrap()).unwrap();
        assert!(plain.train.anysize.is_none());
        assert_eq!(plain.name, "env-0-n4-ppo-s1");
    }

    /// `--hidden` is cleanRL's 64 unless given; `config.json` names another width and
    /// reads back as the configuration, and a default run's file is the configuration's
    /// own JSON, as before the option.
    #[test]
    fn the_width_is_an_option_and_config_json_names_it() {
        assert_eq!(spec(&[]).unwrap().options.hidden, 64);
        assert!(spec(&["--hidden", "48"]).is_err());
        let wide = spec(&["--hidden", "96"]).unwrap();
        assert_eq!(wide.options.hidden, 96);
        let config = RunConfig::new(&wide).unwrap();
        let trainer = |h| Trainer::with_hidden(config.train.clone(), h).unwrap();
        let text = config_json(&config, &trainer(96)).unwrap();
        assert!(text.contains("\n  \"hidden\": 96\n}"), "{text}");
        assert_eq!(serde_json::from_str::<RunConfig>(&text).unwrap(), config);
        assert_eq!(
            config_json(&config, &trainer(64)).unwrap(),
            serde_json::to_string_pretty(&config).unwrap()
        );
        let err = RunConfig::new(&spec(&["--net", "anysize", "--hidden", "32"]).unwrap())
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("--hidden applies to the MLP only"), "{err}");
    }
}
