//! Instruments in the browser, decided without a browser. One module per job:
//!
//! | module | job |
//! | --- | --- |
//! | `settings` | each device's mode and geometry as typed (parsing, validation), its place in the scene, the `localStorage` record and its key |
//! | `modes` | which settings each device of a stream gets and when its tracker's mode must be set (the stream watched ahead of the tracker) |
//! | `readout` | what an instrument's card says: depth, port and calibration, in words and `data-*` attributes |
//! | `colours` | each device's colour ramp, swatch and CSS |
//! | `segments` | the port, shaft and tip marker as line segments |
//!
//! Everything is re-exported here, so callers name `crate::instrument::X`.

pub mod colours;
pub mod modes;
pub mod readout;
pub mod segments;
pub mod settings;

pub use colours::{
    css_gradient_of, css_ramp, css_rgb, device_colour, device_swatch, legend_stripes,
};
pub use modes::{DeviceModes, InfoWatch, NewDevices, SettingsBook};
pub use readout::{
    calibration_view, port_view, shown_depth_m, tip_is_known, CalibrationView, PortView, Readout,
    HEADING_NOTE,
};
pub use segments::{instrument_segments, port_segments, shaft_segments, MarkerSizes, ShaftAt};
pub use settings::{
    DeviceIdentity, DeviceSettings, ModeChoice, SettingsError, DEFAULT_PORT_SPACING_MM,
    DEFAULT_SENSOR_TO_TIP_MM,
};
