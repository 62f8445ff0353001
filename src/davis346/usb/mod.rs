//! The DAVIS346 over USB: a transport seam, the libusb backend, and the driver above them.
//!
//! ```text
//!   Driver (open, version gate, default config, start/stop, bias writes, stream supervision)
//!     │  Transport: control OUT/IN on EP0, clear-halt, bulk-IN stream of recycled buffers
//!     ├── RusbTransport        real camera (libusb asynchronous transfers, one event thread)
//!     └── EmulatedTransport    crate::davis346::emulated (same protocol, no hardware)
//! ```
//!
//! Bulk data reaches the consumer through a wait-free ring of pre-allocated buffers
//! ([`BulkReceiver`]): the consumer never blocks the USB thread, nothing is allocated in steady
//! state, and overruns are counted as drops.

mod discovery;
mod driver;
mod error;
mod ffi;
mod info;
mod rusb_transport;
mod sequences;
mod stream;
mod transport;

pub use discovery::{CameraFilter, CameraListing, MAX_SERIAL_LEN, list_cameras, open_camera};
pub use driver::{
    BiasWritten, DeviceControl, DeviceDrops, Driver, DriverError, DriverOptions, EventStream,
    MAX_U64_READ_ATTEMPTS, StartSleeps, Transfer, VersionComponent, decoder_config,
};
pub use error::UsbError;
pub use info::{
    DeviceInfo, INFO_READS, REQUIRED_FIRMWARE_FX2, REQUIRED_FIRMWARE_FX3, REQUIRED_LOGIC_PATCH,
    REQUIRED_LOGIC_VERSION, cycles,
};
pub use rusb_transport::{
    CANCEL_TIMEOUT, EVENT_PUMP_TIMEOUT, EVENT_THREAD_PLACEMENT, RusbOptions, RusbTransport,
};
pub use sequences::{CHIP_ON, Producers, RUN_ON, SHUTDOWN, default_config, producers_on};
pub use stream::{BulkBuffer, BulkReceiver, BulkSender, BulkStats, RECV_POLL_US, bulk_channel};
pub use transport::{
    BulkConfig, DATA_ENDPOINT, DeviceIdentity, LinkSpeed, PRODUCT_ID_FX2, PRODUCT_ID_FX3,
    SIZING_BYTES_PER_EVENT, SIZING_RATE_HZ, SIZING_STALL, Transport, VENDOR_ID, clear_halt_setup,
};
