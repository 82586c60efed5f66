//! `trainer`: see `trainer --help` and the README.

use std::process::ExitCode;

use anyhow::Result;
use clap::{CommandFactory, FromArgMatches};
use trainer::cli::{Cli, Command};
use trainer::commands::{
    bench, curves, distill, eval, export, paper_gap, render, robustness, simulate, speed, table,
    train,
};

fn run() -> Result<()> {
    let matches = Cli::command().get_matches();
    let cli = Cli::from_arg_matches(&matches)?;
    let sub = |name: &str| {
        matches
            .subcommand_matches(name)
            .cloned()
            .unwrap_or_else(|| Cli::command().get_matches_from(["trainer", name]))
    };
    match cli.command {
        None => {
            // `trainer` alone is `trainer train` with every default.
            let m = Cli::command().get_matches_from(["trainer", "train"]);
            let args = match Cli::from_arg_matches(&m)?.command {
                Some(Command::Train(a)) => *a,
                other => anyhow::bail!("internal: `trainer train` parsed as {other:?}"),
            };
            let m = m.subcommand_matches("train").cloned().unwrap_or_default();
            train_and_report(&args.job(&m)?)
        }
        Some(Command::Train(args)) => train_and_report(&args.job(&sub("train"))?),
        Some(Command::Simulate(a)) => simulate::simulate_file(&a.scenario, a.map.as_deref()),
        Some(Command::Eval(a)) => {
            let (report, path) = eval::eval_run(&a.run, a.episodes, a.seed, a.map.as_deref())?;
            emit(&format!(
                "{}wrote {}\n",
                eval::table(&report),
                path.display()
            ))
        }
        Some(Command::Export(a)) => {
            let s = export::export_run(&a.run, &a.out, a.eval_episodes, a.seed)?;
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
            let md = table::table(&a.options(&sub("table")))?;
            emit(&format!("wrote {}\n", md.display()))
        }
        Some(Command::Robustness(a)) => {
            let out = a.out.clone();
            let md = robustness::robustness(&a.options(&sub("robustness")))?;
            emit(&format!("{md}\nwrote {}/robustness.{{csv,md}}, robustness_all_in.png, robustness_steps.png\n", out.display()))
        }
        Some(Command::Plot(a)) => {
            let text = curves::plot_run(&a.run, &a.out)?;
            emit(&format!("{text}\n"))
        }
        Some(Command::Bench(a)) => emit(&bench::bench(&a.options())?),
        Some(Command::PaperGap(a)) => {
            let md = paper_gap::paper_gap(&a.options()?)?;
            emit(&format!("wrote {}\n", md.display()))
        }
        Some(Command::Anysize(a)) => {
            let md = trainer::commands::anysize::anysize(&a)?;
            emit(&format!(
                "{md}\nwrote {}/anysize.{{csv,md,png}}\n",
                a.out.display()
            ))
        }
        Some(Command::Speed(a)) => {
            let md = speed::speed(&a)?;
            emit(&format!("wrote {}\n", md.display()))
        }
        Some(Command::Distill(a)) => {
            let (dir, r) = distill::distill(&a.spec, &a.distill)?;
            let last = r.rounds.last().map(|x| x.dataset).unwrap_or(0);
            emit(&format!(
                "wrote {} ({} labels, {:.0} s); evaluate with `trainer eval --run {}`, fine-tune with `trainer train --resume {}`\n",
                dir.display(),
                last,
                r.seconds,
                dir.display(),
                dir.display()
            ))
        }
        Some(Command::Render(a)) => {
            let source = match (a.run, a.policy) {
                (Some(run), _) => render::Source::Run(run),
                (None, Some(name)) => render::Source::Policy(name),
                (None, None) => anyhow::bail!("render needs --run DIR or --policy NAME"),
            };
            let text = render::render(
                &source,
                &a.out,
                a.episode,
                a.seed,
                a.format,
                a.map.as_deref(),
            )?;
            emit(&format!("{text}\n"))
        }
    }
}

fn train_and_report(job: &train::TrainJob) -> Result<()> {
    let outcome = train::train(job)?;
    emit(&train::summary(&outcome))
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
