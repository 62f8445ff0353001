//! The committed C header `include/fastslow.h` is what cbindgen makes of `src/capi/` now.
//! `FASTSLOW_BLESS=1 cargo test -p fastslow-capi --test header` rewrites it.

use std::path::Path;

fn generate() -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let config = cbindgen::Config::from_file(root.join("capi/cbindgen.toml")).unwrap();
    // cbindgen follows the module's `mod` declarations into its files.
    let mut out = Vec::new();
    cbindgen::Builder::new()
        .with_config(config)
        .with_src(root.join("src/capi/mod.rs"))
        .generate()
        .unwrap()
        .write(&mut out);
    String::from_utf8(out).unwrap()
}

#[test]
fn the_committed_header_is_current() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../include/fastslow.h");
    let fresh = generate();
    if std::env::var_os("FASTSLOW_BLESS").is_some() {
        std::fs::write(&path, &fresh).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == fresh,
        "include/fastslow.h is stale: regenerate it with \
         `FASTSLOW_BLESS=1 cargo test -p fastslow-capi --test header`"
    );
}

#[test]
fn the_header_declares_every_exported_function() {
    let header = generate();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../src/capi");
    let mut count = 0;
    for entry in std::fs::read_dir(root).unwrap() {
        let text = std::fs::read_to_string(entry.unwrap().path()).unwrap();
        for name in text
            .split("extern \"C\" fn ")
            .skip(1)
            .filter_map(|rest| rest.split('(').next())
        {
            assert!(
                header.contains(&format!("{name}(")),
                "{name} is not in the header"
            );
            count += 1;
        }
    }
    assert!(count >= 30, "only {count} exported functions found");
}
