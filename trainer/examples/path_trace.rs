//! What an `ego-path` or `ego-path-lift` policy sees and does where it fails (README
//! "Obstacles and vessels", the RL maze policies' stall). The frame reported is the one
//! the policy reads (`ego-path`'s for a run of another encoding):
//!
//!     cargo run --release -p trainer --example path_trace -- RUN_DIR --failures
//!     cargo run --release -p trainer --example path_trace -- RUN_DIR EPISODE [FROM_STEP]
//!
//! `--failures` replays every evaluation episode of the run's own evaluation seed
//! (`eval.json`'s; each must end as recorded there) and sorts each that ends with a
//! swimmer left out by its last [`TAIL`] steps:
//! - `origin`: the frame's origin swimmer changes from step to step;
//! - `waypoint`: one origin swimmer, but the waypoint changes;
//! - `pinned`: one origin, one waypoint, and the origin swimmer does not move;
//! - `other`: none of these.
//!
//! It prints one line per episode (its kind, where the origin swimmer ends and the wall's
//! end within [`NEAR`] um of it, the swimmers left and how many distinct points they
//! occupy) and a count per kind and place. Free swimmers at one point are coincident: pushed into a corner by the contact
//! rule, they stay at one point from then on (README "Contact rule"). With `--lift` an
//! `ego-path` policy is replayed reading its observation and action in the
//! `ego-path-lift` frame instead (the same network), and the all-in count says what the
//! lifted waypoint alone changes.
//!
//! With an EPISODE, it prints one CSV line per step from FROM_STEP (default 0): the field
//! angle chosen, the free swimmers left, the swimmer the frame starts from and where it
//! is, the waypoint, the frame's bearing and the path length left.

use std::collections::BTreeMap;

use anyhow::{bail, Context, Result};
use controller::Controller;
use sim::obs::{path_frame_of, Encoding};
use sim::obstacles::Obstacle;
use sim::SwarmEnv;
use trainer::algo::policy::owned_policy;
use trainer::commands::eval;
use trainer::rundir::checkpoint::Checkpoint;

/// Steps at an episode's end that `--failures` looks at.
const TAIL: usize = 60;

/// How close to a wall's end (um) the origin swimmer must end to be reported as there.
const NEAR: f32 = 20.0;

/// One step of an episode, as the trace prints it.
struct Row {
    theta_m: f32,
    free: usize,
    origin: Option<usize>,
    at: (f32, f32),
    waypoint: (f32, f32),
    bearing: f32,
    edge: f32,
}

/// Every step's row of an episode, and the free swimmers' positions at its end.
type Replay = (Vec<Row>, Vec<(f32, f32)>);

/// Runs evaluation episode `episode` of `ck` with `policy`, whose observation is
/// `encoding` (the frame the rows report); returns every step's row and the free
/// swimmers' positions at the end.
fn replay(
    ck: &Checkpoint,
    policy: &dyn Controller,
    episode: u32,
    encoding: Encoding,
) -> Result<Replay> {
    let (env_cfg, half_width) = eval::eval_env(&ck.config)?;
    let mut env = SwarmEnv::new(env_cfg).context("cannot build the environment")?;
    if let Some(w) = half_width {
        env.set_target_half_width(w)?;
    }
    env.reset(Some(eval::episode_seed(ck.config.seed(), episode)))?;
    let mut rows = Vec::new();
    loop {
        let view = env.camera_view();
        let frame = path_frame_of(encoding, &view, env.navigator());
        let origin = view
            .x
            .iter()
            .zip(view.y)
            .zip(view.absorbed)
            .position(|((&x, &y), &a)| !a && (x, y) == frame.origin);
        let action = policy.act_view_nav(&view, env.config().map.as_ref(), env.navigator());
        rows.push(Row {
            theta_m: action.theta_m,
            free: view.absorbed.iter().filter(|&&a| !a).count(),
            origin,
            at: frame.origin,
            waypoint: frame.waypoint,
            bearing: frame.bearing,
            edge: frame.edge,
        });
        let r = env.step(action.theta_m)?;
        if r.terminated || r.truncated {
            let s = env.state();
            let free = (s.x().iter().zip(s.y()).zip(s.absorbed()))
                .filter(|&(_, &a)| !a)
                .map(|((&x, &y), _)| (x, y))
                .collect();
            return Ok((rows, free));
        }
    }
}

/// The kind of an episode's end (module docs).
fn kind(tail: &[Row]) -> &'static str {
    let distinct = |f: &dyn Fn(&Row) -> (u32, u32)| {
        let mut v: Vec<(u32, u32)> = tail.iter().map(f).collect();
        v.sort_unstable();
        v.dedup();
        v.len()
    };
    let origins = distinct(&|r| (r.origin.map_or(u32::MAX, |i| i as u32), 0));
    let waypoints = distinct(&|r| (r.waypoint.0.to_bits(), r.waypoint.1.to_bits()));
    let (lo, hi) = tail.iter().fold(
        (
            (f32::INFINITY, f32::INFINITY),
            (f32::NEG_INFINITY, f32::NEG_INFINITY),
        ),
        |(lo, hi), r| {
            (
                (lo.0.min(r.at.0), lo.1.min(r.at.1)),
                (hi.0.max(r.at.0), hi.1.max(r.at.1)),
            )
        },
    );
    if origins > 1 {
        "origin"
    } else if waypoints > 1 {
        "waypoint"
    } else if (hi.0 - lo.0) + (hi.1 - lo.1) < 0.01 {
        "pinned"
    } else {
        "other"
    }
}

/// `--failures` (module docs) for `policy`, whose observation is `encoding`; `lift`:
/// an ego-path policy read in the lifted frame (`--lift`).
fn failures(
    ck: &Checkpoint,
    policy: &dyn Controller,
    run: &str,
    encoding: Encoding,
    lift: bool,
) -> Result<()> {
    let path = std::path::Path::new(run).join("eval.json");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {} (run `trainer eval` first)", path.display()))?;
    let json: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display()))?;
    let n = json["swimmers"]
        .as_u64()
        .with_context(|| format!("{}: no swimmers count", path.display()))?;
    let absorbed = json["policy"]["absorbed"]
        .as_array()
        .with_context(|| format!("{}: no policy.absorbed list", path.display()))?;
    // Wall ends: where the origin swimmer ends is reported as the nearest one.
    let ends: Vec<(f32, f32)> = eval::eval_env(&ck.config)?
        .0
        .map
        .iter()
        .flat_map(|m| m.obstacles.as_slice().to_vec())
        .filter_map(|o| match o {
            Obstacle::Segment(s) => Some([(s.x0, s.y0), (s.x1, s.y1)]),
            Obstacle::Circle(_) => None,
        })
        .flatten()
        .collect();
    let near = |(x, y): (f32, f32)| {
        ends.iter()
            .map(|&(ex, ey)| ((ex - x).hypot(ey - y), (ex, ey)))
            .filter(|&(d, _)| d < NEAR)
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map_or("-".to_string(), |(_, (ex, ey))| format!("({ex}, {ey})"))
    };
    let mut counts: BTreeMap<(&str, String), usize> = BTreeMap::new();
    let (mut all_in, mut steps) = (0usize, 0usize);
    println!("episode,kind,origin_x,origin_y,wall_end,free,points");
    for (k, recorded) in absorbed.iter().enumerate() {
        let (rows, free) = replay(ck, policy, k as u32, encoding)?;
        steps += rows.len();
        // The run's own frame must give the episode `trainer eval` recorded.
        let got = n - free.len() as u64;
        if !lift && recorded.as_u64() != Some(got) {
            bail!("episode {k}: {got} absorbed, eval.json says {recorded}");
        }
        if free.is_empty() {
            all_in += 1;
            continue;
        }
        let tail = &rows[rows.len().saturating_sub(TAIL)..];
        let what = kind(tail);
        let at = tail.last().map_or((f32::NAN, f32::NAN), |r| r.at);
        let mut points: Vec<(u32, u32)> = free
            .iter()
            .map(|p| (p.0.to_bits(), p.1.to_bits()))
            .collect();
        points.sort_unstable();
        points.dedup();
        let end = near(at);
        println!(
            "{k},{what},{:.1},{:.1},\"{end}\",{},{}",
            at.0,
            at.1,
            free.len(),
            points.len()
        );
        *counts.entry((what, end)).or_default() += 1;
    }
    println!("\nkind,wall_end,episodes");
    for ((what, end), c) in counts {
        println!("{what},\"{end}\",{c}");
    }
    let episodes = absorbed.len().max(1);
    println!(
        "\n{} frame: {all_in} of {} episodes all-in, {:.1} steps on average",
        if lift { "ego-path-lift" } else { "the run's" },
        absorbed.len(),
        steps as f64 / episodes as f64
    );
    Ok(())
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(run), Some(what)) = (args.first(), args.get(1)) else {
        bail!(
            "usage: path_trace RUN_DIR --failures [--lift] | path_trace RUN_DIR EPISODE [FROM_STEP]"
        );
    };
    let ck = Checkpoint::load(std::path::Path::new(run))?;
    let mut owned = owned_policy(&ck.trainer)?;
    if what == "--failures" {
        let lift = match args.get(2).map(String::as_str) {
            None => false,
            Some("--lift") if owned.encoding == Encoding::EgoPath => true,
            Some("--lift") => bail!(
                "--lift reads an ego-path policy in the ego-path-lift frame; this run is {}",
                owned.encoding.name()
            ),
            Some(other) => bail!("unknown option {other:?} (--lift is the only one)"),
        };
        if lift {
            owned.encoding = Encoding::EgoPathLift;
        }
        let policy = owned.as_ref().map_err(eval::not_a_controller_policy)?;
        return failures(&ck, &policy, run, owned.encoding, lift);
    }
    let policy = owned.as_ref().map_err(eval::not_a_controller_policy)?;
    let episode: u32 = what.parse().context("EPISODE: a number, or --failures")?;
    let from: usize = args
        .get(2)
        .map_or(Ok(0), |s| s.parse())
        .context("FROM_STEP")?;
    let (rows, _) = replay(&ck, &policy, episode, owned.encoding)?;
    println!("step,theta_m,free,origin,origin_x,origin_y,waypoint_x,waypoint_y,bearing,edge");
    for (step, r) in rows.iter().enumerate().skip(from) {
        println!(
            "{step},{:.4},{},{},{:.4},{:.4},{:.2},{:.2},{:.4},{:.1}",
            r.theta_m,
            r.free,
            r.origin.map_or(-1, |i| i as i64),
            r.at.0,
            r.at.1,
            r.waypoint.0,
            r.waypoint.1,
            r.bearing,
            r.edge
        );
    }
    Ok(())
}
