//! `fastslow devices`, what a user runs first on a real board, against the emulated DAVIS346 at
//! the usbfs boundary (umockdev; see `tests/usbfs/mod.rs`): the command, started as its own
//! process under the same testbed, lists the camera with its identity and versions.

mod usbfs;

use std::process::Command;

use fastslow::davis346::emulated::{EmulatorConfig, SyntheticConfig, SyntheticSource};

fn devices() -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_fastslow"))
        .arg("devices")
        .output()
        .expect("run fastslow devices");
    assert!(
        out.status.success(),
        "fastslow devices failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn devices_lists_the_usbfs_camera() {
    usbfs::run("devices_lists_the_usbfs_camera", || {
        let source = SyntheticSource::new(SyntheticConfig::default());
        let _cam = usbfs::plug(EmulatorConfig::default(), Box::new(source));
        let out = devices();
        let row = out
            .lines()
            .find(|l| l.starts_with("EMU00001"))
            .unwrap_or_else(|| panic!("no camera row in:\n{out}"));
        let cols: Vec<&str> = row.split_whitespace().collect();
        assert_eq!(cols[1], "001:002", "{row}");
        assert!(row.contains("super (5 Gbit/s)"), "{row}");
        assert!(row.trim_end().ends_with("ok"), "{row}");
        println!("usbfs: fastslow devices printed: {row}");
    });
}

#[test]
fn devices_flags_old_firmware_on_the_usbfs_camera() {
    usbfs::run("devices_flags_old_firmware_on_the_usbfs_camera", || {
        let mut config = EmulatorConfig::default();
        config.identity.firmware_version = 5;
        let source = SyntheticSource::new(SyntheticConfig::default());
        let _cam = usbfs::plug(config, Box::new(source));
        let out = devices();
        assert!(
            out.lines()
                .any(|l| l.starts_with("EMU00001") && l.contains("firmware too old (needs 6)")),
            "{out}"
        );
    });
}
