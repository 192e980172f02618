//! One device's settings as the user types them and as this browser remembers them: the
//! tracking mode and the instrument's geometry (form parsing and validation, the texts the
//! form shows), where its world frame sits in the scene, and the `localStorage` record and
//! its key ([`DeviceIdentity`]). One job: turning what a person entered into checked
//! settings and back.
//!
//! ## One scene, several world frames
//!
//! In instrument mode a device's world frame is its own pivot frame: origin at its port, Z
//! up, heading fixed wherever the tracker started (there is no magnetometer, so heading is
//! unobservable and arbitrary). Two instruments' frames therefore agree on "up" and
//! nothing else. The scene places each frame by translating it to the device's port
//! position as the user entered it ([`DeviceSettings::port_mm`], by default the
//! simulator's layout: ports [`DEFAULT_PORT_SPACING_MM`] apart along X); headings are not
//! aligned, and the page says so.

use glam::{DVec3, Vec3};
use laptrace_core::instrument::{InstrumentSettings, ParseShaftAxisError, ShaftAxis};
use laptrace_core::protocol::{Info, ProfileId};
use laptrace_core::setup::{GeometryError, InstrumentGeometry, ParseModeError};
use laptrace_core::stream::TrackingMode;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Distance between neighbouring devices' default ports along X, millimetres: the
/// simulator's pivot spacing (`laptrace serve --simulate`: device 0 at −50 mm, 1 at +50 mm).
pub const DEFAULT_PORT_SPACING_MM: f64 = 100.0;

/// Default distance from the IMU to the tip, millimetres (the simulator's grasper).
pub const DEFAULT_SENSOR_TO_TIP_MM: f64 = 400.0;

/// How a device is tracked: the session set-up's mode, so that the form, the stored
/// record and the session agree on its words.
pub use laptrace_core::setup::DeviceMode as ModeChoice;

/// One device's settings, as the user entered them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DeviceSettings {
    pub mode: ModeChoice,
    /// The sensor axis along the shaft towards the tip.
    pub shaft_axis: ShaftAxis,
    /// IMU to tip along the shaft, millimetres.
    pub sensor_to_tip_mm: f64,
    /// Where the device's world origin (its port, in instrument mode) sits in the scene,
    /// millimetres.
    pub port_mm: [f64; 3],
}

impl DeviceSettings {
    /// What a device starts with: instrument mode, the simulator's grasper, and ports
    /// [`DEFAULT_PORT_SPACING_MM`] apart along X centred on the origin for devices 0 and 1
    /// (further ids continue the row).
    pub fn default_for(device_id: u8) -> Self {
        Self {
            mode: ModeChoice::Instrument,
            shaft_axis: ShaftAxis::PosX,
            sensor_to_tip_mm: DEFAULT_SENSOR_TO_TIP_MM,
            port_mm: [
                (f64::from(device_id) - 0.5) * DEFAULT_PORT_SPACING_MM,
                0.0,
                0.0,
            ],
        }
    }

    /// Reads the form's fields: mode (`free`/`instrument`), shaft axis (x, -x, y, -y, z,
    /// -z), sensor-to-tip length in mm, and the port as `x, y, z` in mm (`x` or `x, y`
    /// leave the rest 0); then checks the numbers as a session's set-up is checked.
    pub fn parse(
        mode: &str,
        axis: &str,
        length_mm: &str,
        port: &str,
    ) -> Result<Self, SettingsError> {
        let sensor_to_tip_mm = parse_mm(length_mm)
            .ok_or_else(|| SettingsError::Length(length_mm.trim().to_owned()))?;
        Self {
            mode: mode.parse()?,
            shaft_axis: axis.parse()?,
            sensor_to_tip_mm,
            port_mm: parse_port(port)?,
        }
        .checked()
    }

    /// These settings if their numbers pass [`InstrumentGeometry::validate`].
    pub fn checked(self) -> Result<Self, SettingsError> {
        self.geometry().validate()?;
        Ok(self)
    }

    /// The instrument as a session's set-up records it, metres.
    pub fn geometry(&self) -> InstrumentGeometry {
        InstrumentGeometry {
            shaft_axis: Some(self.shaft_axis),
            sensor_to_tip_m: Some(self.sensor_to_tip_m()),
            port_m: Some(self.port_mm.map(|mm| mm * 1e-3)),
        }
    }

    /// The port as the form shows it: `-50, 0, 0`.
    pub fn port_text(&self) -> String {
        let [x, y, z] = self.port_mm.map(format_mm);
        format!("{x}, {y}, {z}")
    }

    /// The length as the form shows it: `400`.
    pub fn length_text(&self) -> String {
        format_mm(self.sensor_to_tip_mm)
    }

    /// The port in scene metres: where this device's world origin is drawn.
    pub fn port_m(&self) -> Vec3 {
        (DVec3::from_array(self.port_mm) * 1e-3).as_vec3()
    }

    /// Sensor-to-tip length, metres.
    pub fn sensor_to_tip_m(&self) -> f64 {
        self.sensor_to_tip_mm * 1e-3
    }

    /// A point of the device's world frame (metres) in the scene (metres).
    pub fn to_scene(&self, world_m: DVec3) -> DVec3 {
        DVec3::from_array(self.port_mm) * 1e-3 + world_m
    }

    /// The record kept in `localStorage`.
    pub fn to_json(&self) -> String {
        serde_json::to_string(&Stored::from(*self)).unwrap_or_default()
    }

    /// A record from `localStorage`, checked as strictly as the form (a record written by
    /// another version or edited by hand is ignored rather than trusted).
    pub fn from_json(json: &str) -> Option<Self> {
        let stored: Stored = serde_json::from_str(json).ok()?;
        if stored.version != STORED_VERSION {
            return None;
        }
        Self {
            mode: stored.mode,
            shaft_axis: stored.shaft_axis.parse().ok()?,
            sensor_to_tip_mm: stored.sensor_to_tip_mm,
            port_mm: stored.port_mm,
        }
        .checked()
        .ok()
    }
    /// The tracker's mode for these settings, with the noise preset of `profile`.
    pub fn tracking_mode(&self, profile: ProfileId) -> TrackingMode {
        match self.mode {
            ModeChoice::Free => TrackingMode::Free,
            ModeChoice::Instrument => TrackingMode::Instrument(InstrumentSettings::new(
                self.shaft_axis,
                self.sensor_to_tip_m(),
                profile,
            )),
        }
    }
}

/// Version of the stored record; a change that old records would misread bumps it (and
/// the key's `v` with it).
const STORED_VERSION: u32 = 1;

#[derive(Serialize, Deserialize)]
struct Stored {
    version: u32,
    mode: ModeChoice,
    shaft_axis: String,
    sensor_to_tip_mm: f64,
    port_mm: [f64; 3],
}

impl From<DeviceSettings> for Stored {
    fn from(s: DeviceSettings) -> Self {
        Self {
            version: STORED_VERSION,
            mode: s.mode,
            shaft_axis: s.shaft_axis.name().to_owned(),
            sensor_to_tip_mm: s.sensor_to_tip_mm,
            port_mm: s.port_mm,
        }
    }
}

/// A form field that does not make a setting; the message says what to type.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum SettingsError {
    #[error(transparent)]
    Mode(#[from] ParseModeError),
    #[error(transparent)]
    Axis(#[from] ParseShaftAxisError),
    #[error("sensor to tip {0:?} is not a length: type millimetres, e.g. 400")]
    Length(String),
    #[error("port {0:?} is not a position: type x, y, z in millimetres, e.g. -50, 0, 0")]
    Port(String),
    /// A number out of its range, as a session's set-up checks it.
    #[error(transparent)]
    Range(#[from] GeometryError),
}

fn parse_mm(text: &str) -> Option<f64> {
    let text = text.trim();
    let text = text.strip_suffix("mm").unwrap_or(text).trim();
    text.parse::<f64>().ok().filter(|x| x.is_finite())
}

fn parse_port(text: &str) -> Result<[f64; 3], SettingsError> {
    let bad = || SettingsError::Port(text.trim().to_owned());
    let parts: Vec<&str> = text
        .split([',', ';'])
        .flat_map(|part| part.split_whitespace())
        .filter(|part| !part.is_empty())
        .collect();
    if parts.is_empty() || parts.len() > 3 {
        return Err(bad());
    }
    let mut port = [0.0; 3];
    for (slot, part) in port.iter_mut().zip(&parts) {
        *slot = parse_mm(part).ok_or_else(bad)?;
    }
    Ok(port)
}

/// Millimetres without a trailing `.0`, to 0.1 mm.
fn format_mm(mm: f64) -> String {
    let rounded = (mm * 10.0).round() / 10.0;
    if rounded == 0.0 {
        "0".to_owned()
    } else if rounded.fract() == 0.0 {
        format!("{rounded:.0}")
    } else {
        format!("{rounded:.1}")
    }
}

/// Who a device is, from its Info message: what its settings are remembered under.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DeviceIdentity {
    pub device_id: u8,
    pub profile: ProfileId,
}

impl DeviceIdentity {
    pub fn from_info(info: &Info) -> Self {
        Self {
            device_id: info.device_id,
            profile: info.profile,
        }
    }

    /// The `localStorage` key of this device's settings, e.g.
    /// `laptrace.device.v1.seed-analog.0`. The protocol's Info names a device by its id on
    /// the board and its sensor profile (no serial number), so that is the identity; the
    /// firmware version is left out so that an update keeps the settings.
    pub fn storage_key(&self) -> String {
        let profile = match self.profile {
            ProfileId::SeedAnalog => "seed-analog",
            ProfileId::Mpu6050 => "mpu6050",
            ProfileId::Unknown => "unknown",
        };
        format!(
            "laptrace.device.v{STORED_VERSION}.{profile}.{}",
            self.device_id
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_follow_the_simulators_two_ports() {
        let left = DeviceSettings::default_for(0);
        let right = DeviceSettings::default_for(1);
        assert_eq!(left.mode, ModeChoice::Instrument);
        assert_eq!(left.shaft_axis, ShaftAxis::PosX);
        assert_eq!(left.port_mm, [-50.0, 0.0, 0.0]);
        assert_eq!(right.port_mm, [50.0, 0.0, 0.0]);
        assert_eq!(DeviceSettings::default_for(2).port_mm[0], 150.0);
        assert_eq!(left.port_text(), "-50, 0, 0");
        assert_eq!(left.length_text(), "400");
        assert!((right.port_m() - Vec3::new(0.05, 0.0, 0.0)).length() < 1e-7);
    }

    #[test]
    fn the_form_parses_every_axis_and_loose_port_text() {
        for axis in ShaftAxis::ALL {
            let s = DeviceSettings::parse("instrument", axis.name(), "380", "10, -20, 5").unwrap();
            assert_eq!(s.shaft_axis, axis);
            assert_eq!(s.sensor_to_tip_mm, 380.0);
            assert_eq!(s.port_mm, [10.0, -20.0, 5.0]);
        }
        let s = DeviceSettings::parse("free", " -Y ", "412.5 mm", "-50").unwrap();
        assert_eq!(s.mode, ModeChoice::Free);
        assert_eq!(s.shaft_axis, ShaftAxis::NegY);
        assert_eq!(s.port_mm, [-50.0, 0.0, 0.0]);
        assert_eq!(s.length_text(), "412.5");
        let s = DeviceSettings::parse("instrument", "z", "400", "1.25 2").unwrap();
        assert_eq!(s.port_mm, [1.25, 2.0, 0.0]);
        assert_eq!(s.port_text(), "1.3, 2, 0");
    }

    #[test]
    fn bad_fields_say_what_to_type() {
        let err = |mode, axis, len, port| DeviceSettings::parse(mode, axis, len, port).unwrap_err();
        assert!(matches!(
            err("trocar", "x", "400", "0"),
            SettingsError::Mode(_)
        ));
        let axis = err("instrument", "w", "400", "0");
        assert!(axis.to_string().contains("x, -x, y, -y, z, -z"), "{axis}");
        assert_eq!(
            err("instrument", "x", "long", "0"),
            SettingsError::Length("long".into())
        );
        assert_eq!(
            err("instrument", "x", "NaN", "0"),
            SettingsError::Length("NaN".into())
        );
        let range = err("instrument", "x", "40", "0");
        assert!(
            matches!(
                range,
                SettingsError::Range(GeometryError::SensorToTip { .. })
            ),
            "{range}"
        );
        assert!(range.to_string().contains("(40 mm)"), "{range}");
        assert!(range.to_string().contains("100-700 mm"), "{range}");
        for edge in ["100", "700"] {
            assert!(
                DeviceSettings::parse("instrument", "x", edge, "0").is_ok(),
                "{edge}"
            );
        }
        assert!(matches!(
            err("instrument", "x", "400", ""),
            SettingsError::Port(_)
        ));
        assert!(matches!(
            err("instrument", "x", "400", "1,2,3,4"),
            SettingsError::Port(_)
        ));
        assert!(matches!(
            err("instrument", "x", "400", "a, b"),
            SettingsError::Port(_)
        ));
        let far = err("instrument", "x", "400", "600, 0, 0");
        assert!(
            matches!(far, SettingsError::Range(GeometryError::Port { .. })),
            "{far}"
        );
        assert!(far.to_string().contains("±500 mm"), "{far}");
    }

    #[test]
    fn stored_settings_round_trip_and_bad_records_are_ignored() {
        let s = DeviceSettings::parse("free", "-z", "355", "12.5, -3, 0").unwrap();
        let json = s.to_json();
        assert_eq!(DeviceSettings::from_json(&json), Some(s));
        assert!(json.contains("\"mode\":\"free\""), "{json}");
        assert_eq!(DeviceSettings::from_json("not json"), None);
        let old = json.replace("\"version\":1", "\"version\":0");
        assert_eq!(DeviceSettings::from_json(&old), None);
        let bad = json.replace("355", "5");
        assert_eq!(DeviceSettings::from_json(&bad), None);
        let odd_axis = json.replace("\"-z\"", "\"q\"");
        assert_eq!(DeviceSettings::from_json(&odd_axis), None);
    }

    #[test]
    fn storage_keys_name_the_device_and_its_sensor_not_its_firmware() {
        let info = |device_id, profile, firmware_version| Info {
            device_id,
            firmware_version,
            profile,
            sample_rate_hz: 1000,
            adc_ref_mv: 3300,
            adc_bits: 10,
            oversampling: 1,
        };
        let a = DeviceIdentity::from_info(&info(1, ProfileId::SeedAnalog, [0, 1, 0]));
        let b = DeviceIdentity::from_info(&info(1, ProfileId::SeedAnalog, [0, 2, 0]));
        let c = DeviceIdentity::from_info(&info(1, ProfileId::Mpu6050, [0, 1, 0]));
        let d = DeviceIdentity::from_info(&info(0, ProfileId::SeedAnalog, [0, 1, 0]));
        assert_eq!(a.storage_key(), "laptrace.device.v1.seed-analog.1");
        assert_eq!(a.storage_key(), b.storage_key());
        assert_eq!(c.storage_key(), "laptrace.device.v1.mpu6050.1");
        assert_ne!(a.storage_key(), d.storage_key());
    }

    #[test]
    fn scene_places_each_frame_at_its_port() {
        let s = DeviceSettings::default_for(1);
        let p = s.to_scene(DVec3::new(0.01, 0.02, -0.1));
        assert!((p - DVec3::new(0.06, 0.02, -0.1)).length() < 1e-12);
        assert_eq!(
            DeviceSettings::default_for(0).to_scene(DVec3::ZERO),
            DVec3::new(-0.05, 0.0, 0.0)
        );
    }
}
