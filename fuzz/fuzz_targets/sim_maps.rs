//! Maps (issue 12): arbitrary maps built from the input (bounds, up to 40
//! circles and segments with hostile numbers, start and target regions, an
//! optional Poiseuille flow), or,
//! with feature `json`, the input parsed as a JSON map file; then the map's
//! validation, an environment on it and a sequence of steps.
//!
//! Checks: no panic; more than `MAX_OBSTACLES` obstacles is
//! `TooManyObstacles`; `SwarmEnv::new` accepts exactly the maps whose config
//! validates; a reset puts every swimmer and the target centre clear of the
//! obstacles, the target in its region; no step ends a swimmer inside a post,
//! outside the bounds, or moves it across a wall.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sim::maps::{Flow, Map, MapError, TargetRegion, CLEARANCE};
use sim::obstacles::{Circle, Obstacle, Obstacles, Segment, MAX_OBSTACLES};
use sim::{EnvConfig, Preset, SwarmEnv};
use swarmnav_fuzz::{assert_state_sane, Input};

/// A coordinate: mostly in a small box (so maps are often valid), sometimes
/// anything `Input::f32` gives (NaN, infinities, extremes).
fn coord(input: &mut Input<'_>) -> f32 {
    if input.u8() < 16 {
        input.f32()
    } else {
        input.u8() as f32 - 128.0 + input.u8() as f32 / 256.0
    }
}

fn build(input: &mut Input<'_>) -> Result<Map, MapError> {
    let (a, b) = (coord(input), coord(input));
    let (w, h) = (coord(input).abs() + 1.0, coord(input).abs() + 1.0);
    let count = input.upto(40);
    let mut obstacles = Obstacles::EMPTY;
    for k in 0..count {
        let ob = if input.u8() & 1 == 0 {
            Obstacle::Circle(Circle {
                x: coord(input),
                y: coord(input),
                r: coord(input) / 8.0,
            })
        } else {
            Obstacle::Segment(Segment {
                x0: coord(input),
                y0: coord(input),
                x1: coord(input),
                y1: coord(input),
            })
        };
        match obstacles.push(ob) {
            Ok(()) => assert!(k < MAX_OBSTACLES),
            Err(e) => {
                assert!(k >= MAX_OBSTACLES);
                assert_eq!(e, MapError::TooManyObstacles { got: k + 1 });
                return Err(e);
            }
        }
    }
    let (sx, sy) = (coord(input), coord(input));
    let (tx, ty) = (coord(input), coord(input));
    Ok(Map {
        bounds: [a, b, a + w, b + h],
        obstacles,
        start: [
            sx,
            sy,
            sx + input.u8() as f32 / 16.0,
            sy + input.u8() as f32 / 16.0,
        ],
        targets: TargetRegion {
            area: [tx, ty, tx + input.u8() as f32, ty + input.u8() as f32],
            r: [input.u8() as f32 / 8.0, input.u8() as f32 / 4.0],
        },
        flow: (input.u8() & 1 == 1).then(|| Flow {
            axis: [coord(input), coord(input), coord(input), coord(input)],
            half_width: coord(input).abs(),
            u_max: coord(input).abs() / 16.0,
        }),
    })
}

#[cfg(feature = "json")]
fn parse(data: &[u8]) -> Option<Map> {
    serde_json::from_slice::<Map>(data).ok()
}

#[cfg(not(feature = "json"))]
fn parse(_: &[u8]) -> Option<Map> {
    None
}

fuzz_target!(|data: &[u8]| {
    let mut input = Input::new(data);
    let map = match parse(data) {
        Some(m) => m,
        None => match build(&mut input) {
            Ok(m) => m,
            Err(_) => return,
        },
    };
    let valid = map.validate();
    let mut config = EnvConfig::preset(Preset::Env4Bend, 1 + input.upto(15));
    config.map = Some(map);
    let mut env = match SwarmEnv::new(config) {
        Ok(env) => {
            assert!(valid.is_ok() && config.validate().is_ok());
            env
        }
        Err(_) => {
            assert!(config.validate().is_err());
            return;
        }
    };
    if env.reset(Some(input.u64())).is_err() {
        return;
    }
    let obs = map.obstacles.as_slice();
    let s = env.state();
    assert_state_sane(s);
    for (&x, &y) in s.x().iter().zip(s.y()) {
        assert!(
            map.blocked_by(x, y, CLEARANCE).is_none(),
            "swimmer ({x}, {y}) starts in an obstacle"
        );
    }
    let t = s.target;
    let [a0, b0, a1, b1] = map.targets.area;
    assert!(t.x >= a0 && t.x <= a1 && t.y >= b0 && t.y <= b1);
    assert!(map.blocked_by(t.x, t.y, CLEARANCE).is_none());
    let mut buf = [0.0f32; sim::MAX_OBS];
    for _ in 0..input.upto(300) {
        let before = env.state().clone();
        let theta = input.f32();
        let Ok(r) = env.step_state(theta) else {
            assert_eq!(env.state(), &before, "a failed step changed the state");
            break;
        };
        env.observe(&mut buf).unwrap();
        let s = env.state();
        assert_state_sane(s);
        let [x0, y0, x1, y1] = map.bounds;
        for i in 0..s.len() {
            let (ax, ay, bx, by) = (before.x()[i], before.y()[i], s.x()[i], s.y()[i]);
            assert!(
                bx > x0 && bx < x1 && by > y0 && by < y1,
                "swimmer {i} left the bounds"
            );
            for (k, o) in obs.iter().enumerate() {
                assert!(
                    !o.blocks(ax, ay, bx, by),
                    "swimmer {i} crossed obstacle {k}: ({ax}, {ay}) -> ({bx}, {by})"
                );
            }
        }
        if r.terminated || r.truncated {
            break;
        }
    }
});
