//! Obstacles, maps and the `env-4-*` presets (issue 12): the contact rule by
//! hand and as a property, map validation, reachability, and the presets' draws.

use proptest::prelude::*;
use sim::maps::{Flow, Map, MapError, Reach, CLEARANCE};
use sim::obs::{encode_in, Encoding, RAYS, RAY_RANGE};
use sim::obstacles::{
    slide, slide_among, Broad, Circle, Obstacle, Obstacles, Segment, CONTACT_MARGIN, MAX_OBSTACLES,
};
use sim::{EnvConfig, Params, Preset, SimError, State, SwarmEnv, Target};

fn seg(x0: f32, y0: f32, x1: f32, y1: f32) -> Obstacle {
    Obstacle::Segment(Segment { x0, y0, x1, y1 })
}

fn post(x: f32, y: f32, r: f32) -> Obstacle {
    Obstacle::Circle(Circle { x, y, r })
}

/// True when the move `a -> b` enters or crosses an obstacle, or leaves `bounds`.
fn violates(
    obs: &[Obstacle],
    bounds: &[f32; 4],
    ax: f32,
    ay: f32,
    bx: f32,
    by: f32,
) -> Option<usize> {
    let [x0, y0, x1, y1] = *bounds;
    if !(bx > x0 && bx < x1 && by > y0 && by < y1) {
        return Some(obs.len());
    }
    obs.iter()
        .position(|o| o.blocks(ax, ay, bx, by) || o.distance(bx, by) < 0.0)
}

#[test]
fn head_on_grazing_corner_touching_and_post() {
    let wall = [seg(5.0, -10.0, 5.0, 10.0)];
    // Head-on: stops at the margin, the same y.
    let (x, y) = slide(&wall, None, 4.5, 0.0, 5.5, 0.0);
    assert!(
        (5.0 - 2.0 * CONTACT_MARGIN..5.0).contains(&x) && y == 0.0,
        "{x} {y}"
    );
    // Already touching, pushing in: stays; sliding: moves along the wall only.
    assert!((slide(&wall, None, x, y, x + 1.0, 0.0).0 - x).abs() < 1e-6);
    let (sx, sy) = slide(&wall, None, x, y, x + 0.6, 0.8);
    assert!(
        (sx - x).abs() < 1e-5 && (sy - 0.8).abs() < 1e-5,
        "{sx} {sy}"
    );
    // Grazing at a shallow angle: the tangential part is kept.
    let (gx, gy) = slide(&wall, None, 4.9, 0.0, 5.9, 0.1);
    assert!(gx < 5.0 && (gy - 0.1).abs() < 1e-5, "{gx} {gy}");
    // Into the inner corner of two walls: stopped there.
    let corner = [seg(-10.0, 2.0, 2.0, 2.0), seg(2.0, 2.0, 2.0, -10.0)];
    let (cx, cy) = slide(&corner, None, 1.5, 1.5, 2.5, 2.5);
    assert!(cx < 2.0 && cy < 2.0 && cx > 1.99 && cy > 1.99, "{cx} {cy}");
    // Round the outer end of a wall: free once past it.
    let (ex, ey) = slide(&wall, None, 4.5, 10.5, 5.5, 10.5);
    assert_eq!((ex, ey), (5.5, 10.5));
    // A post: deflected round it, never inside.
    let p = [post(3.0, 0.2, 1.0)];
    let (px, py) = slide(&p, None, 1.5, 0.0, 2.5, 0.0);
    assert!(p[0].distance(px, py) >= 0.0 && py < 0.0, "{px} {py}");
    // Nothing in the way: the end point, bit for bit.
    assert_eq!(slide(&p, None, -5.0, 0.0, -4.3, 0.1), (-4.3, 0.1));
}

#[test]
fn a_map_never_reached_gives_the_open_space_bits() {
    let map = Map {
        bounds: [-1.0e4, -1.0e4, 1.0e4, 1.0e4],
        obstacles: Obstacles::from_slice(&[
            post(5000.0, 5000.0, 10.0),
            seg(-9000.0, 0.0, -8000.0, 0.0),
        ])
        .unwrap(),
        start: [0.0; 4],
        targets: sim::maps::TargetRegion {
            area: [50.0, 50.0, 60.0, 60.0],
            r: [5.0, 6.0],
        },
        flow: None,
    };
    let mut env = SwarmEnv::new(EnvConfig::preset(Preset::Env2, 16)).unwrap();
    env.reset(Some(3)).unwrap();
    let (mut a, mut b) = (env.state().clone(), env.state().clone());
    let p = Params::default();
    for k in 0..300 {
        let theta = (k % 17) as f32 * 0.4 - 3.0;
        assert_eq!(a.step(&p, theta), b.step_in(&p, &map, theta));
        assert_eq!(a, b);
    }
}

fn arb_obstacle() -> impl Strategy<Value = Obstacle> {
    prop_oneof![
        (-40.0f32..40.0, -40.0f32..40.0, 0.5f32..10.0).prop_map(|(x, y, r)| post(x, y, r)),
        (
            -40.0f32..40.0,
            -40.0f32..40.0,
            -40.0f32..40.0,
            -40.0f32..40.0
        )
            .prop_map(|(a, b, c, d)| seg(a, b, c, d)),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// No swimmer ever ends inside an obstacle or outside the bounds, and no
    /// move crosses a wall, over random maps and moves of up to 3 um.
    #[test]
    fn no_move_enters_or_crosses(
        obs in proptest::collection::vec(arb_obstacle(), 1..12),
        start in (-45.0f32..45.0, -45.0f32..45.0),
        moves in proptest::collection::vec((-3.2f32..3.2, 0.0f32..3.0), 1..120),
    ) {
        let bounds = [-50.0, -50.0, 50.0, 50.0];
        let (mut x, mut y) = start;
        // A start clear of everything.
        prop_assume!(obs.iter().all(|o| o.distance(x, y) > 2.0 * CONTACT_MARGIN));
        for (angle, len) in moves {
            let (s, c) = libm::sincosf(angle);
            let (nx, ny) = slide(&obs, Some(&bounds), x, y, x + len * c, y + len * s);
            prop_assert!(
                violates(&obs, &bounds, x, y, nx, ny).is_none(),
                "({}, {}) -> ({}, {}) meets obstacle {:?}", x, y, nx, ny, violates(&obs, &bounds, x, y, nx, ny)
            );
            // A contact never lengthens the move.
            prop_assert!(libm::hypotf(nx - x, ny - y) <= len + 1e-4);
            (x, y) = (nx, ny);
        }
    }

    /// The whole environment: on every map, under random actions, no swimmer
    /// is ever inside an obstacle and no step crosses a wall.
    #[test]
    fn env_4_steps_never_cross(
        which in 0usize..4,
        seed in 0u64..1000,
        actions in proptest::collection::vec(-3.2f32..3.2, 1..400),
    ) {
        let preset = [Preset::Env4Bend, Preset::Env4Fork, Preset::Env4Posts, Preset::Env4Maze][which];
        let cfg = EnvConfig::preset(preset, 9);
        let map = cfg.map.unwrap();
        let mut env = SwarmEnv::new(cfg).unwrap();
        env.reset(Some(seed)).unwrap();
        for theta in actions {
            let before = env.state().clone();
            let r = env.step_state(theta).unwrap();
            let s = env.state();
            for i in 0..s.len() {
                let v = violates(map.obstacles.as_slice(), &map.bounds, before.x()[i], before.y()[i], s.x()[i], s.y()[i]);
                prop_assert!(v.is_none(), "swimmer {} step {}: obstacle {:?}", i, s.steps, v);
            }
            if r.terminated || r.truncated {
                break;
            }
        }
    }
}

#[test]
fn bad_maps_are_clear_errors() {
    let ok = Map::BEND;
    assert_eq!(ok.validate(), Ok(()));
    let with = |f: &dyn Fn(&mut Map)| {
        let mut m = ok;
        f(&mut m);
        m.validate()
    };
    assert_eq!(
        with(&|m| m.obstacles = Obstacles::from_slice(&[post(f32::NAN, 0.0, 1.0)]).unwrap()),
        Err(MapError::NonFinite {
            part: "obstacle",
            index: 0
        })
    );
    assert_eq!(
        with(&|m| m.start[1] = f32::INFINITY),
        Err(MapError::NonFinite {
            part: "start",
            index: 0
        })
    );
    assert!(matches!(
        with(&|m| m.bounds = [10.0, 0.0, 0.0, 10.0]),
        Err(MapError::BadBounds { .. })
    ));
    assert_eq!(
        with(&|m| m.obstacles.push(post(50.0, 50.0, 0.0)).unwrap()),
        Err(MapError::BadObstacle {
            index: 2,
            why: "a circle's radius must be positive"
        })
    );
    assert!(matches!(
        with(&|m| m.obstacles.push(seg(1.0, 1.0, 1.0, 1.0)).unwrap()),
        Err(MapError::BadObstacle { index: 2, .. })
    ));
    assert_eq!(
        Obstacles::from_slice(&[post(0.0, 0.0, 1.0); MAX_OBSTACLES + 1]),
        Err(MapError::TooManyObstacles {
            got: MAX_OBSTACLES + 1
        })
    );
    let mut full = Obstacles::from_slice(&[post(0.0, 0.0, 1.0); MAX_OBSTACLES]).unwrap();
    assert_eq!(
        full.push(post(0.0, 0.0, 1.0)),
        Err(MapError::TooManyObstacles {
            got: MAX_OBSTACLES + 1
        })
    );
    assert!(matches!(
        with(&|m| m.start = [-100.0, 0.0, -90.0, 0.0]),
        Err(MapError::BadRegion {
            part: "start",
            why: "must lie inside the bounds"
        })
    ));
    assert!(matches!(
        with(&|m| m.targets.area = [100.0, 150.0, 90.0, 160.0]),
        Err(MapError::BadRegion {
            part: "targets",
            ..
        })
    ));
    assert_eq!(
        with(&|m| m.targets.r = [5.0, 2.0]),
        Err(MapError::BadTargetRadius { lo: 5.0, hi: 2.0 })
    );
    assert_eq!(
        with(&|m| m.obstacles.push(post(-10.0, 0.0, 3.0)).unwrap()),
        Err(MapError::StartBlocked { obstacle: 2 })
    );
    // A wall across the vertical leg seals the target off.
    assert_eq!(
        with(&|m| m.obstacles.push(seg(80.0, 90.0, 130.0, 90.0)).unwrap()),
        Err(MapError::Unreachable)
    );
    // Through SwarmEnv, a map error is a SimError::Map.
    let mut cfg = EnvConfig::preset(Preset::Env4Bend, 16);
    cfg.map = Some(Map {
        targets: sim::maps::TargetRegion {
            r: [0.0, 1.0],
            ..ok.targets
        },
        ..ok
    });
    assert_eq!(
        SwarmEnv::new(cfg).unwrap_err(),
        SimError::Map(MapError::BadTargetRadius { lo: 0.0, hi: 1.0 })
    );
}

#[test]
fn a_start_grid_that_does_not_fit_is_an_error() {
    // 64 swimmers: 8 columns of 6 um, 42 um wide, centred at x = -10 in a channel
    // that starts at x = -30: the grid pokes through the bounds.
    let cfg = EnvConfig::preset(Preset::Env4Bend, 64);
    assert!(matches!(
        SwarmEnv::new(cfg),
        Err(SimError::Map(MapError::StartOverlapsObstacle { .. }))
    ));
    // A post inside the grid.
    let mut cfg = EnvConfig::preset(Preset::Env4Bend, 16);
    let mut m = Map::BEND;
    m.obstacles.push(post(-7.0, 3.0, 1.0)).unwrap();
    cfg.map = Some(m);
    assert!(matches!(
        SwarmEnv::new(cfg),
        Err(SimError::Map(MapError::StartOverlapsObstacle {
            obstacle: 2,
            ..
        }))
    ));
}

#[test]
fn reachability_follows_the_vessel() {
    for (name, m) in Map::BUILT_IN {
        let reach = Reach::new(&m).unwrap();
        let (cx, cy) = m.start_centre();
        assert!(reach.contains(cx, cy), "{name}");
        assert!(reach.any_in(&m.targets.area), "{name}");
    }
    // The pockets outside the vessels are not reachable.
    let bend = Reach::new(&Map::BEND).unwrap();
    assert!(!bend.contains(0.0, 100.0));
    let fork = Reach::new(&Map::FORK).unwrap();
    assert!(!fork.contains(0.0, 60.0) && !fork.contains(150.0, 0.0));
    assert!(fork.contains(150.0, -55.0)); // the other branch
    let maze = Reach::new(&Map::MAZE).unwrap();
    assert!(maze.contains(100.0, 125.0) && !maze.contains(100.0, 250.0));
}

#[test]
fn preset_draws_are_free_and_reachable() {
    for preset in [
        Preset::Env4Bend,
        Preset::Env4Fork,
        Preset::Env4Posts,
        Preset::Env4Maze,
    ] {
        for n in [4usize, 9, 16, 25] {
            let cfg = EnvConfig::preset(preset, n);
            let map = cfg.map.unwrap();
            let reach = Reach::new(&map).unwrap();
            let mut env = SwarmEnv::new(cfg).unwrap();
            env.reset(Some(n as u64)).unwrap();
            for _ in 0..100 {
                env.reset(None).unwrap();
                let s = env.state();
                for (&x, &y) in s.x().iter().zip(s.y()) {
                    assert!(
                        map.blocked_by(x, y, CLEARANCE).is_none(),
                        "{} swimmer ({x}, {y})",
                        preset.name()
                    );
                    assert!(reach.contains(x, y) || map.blocked_by(x, y, 3.0).is_some());
                }
                let t = s.target;
                let [a0, b0, a1, b1] = map.targets.area;
                assert!(t.x >= a0 && t.x <= a1 && t.y >= b0 && t.y <= b1);
                assert!(t.r >= map.targets.r[0] && t.r <= map.targets.r[1]);
                assert!(map.blocked_by(t.x, t.y, CLEARANCE).is_none() && reach.contains(t.x, t.y));
                assert!(!s.x().iter().zip(s.y()).any(|(&x, &y)| t.contains(x, y)));
            }
        }
    }
}

#[test]
fn an_impossible_target_region_is_a_typed_error_at_reset() {
    // Targets so large near the start that every draw holds a swimmer.
    let mut m = Map::BEND;
    m.targets = sim::maps::TargetRegion {
        area: [-12.0, -2.0, -8.0, 2.0],
        r: [20.0, 20.0],
    };
    let mut cfg = EnvConfig::preset(Preset::Env4Bend, 9);
    cfg.map = Some(m);
    let mut env = SwarmEnv::new(cfg).unwrap();
    assert_eq!(
        env.reset(Some(0)),
        Err(SimError::Map(MapError::TargetUnplaceable(
            sim::maps::MAX_TARGET_DRAWS
        )))
    );
}

#[test]
fn presets_and_limits() {
    for p in [
        Preset::Env4Bend,
        Preset::Env4Fork,
        Preset::Env4Posts,
        Preset::Env4Maze,
    ] {
        let cfg = EnvConfig::preset(p, 16);
        let map = cfg.map.unwrap();
        assert_eq!(cfg.encoding, Encoding::EgoRays);
        assert_eq!(cfg.obs_len(), 3 * 16 + 1 + RAYS);
        assert!(cfg.params.max_steps > 500);
        assert!(cfg.params.max_distance > map.diagonal());
        assert_eq!(p.curriculum(), None);
    }
    for p in Preset::ALL {
        assert_eq!(p.map().is_some(), p.name().starts_with("env-4"));
        if p.map().is_none() {
            assert_eq!(EnvConfig::preset(p, 16).params, Params::default());
        }
    }
}

#[test]
fn ego_rays_see_the_walls() {
    // In the bend's horizontal leg, target straight ahead along +x: ray 0 looks
    // down the channel, rays 2 and 6 at the roof and the floor.
    let t = Target {
        x: 60.0,
        y: 10.0,
        r: 5.0,
    };
    let s = State::new(&[0.0], &[10.0], &[0.0], t).unwrap();
    let mut out = [0.0f32; 4 + RAYS];
    encode_in(Encoding::EgoRays, &s.view(), Some(&Map::BEND), &mut out).unwrap();
    let rays = &out[4..];
    assert_eq!(rays[0], RAY_RANGE);
    assert!(
        (rays[2] - 15.0).abs() < 0.01 && (rays[6] - 35.0).abs() < 0.01,
        "{rays:?}"
    );
    // The ego part is `ego`'s, bit for bit.
    let mut ego = [0.0f32; 4];
    sim::obs::encode(Encoding::Ego, &s.view(), &mut ego).unwrap();
    assert_eq!(out[..4], ego);
    // Without a map, open space.
    sim::obs::encode(Encoding::EgoRays, &s.view(), &mut out).unwrap();
    assert_eq!(out[4..], [RAY_RANGE; RAYS]);
}

#[cfg(feature = "serde")]
#[test]
fn the_json_map_format() {
    let json = r#"{"bounds": [-30, -25, 130, 170],
        "obstacles": [{"circle": [50, 0, 8]}, {"segment": [-30, 25, 80, 25]}],
        "start": [-10, 0],
        "targets": {"box": [90, 140, 120, 160], "r": [5, 12]}}"#;
    let m: Map = serde_json::from_str(json).unwrap();
    assert_eq!(m.obstacles.as_slice()[0], post(50.0, 0.0, 8.0));
    assert_eq!(m.obstacles.as_slice()[1], seg(-30.0, 25.0, 80.0, 25.0));
    assert_eq!(m.start, [-10.0, 0.0, -10.0, 0.0]);
    assert_eq!(m.validate(), Ok(()));
    let back = serde_json::to_value(m).unwrap();
    assert_eq!(
        back["obstacles"][0],
        serde_json::json!({"circle": [50.0, 0.0, 8.0]})
    );
    assert_eq!(
        back["obstacles"][1],
        serde_json::json!({"segment": [-30.0, 25.0, 80.0, 25.0]})
    );
    assert_eq!(back["start"], serde_json::json!([-10.0, 0.0]));
    assert_eq!(serde_json::from_value::<Map>(back).unwrap(), m);
    for (_, m) in Map::BUILT_IN {
        let s = serde_json::to_string(&m).unwrap();
        assert_eq!(serde_json::from_str::<Map>(&s).unwrap(), m);
    }
    // Too many obstacles: the error names the count.
    let many = format!(
        r#"{{"bounds": [0, 0, 10, 10], "start": [5, 5], "targets": {{"box": [1, 1, 2, 2], "r": [1, 1]}}, "obstacles": [{}]}}"#,
        vec![r#"{"circle": [1, 1, 1]}"#; 40].join(",")
    );
    let err = serde_json::from_str::<Map>(&many).unwrap_err().to_string();
    assert!(err.contains("at most 32 obstacles, got 40"), "{err}");
    assert!(serde_json::from_str::<Map>(r#"{"bounds": [0, 0, 1, 1], "start": [0, 0, 1], "targets": {"box": [0, 0, 1, 1], "r": [1, 1]}}"#).is_err());
    assert!(serde_json::from_str::<Map>(r#"{"bounds": [0, 0, 1, 1], "start": [0, 0], "targets": {"box": [0, 0, 1, 1], "r": [1, 1]}, "walls": []}"#).is_err());
}

/// The per-step broad phase (`Map::broad`, then each swimmer's candidates)
/// changes no bit of the contact rule for moves of `v dt`, on every built-in
/// map along real episodes (swimmers in contact with walls and posts).
#[test]
fn the_broad_phase_changes_nothing() {
    for preset in [
        Preset::Env4Bend,
        Preset::Env4Fork,
        Preset::Env4Posts,
        Preset::Env4Maze,
    ] {
        let cfg = EnvConfig::preset(preset, 16);
        let map = cfg.map.unwrap();
        let broad = map.broad(1.0);
        let mut env = SwarmEnv::new(cfg).unwrap();
        env.reset(Some(5)).unwrap();
        let (mut pruned, mut contacts) = (0usize, 0usize);
        for k in 0..600u32 {
            let s = env.state().clone();
            for j in 0..16 {
                let (sn, cs) = libm::sincosf(j as f32 * 0.39 + k as f32 * 0.01);
                let (x, y) = (s.x()[j as usize], s.y()[j as usize]);
                let near = broad.candidates(x, y);
                pruned += map.obstacles.len() - near.count_ones() as usize;
                let full = map.slide(x, y, x + cs, y + sn);
                contacts += usize::from(full != (x + cs, y + sn));
                assert_eq!(
                    full,
                    map.carry(&broad, 0.1, x, y, x + cs, y + sn),
                    "{} step {k}",
                    preset.name()
                );
            }
            let theta = (k % 628) as f32 * 0.01 - core::f32::consts::PI;
            if env
                .step_state(theta)
                .map(|r| r.terminated || r.truncated)
                .unwrap()
            {
                env.reset(None).unwrap();
            }
        }
        // The test means something: moves met walls, and most obstacles were
        // left out of most swimmers' tests.
        assert!(contacts > 0, "{}: no contact", preset.name());
        assert!(
            pruned > 600 * 16 * map.obstacles.len() / 2,
            "{}: {pruned} pruned",
            preset.name()
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// Over random obstacles and moves of any direction up to the reach, the
    /// candidates give [`slide`]'s bits; a swimmer touching an obstacle
    /// always has it among its candidates.
    #[test]
    fn candidates_give_the_bits_of_every_obstacle(
        obs in proptest::collection::vec(arb_obstacle(), 1..MAX_OBSTACLES),
        reach in 0.1f32..4.0,
        moves in proptest::collection::vec((-45.0f32..45.0, -45.0f32..45.0, -3.2f32..3.2, 0.0f32..1.0), 1..200),
    ) {
        let bounds = [-50.0, -50.0, 50.0, 50.0];
        let broad = Broad::new(&obs, reach);
        for (x, y, angle, frac) in moves {
            let (s, c) = libm::sincosf(angle);
            let (ex, ey) = (x + frac * reach * c, y + frac * reach * s);
            let near = broad.candidates(x, y);
            for (k, o) in obs.iter().enumerate() {
                if o.distance(x, y) <= 0.5 * reach {
                    prop_assert!(near & (1 << k) != 0, "obstacle {} left out at ({}, {})", k, x, y);
                }
            }
            prop_assert_eq!(
                slide(&obs, Some(&bounds), x, y, ex, ey),
                slide_among(&obs, near, Some(&bounds), x, y, ex, ey)
            );
        }
    }
}

/// More obstacles than a map holds: no broad phase, every one is tested.
#[test]
fn a_long_slice_has_every_obstacle_as_a_candidate() {
    let many: Vec<Obstacle> = (0..40).map(|k| post(20.0 * k as f32, 0.0, 5.0)).collect();
    let broad = Broad::new(&many, 1.0);
    assert_eq!(broad.candidates(0.0, 0.0), sim::obstacles::ALL);
    // The 36th post stops a move into it, as with slide itself.
    let (x, _) = slide_among(
        &many,
        broad.candidates(694.5, 0.0),
        None,
        694.5,
        0.0,
        696.0,
        0.0,
    );
    assert!(x < 695.0);
    let few = Broad::new(&many[..3], 1.0);
    assert_eq!(few.candidates(f32::NAN, 0.0), 0b111);
    assert_eq!(few.candidates(1000.0, 0.0), 0);
}

#[test]
fn poiseuille_flow_carries_swimmers_along_the_vessel() {
    // The bend's horizontal leg: axis along y = 0, walls at y = +-25.
    let mut m = Map::BEND;
    m.flow = Some(Flow {
        axis: [-30.0, 0.0, 80.0, 0.0],
        half_width: 25.0,
        u_max: 2.0,
    });
    assert_eq!(m.validate(), Ok(()));
    let t = Target {
        x: 100.0,
        y: 150.0,
        r: 5.0,
    };
    let p = Params::default();
    // Heading straight up (+y) on the axis: carried 0.2 um along +x per step.
    let mut s = State::new(&[0.0], &[0.0], &[0.0], t).unwrap();
    s.step_in(&p, &m, core::f32::consts::FRAC_PI_2).unwrap();
    assert!((s.x()[0] - 0.2).abs() < 1e-6 && (s.y()[0] - 1.0).abs() < 1e-6);
    // Halfway to the wall: three quarters of u_max.
    let mut s = State::new(&[0.0], &[12.5], &[0.0], t).unwrap();
    s.step_in(&p, &m, core::f32::consts::FRAC_PI_2).unwrap();
    assert!((s.x()[0] - 0.15).abs() < 1e-5);
    // Without a flow, the same swimmer only swims.
    let mut s = State::new(&[0.0], &[0.0], &[0.0], t).unwrap();
    s.step_in(&p, &Map::BEND, core::f32::consts::FRAC_PI_2)
        .unwrap();
    assert!(s.x()[0].abs() < 1e-6);
    // A bad flow is a clear error.
    m.flow = Some(Flow {
        half_width: 0.0,
        ..m.flow.unwrap()
    });
    assert!(matches!(
        m.validate(),
        Err(MapError::BadRegion { part: "flow", .. })
    ));
    m.flow = Some(Flow {
        u_max: f32::NAN,
        half_width: 1.0,
        ..m.flow.unwrap()
    });
    assert_eq!(
        m.validate(),
        Err(MapError::NonFinite {
            part: "flow",
            index: 0
        })
    );
    // Through the environment too, and never across a wall.
    let mut cfg = EnvConfig::preset(Preset::Env4Bend, 9);
    let mut m = Map::BEND;
    m.flow = Some(Flow {
        axis: [-30.0, 0.0, 80.0, 0.0],
        half_width: 25.0,
        u_max: 3.0,
    });
    cfg.map = Some(m);
    let mut env = SwarmEnv::new(cfg).unwrap();
    env.reset(Some(1)).unwrap();
    for k in 0..400 {
        let before = env.state().clone();
        env.step_state((k % 7) as f32 - 3.0).unwrap();
        let s = env.state();
        for i in 0..9 {
            assert!(violates(
                m.obstacles.as_slice(),
                &m.bounds,
                before.x()[i],
                before.y()[i],
                s.x()[i],
                s.y()[i]
            )
            .is_none());
        }
    }
}

#[cfg(feature = "serde")]
#[test]
fn the_json_flow() {
    let json = r#"{"bounds": [-30, -25, 130, 170], "start": [-10, 0],
        "targets": {"box": [90, 140, 120, 160], "r": [5, 12]},
        "flow": {"axis": [-30, 0, 80, 0], "half_width": 25, "u_max": 2}}"#;
    let m: Map = serde_json::from_str(json).unwrap();
    assert_eq!(
        m.flow,
        Some(Flow {
            axis: [-30.0, 0.0, 80.0, 0.0],
            half_width: 25.0,
            u_max: 2.0
        })
    );
    assert_eq!(
        serde_json::from_value::<Map>(serde_json::to_value(m).unwrap()).unwrap(),
        m
    );
}

#[test]
fn ego_path_follows_the_vessel_round_the_bend() {
    use sim::nav::Navigator;
    use sim::obs::{encode_nav, path_frame};
    // In the bend's horizontal leg, the target up the vertical one: out of sight.
    let t = Target {
        x: 105.0,
        y: 150.0,
        r: 5.0,
    };
    let s = State::new(&[0.0], &[10.0], &[0.0], t).unwrap();
    let nav = Navigator::new(&Map::BEND);
    let f = path_frame(&s.view(), Some(&nav));
    let (wx, wy) = f.waypoint;
    assert!(!Map::BEND.line_of_sight(0.0, 10.0, t.x, t.y));
    assert!(Map::BEND.line_of_sight(0.0, 10.0, wx, wy), "{f:?}");
    // Ahead along the leg (+x), not straight at the target (up and right).
    let straight = libm::atan2f(t.y - 10.0, t.x);
    assert!(wx > 20.0 && f.bearing.abs() < straight - 0.2, "{f:?}");
    // The path from the waypoint, in grid steps times the mean cell side, is at
    // least the straight line scaled by mean over largest side (cells of 2.5 x
    // 3.05 um here), less one cell.
    let (w, h) = ((130.0 + 30.0) / 64.0, (170.0 + 25.0) / 64.0);
    let straight = libm::hypotf(t.x - wx, t.y - wy) * (0.5 * (w + h) / h) - h;
    assert!(f.edge + t.r >= straight, "{f:?}");
    let mut out = [0.0f32; 4 + RAYS];
    assert_eq!(
        encode_nav(Encoding::EgoPath, &s.view(), Some(&nav), &mut out),
        Ok(4 + RAYS)
    );
    // The swimmer sees the waypoint along +x, |p - w| away; nothing blocks ray 0
    // before it (up to the rays' range); rays 2 and 6 (the frame's normals) end
    // on the channel's walls.
    let d = libm::hypotf(wx, wy - 10.0);
    assert!((out[0] + d).abs() < 1e-3 && out[1].abs() < 1e-3, "{out:?}");
    assert_eq!((out[2], out[3]), (0.0, f.edge));
    assert!(out[4] >= d.min(RAY_RANGE) - 1e-3, "{out:?}");
    assert!(out[4 + 2] <= 50.0 && out[4 + 6] <= 50.0);
    // encode_in builds the same grid: the same bits.
    let mut slow = [0.0f32; 4 + RAYS];
    encode_in(Encoding::EgoPath, &s.view(), Some(&Map::BEND), &mut slow).unwrap();
    assert_eq!(out.map(f32::to_bits), slow.map(f32::to_bits));
}

#[test]
fn ego_path_is_ego_rays_when_the_target_is_in_sight_or_there_is_no_map() {
    // Target straight down the bend's horizontal leg (the ego_rays_see_the_walls
    // case): the waypoint is the target, the frame is ego-rays', the one
    // difference is -r in place of r.
    let t = Target {
        x: 60.0,
        y: 10.0,
        r: 5.0,
    };
    let s = State::new(&[0.0, -10.0], &[10.0, 14.0], &[0.0, 1.0], t).unwrap();
    let check = |map: Option<&Map>| {
        let mut path = [0.0f32; 7 + RAYS];
        let mut rays = [0.0f32; 7 + RAYS];
        encode_in(Encoding::EgoPath, &s.view(), map, &mut path).unwrap();
        encode_in(Encoding::EgoRays, &s.view(), map, &mut rays).unwrap();
        assert_eq!(path[..6], rays[..6]);
        assert_eq!((path[6], rays[6]), (-5.0, 5.0));
        assert_eq!(path[7..], rays[7..]);
        for a in [-3.0, -0.5, 0.0, 1.25, 3.1] {
            let want = sim::obs::field_angle_in(Encoding::EgoRays, &s.view(), map, a);
            let got = sim::obs::field_angle_in(Encoding::EgoPath, &s.view(), map, a);
            assert_eq!(got.to_bits(), want.to_bits());
        }
    };
    check(Some(&Map::BEND));
    check(None);
}

#[test]
fn an_ego_path_env_observes_and_turns_as_the_slow_path() {
    an_env_observes_and_turns_as_the_slow_path(Encoding::EgoPath);
}

#[test]
fn an_ego_path_lift_env_observes_and_turns_as_the_slow_path() {
    an_env_observes_and_turns_as_the_slow_path(Encoding::EgoPathLift);
}

#[test]
fn an_ego_path_sorted_env_observes_and_turns_as_the_slow_path() {
    an_env_observes_and_turns_as_the_slow_path(Encoding::EgoPathSorted);
}

fn an_env_observes_and_turns_as_the_slow_path(encoding: Encoding) {
    // The environment keeps the map's grid; encode_in and field_angle_in build
    // one per call. Same bits along a maze episode.
    let mut cfg = EnvConfig::preset(Preset::Env4Maze, 9);
    cfg.encoding = encoding;
    let map = cfg.map.unwrap();
    let mut env = SwarmEnv::new(cfg).unwrap();
    assert!(env.navigator().is_some_and(|n| *n.map() == map));
    env.reset(Some(3)).unwrap();
    let mut fast = vec![0.0f32; cfg.obs_len()];
    let mut slow = vec![0.0f32; cfg.obs_len()];
    let mut out_of_sight = 0;
    for k in 0..300 {
        env.observe(&mut fast).unwrap();
        let view = env.camera_view();
        encode_in(encoding, &view, Some(&map), &mut slow).unwrap();
        assert_eq!(fast, slow, "step {k}");
        out_of_sight += usize::from(fast[3 * 9] > 0.0);
        let a = 0.3 * libm::sinf(k as f32 * 0.1);
        let theta = env.field_angle(&view, a);
        let want = sim::obs::field_angle_in(encoding, &view, Some(&map), a);
        assert_eq!(theta.to_bits(), want.to_bits());
        if env.step_state(theta).unwrap().truncated {
            break;
        }
    }
    // The maze hides the target behind its baffles: the frame did follow a path.
    assert!(out_of_sight > 100, "{out_of_sight}");
}

#[test]
fn the_lifted_waypoint_stays_put_as_a_swimmer_touches_a_wall_near_its_end() {
    use sim::nav::{Navigator, CLEARANCE, LIFT, LOOK_AHEAD};
    use sim::obs::{path_frame, path_frame_lifted};
    // The maze's middle wall, (50, 100) to (200, 100): the route runs left under
    // it, round its left end and up. A swimmer just right of the end, touching
    // the wall (1e-3 um under it, where the contact rule leaves it) and 0.5, 1
    // and 1.5 um below it. Plain sight lines from the touching swimmer cross the
    // wall; from the others they pass the end. Lifted 2 um off the wall, every
    // one of them starts its sight lines at y = 98 and sees the same waypoint.
    let t = Target {
        x: 25.0,
        y: 175.0,
        r: 5.0,
    };
    let nav = Navigator::new(&Map::MAZE);
    let aims = [99.999f32, 99.5, 99.0, 98.5].map(|y| {
        let s = State::new(&[50.8], &[y], &[0.0], t).unwrap();
        let plain = nav.aim(&s.view(), CLEARANCE, LOOK_AHEAD).unwrap();
        let lifted = nav
            .aim_lifted(&s.view(), CLEARANCE, LOOK_AHEAD, LIFT)
            .unwrap();
        // The frame reads the lifted aim's waypoint; its origin is the swimmer.
        let f = path_frame_lifted(&s.view(), Some(&nav), LIFT);
        assert_eq!((f.waypoint, f.origin), ((lifted.x, lifted.y), (50.8, y)));
        assert_eq!(
            path_frame(&s.view(), Some(&nav)).waypoint,
            (plain.x, plain.y)
        );
        ((plain.x, plain.y), (lifted.x, lifted.y))
    });
    let (touching, _) = aims[0];
    assert!(
        touching.1 < 100.0,
        "plain, touching: under the wall {touching:?}"
    );
    for (plain, _) in &aims[1..] {
        assert!(
            plain.1 > 100.0,
            "plain, clear of the wall: round its end {plain:?}"
        );
    }
    for (_, lifted) in &aims {
        assert_eq!(*lifted, aims[0].1);
    }
    assert!(aims[0].1 .1 > 100.0);
    // Far from every wall the lift changes nothing, bit for bit.
    let s = State::new(&[100.0], &[75.0], &[0.0], t).unwrap();
    assert_eq!(
        nav.aim(&s.view(), CLEARANCE, LOOK_AHEAD),
        nav.aim_lifted(&s.view(), CLEARANCE, LOOK_AHEAD, LIFT)
    );
    // (Lift 0 is the plain aim by construction: `aim` calls `aim_lifted` with it;
    // that the plain aim kept its bits is what the exported ego-path policies'
    // replays and golden digests check.)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Along random episodes on every built-in map: the lifted aim steers the
    /// same swimmer as the plain one; its sight lines start at a point in sight
    /// of that swimmer, clear of every wall, at most 2 LIFT away (the swimmer
    /// itself when no wall is within LIFT), and that point sees the waypoint
    /// (or the swimmer does: the cell it plans from).
    #[test]
    fn the_lifted_aim_steers_the_same_swimmer_from_a_point_it_sees(
        map in 0usize..4,
        seed in 0u64..1000,
        actions in proptest::collection::vec(-3.2f32..3.2, 1..120),
    ) {
        use sim::nav::{lifted, Navigator, CLEARANCE, LIFT, LOOK_AHEAD};
        let preset = [Preset::Env4Bend, Preset::Env4Fork, Preset::Env4Posts, Preset::Env4Maze][map];
        let cfg = EnvConfig::preset(preset, 9);
        let m = cfg.map.unwrap();
        let nav = Navigator::new(&m);
        let mut env = SwarmEnv::new(cfg).unwrap();
        env.reset(Some(seed)).unwrap();
        for a in actions {
            let view = env.camera_view();
            let plain = nav.aim(&view, CLEARANCE, LOOK_AHEAD);
            let lift = nav.aim_lifted(&view, CLEARANCE, LOOK_AHEAD, LIFT);
            prop_assert_eq!(plain.map(|p| p.swimmer), lift.map(|l| l.swimmer));
            if let Some(l) = lift {
                let (x, y) = (view.x[l.swimmer], view.y[l.swimmer]);
                let (px, py) = lifted(&m, x, y, LIFT);
                prop_assert!(m.blocked_by(px, py, 0.0).is_none(), "({px}, {py}) in a wall");
                prop_assert!(m.line_of_sight(x, y, px, py));
                prop_assert!(libm::hypotf(px - x, py - y) <= 2.0 * LIFT + 1e-4);
                if m.blocked_by(x, y, LIFT).is_none() {
                    prop_assert_eq!((px.to_bits(), py.to_bits()), (x.to_bits(), y.to_bits()));
                }
                // The waypoint is seen from the lifted point, or it is the cell
                // the swimmer plans from (the walk stopped at once), which the
                // swimmer sees.
                let seen = m.line_of_sight(px, py, l.x, l.y) || m.line_of_sight(x, y, l.x, l.y);
                prop_assert!(seen, "waypoint ({}, {}) from ({px}, {py})", l.x, l.y);
            }
            if env.step_state(a).unwrap().terminated {
                break;
            }
        }
    }
}
