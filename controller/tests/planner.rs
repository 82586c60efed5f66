//! The map planner and the `ego-path` frame it shares with policies.

use core::f32::consts::{FRAC_PI_2, PI};

use controller::sim::nav::{CLEARANCE, LOOK_AHEAD};
use controller::sim::obs::{field_angle_nav, path_frame, Encoding};
use controller::sim::{EnvConfig, Preset, SwarmEnv};
use controller::{Controller, OwnedPolicy, Planner, Status};

const MAPS: [Preset; 4] = [
    Preset::Env4Bend,
    Preset::Env4Fork,
    Preset::Env4Posts,
    Preset::Env4Maze,
];

fn gap(a: f32, b: f32) -> f32 {
    let d = (a - b).rem_euclid(2.0 * PI);
    d.min(2.0 * PI - d)
}

#[test]
fn in_the_ego_path_frame_the_planner_turns_by_rho_pi_over_2() {
    // The planner heads swimmer k straight at its waypoint: theta_m = bearing +
    // rho_k pi/2. The ego-path frame is that bearing from that swimmer, so the
    // planner's action read in it is rho_k pi/2, with rho_k from the model.
    for preset in MAPS {
        let cfg = EnvConfig::preset(preset, 16);
        let planner = Planner::new(cfg.map.as_ref().unwrap(), &cfg.params);
        let mut env = SwarmEnv::new(cfg).unwrap();
        env.reset(Some(11)).unwrap();
        let mut behind_walls = 0;
        for _ in 0..400 {
            let view = env.camera_view();
            let nav = env.navigator().unwrap();
            let action = planner.act_view_nav(&view, cfg.map.as_ref(), Some(nav));
            assert_eq!(action.status, Status::Ok);
            let aim = nav.aim(&view, CLEARANCE, LOOK_AHEAD).unwrap();
            let k = aim.swimmer;
            let f = path_frame(&view, Some(nav));
            assert_eq!(f.origin, (view.x[k], view.y[k]));
            let rho =
                controller::sim::rho_i(view.x, view.y, k, cfg.params.hyd_coeff, cfg.params.rho_cap);
            let want = field_angle_nav(Encoding::EgoPath, &view, Some(nav), rho * FRAC_PI_2);
            assert!(
                gap(action.theta_m, want) < 1e-5,
                "{preset:?}: {} vs {want}",
                action.theta_m
            );
            // The planner with the environment's grid is the planner with its own.
            let own = planner.act_view(&view);
            assert_eq!(own.theta_m.to_bits(), action.theta_m.to_bits());
            behind_walls += usize::from(aim.steps_left > 0);
            if env.step_state(action.theta_m).unwrap().terminated {
                break;
            }
        }
        assert!(
            behind_walls > 10,
            "{preset:?}: the target was always in sight"
        );
    }
}

#[test]
fn an_ego_path_policy_acts_in_the_path_frame() {
    acts_in_the_path_frame(Encoding::EgoPath);
}

#[test]
fn an_ego_path_lift_policy_acts_in_the_lifted_path_frame() {
    acts_in_the_path_frame(Encoding::EgoPathLift);
}

#[test]
fn an_ego_path_sorted_policy_acts_in_the_path_frame() {
    acts_in_the_path_frame(Encoding::EgoPathSorted);
}

fn acts_in_the_path_frame(encoding: Encoding) {
    // A network of zero weights answers its output bias b3 whatever it sees: the
    // field angle is then b3 turned by the frame's bearing, along the vessel in a
    // map and at the target in open space.
    let n = 9;
    let mut cfg = EnvConfig::preset(Preset::Env4Maze, n);
    cfg.encoding = encoding;
    let (obs, hidden) = (cfg.obs_len(), 8);
    let policy = OwnedPolicy {
        encoding,
        swimmers: n,
        hidden,
        w1: vec![0.0; obs * hidden],
        b1: vec![0.0; hidden],
        w2: vec![0.0; hidden * hidden],
        b2: vec![0.0; hidden],
        w3: vec![0.0; hidden],
        b3: 0.4,
        obs_mean: vec![0.0; obs],
        obs_var: vec![1.0; obs],
    };
    let p = policy.as_ref().unwrap();
    let map = cfg.map.unwrap();
    let mut env = SwarmEnv::new(cfg).unwrap();
    env.reset(Some(5)).unwrap();
    for _ in 0..200 {
        let view = env.camera_view();
        let nav = env.navigator();
        let a = p.act_view_nav(&view, Some(&map), nav);
        let slow = p.act_view_in(&view, Some(&map));
        assert_eq!(a.theta_m.to_bits(), slow.theta_m.to_bits());
        let want = field_angle_nav(encoding, &view, nav, 0.4);
        assert!(gap(a.theta_m, want) < 1e-6);
        // Without the map: the ego-rays frame, straight at the target.
        let open = p.act_view(&view);
        let straight = field_angle_nav(Encoding::EgoRays, &view, None, 0.4);
        assert!(gap(open.theta_m, straight) < 1e-6);
        env.step_state(a.theta_m).unwrap();
    }
}
