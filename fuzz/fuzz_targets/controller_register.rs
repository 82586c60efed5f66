//! `controller::export::register_policy`, the parser of `policies/mod.rs` that
//! `trainer export` runs on an existing file, and `check_name`.
//!
//! Input: a name line, a doc line, then the rest is the `mod.rs` text.
//! Checks: no panic; a success keeps the original text's markers, holds the
//! new `pub mod NAME;` once before the modules marker and the `exported!(NAME)`
//! entry before the entries marker; registering the same name again fails.
#![no_main]

use controller::export::{check_name, register_policy};
use libfuzzer_sys::fuzz_target;

const MODULES_END: &str = "// END EXPORTED MODULES";
const ENTRIES_END: &str = "// END EXPORTED ENTRIES";

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let mut parts = text.splitn(3, '\n');
    let (name, doc, mod_rs) = (
        parts.next().unwrap_or(""),
        parts.next().unwrap_or(""),
        parts.next().unwrap_or(""),
    );
    let name_ok = check_name(name).is_ok();
    // Both markers on one line used to panic (a slice with start > end); it is
    // an input like any other now: an error or a correct registration.
    match register_policy(mod_rs, name, doc) {
        Ok(out) => {
            assert!(name_ok, "registered a bad name {name:?}");
            // A doc that itself holds a marker or a declaration defeats the
            // text search by design; only the no-panic property applies then.
            if ["END EXPORTED", "pub mod", "exported!("]
                .iter()
                .any(|m| doc.contains(m))
            {
                return;
            }
            let decl = format!("pub mod {name};");
            let entry = format!("exported!({name}),");
            assert!(!mod_rs.contains(&decl));
            assert_eq!(out.matches(&decl).count(), 1, "declaration count");
            let d = out.find(&decl).unwrap();
            let m = out.find(MODULES_END).expect("modules marker kept");
            let e = out.find(ENTRIES_END).expect("entries marker kept");
            assert!(d < m, "declaration after the marker");
            let en = out.find(&entry).expect("entry written");
            assert!(en < e, "entry after the marker");
            assert!(
                register_policy(&out, name, doc).is_err(),
                "registered twice"
            );
        }
        Err(e) => {
            let _ = e.to_string();
        }
    }
});
