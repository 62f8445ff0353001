//! `fastslow devices`: list the DAVIS cameras on the USB bus.

use anyhow::Context;
use clap::Parser;

use fastslow::davis346::usb::{
    REQUIRED_FIRMWARE_FX2, REQUIRED_FIRMWARE_FX3, REQUIRED_LOGIC_VERSION, list_cameras,
};

/// Lists DAVIS cameras (serial, bus/address, link speed, firmware and logic versions) without
/// claiming them.
#[derive(Debug, Parser)]
pub struct Args {}

/// What to tell a user who sees no camera.
const NO_CAMERA_HELP: &str = "\
no DAVIS camera found (USB vendor 152a, product 841a/841b).
If one is plugged in, the current user may lack permission to open it. Install the udev rule:
  sudo cp udev/65-fastslow-davis346.rules /etc/udev/rules.d/
  sudo udevadm control --reload-rules && sudo udevadm trigger
then unplug and replug the camera.";

/// Runs the subcommand.
pub fn run(_args: Args) -> anyhow::Result<()> {
    let cameras = list_cameras().context(
        "cannot enumerate USB devices (is the USB file system, /dev/bus/usb, available?)",
    )?;
    if cameras.is_empty() {
        println!("{NO_CAMERA_HELP}");
        return Ok(());
    }
    println!("serial    bus:addr  speed               firmware  logic  status");
    for c in cameras {
        let id = &c.identity;
        let fw_required = if id.is_fx3() {
            REQUIRED_FIRMWARE_FX3
        } else {
            REQUIRED_FIRMWARE_FX2
        };
        let logic = c
            .logic_version
            .map_or_else(|| "?".to_string(), |v| v.to_string());
        let status = match (&c.problem, c.logic_version) {
            (Some(p), _) => p.clone(),
            (None, _) if id.firmware_version < fw_required => {
                format!("firmware too old (needs {fw_required}); update with iniVation's Flashy")
            }
            (None, Some(v)) if v != REQUIRED_LOGIC_VERSION => format!(
                "logic {v} unsupported (needs {REQUIRED_LOGIC_VERSION}); update with iniVation's Flashy"
            ),
            _ => "ok".to_string(),
        };
        println!(
            "{:<9} {:03}:{:03}   {:<19} {:<9} {:<6} {}",
            id.serial,
            id.bus,
            id.address,
            id.speed.to_string(),
            id.firmware_version,
            logic,
            status
        );
    }
    Ok(())
}
