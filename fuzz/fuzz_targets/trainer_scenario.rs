//! `trainer simulate`'s scenario reader, `trainer::simulate::Scenario::parse`,
//! on any text, and the replay of every scenario it accepts.
//!
//! Checks: no panic; an accepted scenario holds a valid state, valid
//! parameters and finite actions; its replay either succeeds with one JSON
//! line per step, each parsing back, or fails with an error (a swarm pushed
//! out of f32's range), never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use swarmnav_fuzz::assert_state_sane;
use trainer::commands::simulate::Scenario;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let scenario = match Scenario::parse(text) {
        Ok(s) => s,
        Err(e) => {
            let _ = format!("{e:#}");
            return;
        }
    };
    assert_state_sane(&scenario.state);
    assert!(scenario.params.validate().is_ok());
    assert!(scenario.actions.iter().all(|a| a.is_finite()));
    let actions = scenario.actions.len();
    let mut out = Vec::new();
    match scenario.run(&mut out) {
        Ok(steps) => {
            assert!(steps as usize <= actions);
            let text = std::str::from_utf8(&out).expect("output is UTF-8");
            let lines: Vec<&str> = text.lines().collect();
            assert_eq!(lines.len(), steps as usize);
            for (k, line) in lines.iter().enumerate() {
                let v: serde_json::Value = serde_json::from_str(line).expect("each line is JSON");
                assert_eq!(v["step"].as_u64(), Some(k as u64 + 1));
            }
        }
        Err(e) => {
            let _ = format!("{e:#}");
        }
    }
});
