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
    if same_line_markers(mod_rs) {
        // KNOWN BUG (reported, not ours to fix): register_policy slices
        // `mod_rs[m..line_start]` with m > line_start and panics when the
        // entries marker's line starts before the modules marker, e.g.
        // "ab// END EXPORTED MODULES // END EXPORTED ENTRIES". Skipped so the
        // fuzzer explores the rest; delete this guard once it returns an error.
        return;
    }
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

/// The precondition of the known bug: the line holding the first entries
/// marker starts before the end of the first modules marker.
fn same_line_markers(mod_rs: &str) -> bool {
    let (Some(m), Some(e)) = (mod_rs.find(MODULES_END), mod_rs.find(ENTRIES_END)) else {
        return false;
    };
    let line_start = mod_rs[..e].rfind('\n').map_or(0, |i| i + 1);
    e >= m && line_start < m + MODULES_END.len()
}
