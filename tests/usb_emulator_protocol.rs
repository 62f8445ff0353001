//! The emulated DAVIS346 refuses, with a STALL, what a device would not accept, and logs
//! every request with its outcome.

use fastslow::davis346::config::{
    ConfigWrite, ControlSetup, multi_write_request, read_request, write_request,
};
use fastslow::davis346::emulated::{
    EmulatorConfig, RequestOutcome, SyntheticConfig, SyntheticSource, emulate,
};
use fastslow::davis346::usb::{Transport, UsbError};

fn camera() -> (
    fastslow::davis346::emulated::EmulatedTransport,
    fastslow::davis346::emulated::EmulatorHandle,
) {
    let source = SyntheticSource::new(SyntheticConfig::default());
    emulate(EmulatorConfig::default(), Box::new(source))
}

fn out(t: &mut impl Transport, m: u8, p: u8, v: u32) -> Result<(), UsbError> {
    let (setup, data) = write_request(ConfigWrite::new(m, p, v));
    t.control_out(&setup, &data)
}

#[test]
fn invalid_requests_stall_and_are_logged() {
    let (mut t, handle) = camera();
    assert_eq!(out(&mut t, 7, 0, 1), Err(UsbError::Stall)); // no module 7 on a DAVIS346
    assert_eq!(out(&mut t, 6, 0, 18), Err(UsbError::Stall)); // SYSINFO is read-only
    assert_eq!(out(&mut t, 5, 30, 0), Err(UsbError::Stall)); // no bias at 30
    assert_eq!(out(&mut t, 5, 16, 0x1_0000), Err(UsbError::Stall)); // bias words are 16-bit
    let (setup, _) = write_request(ConfigWrite::new(5, 16, 0x41ED));
    assert_eq!(
        t.control_out(&setup, &[0, 0x41, 0xED]),
        Err(UsbError::Stall)
    ); // 3 bytes
    let mut buf = [0u8; 2];
    assert_eq!(
        t.control_in(&read_request(6, 0), &mut buf),
        Err(UsbError::Stall)
    );
    let bogus = ControlSetup {
        request_type: 0x40,
        request: 0xB3,
        value: 0,
        index: 0,
    };
    assert_eq!(t.control_out(&bogus, &[]), Err(UsbError::Stall));
    // A batch with one bad record is refused whole.
    let mut payload = [0u8; 12];
    let (setup, n) = multi_write_request(
        &[ConfigWrite::new(5, 16, 0x41ED), ConfigWrite::new(6, 0, 1)],
        &mut payload,
    )
    .unwrap();
    assert_eq!(t.control_out(&setup, &payload[..n]), Err(UsbError::Stall));
    let mut four = [0u8; 4];
    assert_eq!(t.control_in(&read_request(5, 16), &mut four), Ok(4));
    assert_eq!(four, [0, 0, 0, 0], "the refused batch changed nothing");
    // Good requests pass and read back.
    assert_eq!(out(&mut t, 5, 16, 0x41ED), Ok(()));
    assert_eq!(t.control_in(&read_request(5, 16), &mut four), Ok(4));
    assert_eq!(u32::from_be_bytes(four), 0x41ED);

    let log = handle.requests();
    let outcomes: Vec<bool> = log
        .iter()
        .map(|r| r.outcome == RequestOutcome::Ok)
        .collect();
    assert_eq!(
        outcomes,
        [
            false, false, false, false, false, false, false, false, true, true, true
        ]
    );
    assert_eq!(log[0].setup, [0x40, 0xBF, 7, 0, 0, 0, 4, 0]);
    assert_eq!(
        log[1].outcome,
        RequestOutcome::Stalled("write to a read-only parameter")
    );
    assert_eq!(log[4].setup[6], 3, "wLength logged as sent");
    assert_eq!(log[10].data, vec![0, 0, 0x41, 0xED]);
}

#[test]
fn an_unplugged_camera_answers_nothing() {
    let (mut t, handle) = camera();
    handle.unplug();
    assert_eq!(out(&mut t, 5, 16, 0x41ED), Err(UsbError::NoDevice));
    assert_eq!(t.clear_halt(0x82), Err(UsbError::NoDevice));
    assert_eq!(handle.requests()[0].outcome, RequestOutcome::NoDevice);
}
