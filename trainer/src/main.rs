//! `trainer`: see `trainer --help` and the README.

use std::process::ExitCode;

use anyhow::{bail, Result};
use clap::{CommandFactory, FromArgMatches};
use trainer::cli::{Cli, Command, TrainArgs};

/// Options that may accompany `train --resume` (everything else comes from the run).
const RESUME_OPTIONS: [&str; 3] = ["resume", "stop_after", "no_progress"];

fn run() -> Result<()> {
    let matches = Cli::command().get_matches();
    let cli = Cli::from_arg_matches(&matches)?;
    match cli.command {
        None => train(&TrainArgs::default()),
        Some(Command::Train(args)) => {
            if args.resume.is_some() {
                if let Some(("train", m)) = matches.subcommand() {
                    let extra: Vec<String> = m
                        .ids()
                        .filter(|id| {
                            m.value_source(id.as_str())
                                == Some(clap::parser::ValueSource::CommandLine)
                        })
                        .map(|id| id.as_str().to_string())
                        .filter(|id| !RESUME_OPTIONS.contains(&id.as_str()))
                        .collect();
                    if !extra.is_empty() {
                        let flags: Vec<String> = extra
                            .iter()
                            .map(|id| format!("--{}", id.replace('_', "-")))
                            .collect();
                        bail!(
                            "--resume continues a run with its stored configuration; it cannot be combined with {}",
                            flags.join(", ")
                        );
                    }
                }
            }
            train(&args)
        }
        Some(Command::Simulate(a)) => trainer::commands::simulate::simulate_file(&a.scenario),
        Some(Command::Eval(a)) => {
            let (report, path) = trainer::commands::eval::eval_run(&a.run, a.episodes, a.seed)?;
            emit(&format!(
                "{}wrote {}\n",
                trainer::commands::eval::table(&report),
                path.display()
            ))
        }
        Some(Command::Export(a)) => {
            let s = trainer::commands::export::export_run(&a.run, &a.out, a.eval_episodes, a.seed)?;
            let mut text = format!(
                "wrote {} (reference rollout: {} steps, {} absorbed, digest {:016x}; eval mean absorbed {:.3}, success {:.3})\n",
                s.file.display(),
                s.reference.0,
                s.reference.1,
                s.reference.2,
                s.eval.policy.mean_absorbed,
                s.eval.policy.success_rate
            );
            if let Some(m) = s.registered_in {
                text.push_str(&format!("registered in {}\n", m.display()));
            }
            emit(&text)
        }
        Some(Command::Table(a)) => {
            let jobs = a
                .jobs
                .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            let opts = trainer::commands::table::TableOptions {
                seeds: a.seeds,
                jobs,
                out: a.out,
                steps: a.steps,
                eval_episodes: a.eval_episodes,
                only: a.only,
                extra: a.extra,
                best_from: a.best_from,
                report_only: a.report_only,
            };
            let md = trainer::commands::table::table(&opts)?;
            emit(&format!("wrote {}\n", md.display()))
        }
        Some(Command::Render(a)) => {
            let text = trainer::commands::render::render(&a.run, &a.out, a.episode, a.seed)?;
            emit(&format!("{text}\n"))
        }
    }
}

fn train(args: &TrainArgs) -> Result<()> {
    let outcome = trainer::commands::train::train(args)?;
    emit(&trainer::commands::train::summary(&outcome))
}

/// Prints to stdout; an error (a closed pipe included) is returned, not a panic.
fn emit(text: &str) -> Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())?;
    out.flush()?;
    Ok(())
}

/// A reader that went away (`trainer simulate ... | head`) is not an error.
fn broken_pipe(e: &anyhow::Error) -> bool {
    e.chain()
        .filter_map(|c| c.downcast_ref::<std::io::Error>())
        .any(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
