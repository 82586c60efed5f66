//! Every exported policy reproduces, through `sim`, the reference rollout that
//! training recorded at export; and the export path writes files that the
//! registry accepts with the exact bits of the weights.

#[path = "support/test_policy.rs"]
mod support;

use controller::sim::obs::Encoding;
use controller::sim::SwarmEnv;
use controller::{
    export, rollout, Algorithm, EvalSummary, PolicyMeta, PolicyRef, ReferenceRollout,
};
use support::test_policy;

#[test]
fn exported_policies_replay_their_reference_rollout() {
    for p in controller::policies::ALL {
        let m = p.meta;
        // The preset's physics and target rule, the policy's own observations, the
        // recorded world (its noise included) and half-width.
        let config = m
            .reference_config()
            .unwrap_or_else(|| panic!("{}: unknown preset {}", m.name, m.preset));
        let mut env = SwarmEnv::new(config).unwrap();
        let mut first = vec![0u32; m.reference.first_actions.len()];
        let r = rollout(&p.policy, &mut env, m.reference.seed, &mut first).unwrap();
        assert_eq!(
            first, m.reference.first_actions,
            "{}: first actions differ",
            m.name
        );
        assert_eq!(
            (r.steps, r.absorbed),
            (m.reference.steps, m.reference.absorbed),
            "{}",
            m.name
        );
        assert_eq!(
            r.digest, m.reference.digest,
            "{}: action digest differs",
            m.name
        );
        assert_eq!(r.first_failure, None, "{}", m.name);
        assert!(
            m.eval.episodes == 0 || (0.0..=1.0).contains(&m.eval.success_rate),
            "{}",
            m.name
        );
    }
    for p in controller::policies::ANYSIZE {
        let m = p.meta;
        let mut env = SwarmEnv::new(m.reference_config().unwrap()).unwrap();
        let mut first = vec![0u32; m.reference.first_actions.len()];
        let r = rollout(p, &mut env, m.reference.seed, &mut first).unwrap();
        assert_eq!(first, m.reference.first_actions, "{}", m.name);
        assert_eq!(
            (r.steps, r.absorbed, r.digest),
            (m.reference.steps, m.reference.absorbed, m.reference.digest),
            "{}",
            m.name
        );
    }
    eprintln!(
        "{} exported policies and {} any-size policies replayed",
        controller::policies::ALL.len(),
        controller::policies::ANYSIZE.len()
    );
}

fn test_meta<'a>(name: &'a str, tp: &controller::OwnedPolicy, first: &'a [u32]) -> PolicyMeta<'a> {
    PolicyMeta {
        name,
        preset: "env-2-om",
        swimmers: tp.swimmers,
        encoding: tp.encoding,
        hidden: tp.hidden,
        algorithm: Algorithm::Rpo,
        seed: 3,
        total_steps: 0,
        train_return: 1.25,
        eval: EvalSummary {
            episodes: 100,
            first_seed: 1_000_000,
            mean_absorbed: 0.5,
            success_rate: 0.01,
        },
        reference: ReferenceRollout {
            seed: 9,
            target_half_width: Some(37.5),
            world: controller::sim::World::LAB,
            steps: 77,
            absorbed: 1,
            digest: 0xdead_beef_0123_4567,
            first_actions: first,
        },
    }
}

/// Every float literal in `src` after `field:`, up to the closing bracket of
/// that field, parsed as Rust would.
fn floats_of(src: &str, field: &str) -> Vec<f32> {
    let start = src.find(&format!("    {field}: ")).unwrap() + field.len() + 6;
    let rest = &src[start..];
    let depth_end = {
        let mut depth = 0i32;
        let mut end = rest.len();
        for (i, c) in rest.char_indices() {
            match c {
                '[' => depth += 1,
                ']' => {
                    depth -= 1;
                    if depth == 0 {
                        end = i;
                        break;
                    }
                }
                _ => {}
            }
        }
        end
    };
    rest[..depth_end]
        .split(|c: char| c == ',' || c == '[' || c == ']' || c.is_whitespace())
        .filter(|t| !t.is_empty())
        .map(|t| {
            t.parse::<f32>()
                .unwrap_or_else(|_| panic!("bad literal {t}"))
        })
        .collect()
}

#[test]
fn exported_source_holds_the_exact_bits() {
    let mut tp = test_policy(Encoding::FullBearing, 4, 64, 5);
    // Values whose shortest form needs care: tiny, huge, negative zero.
    tp.w1[0] = 1.0e-38;
    tp.w1[1] = -0.0;
    tp.w2[5] = 3.402_823_5e38;
    tp.obs_mean[2] = f32::MIN_POSITIVE / 8.0;
    let p = PolicyRef::new(tp.parts()).unwrap();
    let first = [0x4049_0fdbu32, 0x3f80_0000];
    let src = export::write_policy_source(&p, &test_meta("roundtrip_policy", &tp, &first)).unwrap();
    for (field, want) in [
        ("w1", &tp.w1),
        ("b1", &tp.b1),
        ("w2", &tp.w2),
        ("b2", &tp.b2),
        ("w3", &tp.w3),
        ("obs_mean", &tp.obs_mean),
        ("obs_var", &tp.obs_var),
    ] {
        let got = floats_of(&src, field);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&got), bits(want), "field {field}");
    }
    assert!(src.contains(&format!("    b3: {:?},", tp.b3)));
    assert!(src.contains("pub static POLICY: controller::Policy<OBS, 64>"));
    assert!(src.contains("pub const OBS: usize = 16;"));
    assert!(src.contains("encoding: controller::sim::obs::Encoding::FullBearing,"));
    assert!(src.contains("algorithm: controller::Algorithm::Rpo,"));
    assert!(src.contains("target_half_width: Some(37.5),"));
    assert!(src.contains(
        "        world: controller::sim::World {\n            translational_diffusion: controller::sim::world::Level { lo: 0.25, hi: 0.25 },\n"
    ));
    assert!(src.contains(
        "            drift: controller::sim::world::Drift::Random { speed: controller::sim::world::Level { lo: 0.0, hi: 1.0 } },\n"
    ));
    assert!(src.contains("digest: 0xdeadbeef01234567,"));
    assert!(src.contains("0x40490fdb, 0x3f800000,"));
    // w1 is OBS rows of H values.
    assert_eq!(
        src.matches("\n        [").count(),
        16 + 64,
        "one line-group per w1 and w2 row"
    );

    let bad = test_meta("Bad-Name", &tp, &[]);
    assert!(matches!(
        export::write_policy_source(&p, &bad),
        Err(export::ExportError::BadName(_))
    ));
    let mut wrong = test_meta("ok_name", &tp, &[]);
    wrong.swimmers = 5;
    assert_eq!(
        export::write_policy_source(&p, &wrong),
        Err(export::ExportError::MetaMismatch("swimmers"))
    );
}

#[test]
fn the_real_registry_accepts_a_registration() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/policies");
    let mod_rs = std::fs::read_to_string(dir.join("mod.rs")).unwrap();
    let out = export::register_policy(&mod_rs, "new_policy", "A line.\nAnother.").unwrap();
    let allow = export::MODULE_ATTRIBUTES;
    assert!(out.contains(&format!(
        "/// A line.\n/// Another.\n{allow}pub mod new_policy;\n// END EXPORTED MODULES"
    )));
    assert!(out.contains("    exported!(new_policy),\n    // END EXPORTED ENTRIES"));
    assert_eq!(
        out.len(),
        mod_rs.len()
            + "/// A line.\n/// Another.\npub mod new_policy;\n    exported!(new_policy),\n".len()
            + allow.len()
    );
    assert!(matches!(
        export::register_policy(&out, "new_policy", "x"),
        Err(export::ExportError::AlreadyRegistered(_))
    ));
    assert_eq!(
        export::register_policy("no markers", "p", "x"),
        Err(export::ExportError::MissingMarkers)
    );
}

#[test]
fn export_to_dir_writes_both_files() {
    let dir = std::env::temp_dir().join(format!("controller-export-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let real = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/policies/mod.rs");
    std::fs::copy(&real, dir.join("mod.rs")).unwrap();
    let tp = test_policy(Encoding::Mean, 9, 64, 6);
    let p = PolicyRef::new(tp.parts()).unwrap();
    let path = export::export_to_dir(&dir, &p, &test_meta("env2_rpo_n9", &tp, &[])).unwrap();
    assert_eq!(path, dir.join("env2_rpo_n9.rs"));
    let src = std::fs::read_to_string(&path).unwrap();
    assert!(src.starts_with("// Exported policy `env2_rpo_n9`"));
    let m = std::fs::read_to_string(dir.join("mod.rs")).unwrap();
    assert!(m.contains("pub mod env2_rpo_n9;") && m.contains("exported!(env2_rpo_n9),"));
    // No temporary files left behind.
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty());
    // A second export of the same name is refused and leaves mod.rs alone.
    assert!(export::export_to_dir(&dir, &p, &test_meta("env2_rpo_n9", &tp, &[])).is_err());
    assert_eq!(std::fs::read_to_string(dir.join("mod.rs")).unwrap(), m);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Found by fuzzing (`controller_register`): both markers on one line panicked.
#[test]
fn markers_on_one_line_are_an_error_not_a_panic() {
    let text = "ab// END EXPORTED MODULES // END EXPORTED ENTRIES";
    assert!(controller::export::register_policy(text, "p", "").is_err());
}
