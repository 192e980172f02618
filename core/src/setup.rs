//! A session's device set-up: which instrument each device is on, how it is tracked and the
//! instrument's geometry, as the page's record form sends it and the session library stores
//! it.
//!
//! One type for every side: the bridge deserialises it from `POST /api/sessions` and checks it
//! once with [`DeviceSetup::validate`] before it stores it, its readers (assessment, MCAP
//! export, reports, the session API) take the typed value, and the web app builds it from
//! its form and checks it with the same [`InstrumentGeometry::validate`]. Field names are
//! the JSON's: `{"device_id": 0, "instrument": "grasper", "hand": "left", "mode":
//! "instrument", "geometry": {"shaft_axis": "x", "sensor_to_tip_m": 0.4, "port_m": [-0.05,
//! 0, 0]}}`. Every part of the geometry may be left out: a reader then uses its own
//! fallback (the bridge's instrument settings, the page's defaults).
//!
//! Unknown fields are refused rather than ignored, so that a misspelt length is an error
//! and never a silent fallback.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::instrument::{Geometry, InstrumentSettings, ShaftAxis};
use crate::protocol::ProfileId;

/// Shortest and longest IMU-to-tip length accepted, metres. Standard laparoscopic
/// instruments have 30-36 cm shafts and bariatric ones 43-45 cm; the IMU sits on the handle,
/// a few centimetres to 15 cm behind the shaft. 0.1 m is shorter than any instrument whose
/// handle stays outside the port, 0.7 m longer than a bariatric one with its handle: a value
/// outside is a typo or a wrong unit (millimetres, centimetres), not an instrument.
pub const SENSOR_TO_TIP_RANGE_M: (f64, f64) = (0.1, 0.7);

/// A port may sit at most this far from the scene's origin along each axis, metres: the
/// page draws a ±0.5 m grid, and the ports of one patient are a few centimetres apart.
pub const PORT_LIMIT_M: f64 = 0.5;

/// How a device is tracked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DeviceMode {
    /// Free mode: the IMU alone (position drifts within seconds).
    Free,
    /// Instrument mode: the shaft through a fixed port.
    Instrument,
}

impl DeviceMode {
    /// As the JSON, the page's `<select>` and its `data-mode` write it.
    pub fn key(self) -> &'static str {
        match self {
            Self::Free => "free",
            Self::Instrument => "instrument",
        }
    }
}

impl fmt::Display for DeviceMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.key())
    }
}

/// A mode that is neither `free` nor `instrument`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown mode {0:?}: pick free or instrument")]
pub struct ParseModeError(pub String);

impl FromStr for DeviceMode {
    type Err = ParseModeError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim() {
            "free" => Ok(Self::Free),
            "instrument" => Ok(Self::Instrument),
            other => Err(ParseModeError(other.to_owned())),
        }
    }
}

/// The instrument as the session records it; what is left out is not known to the page.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InstrumentGeometry {
    /// The sensor axis along the shaft towards the tip (`x`, `-x`, … `-z`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shaft_axis: Option<ShaftAxis>,
    /// IMU to tip along the shaft, metres, within [`SENSOR_TO_TIP_RANGE_M`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor_to_tip_m: Option<f64>,
    /// Where the page draws the device's port in its scene, metres, each coordinate within
    /// ±[`PORT_LIMIT_M`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub port_m: Option<[f64; 3]>,
}

/// A geometry value out of its range; the message names the field and the range.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum GeometryError {
    /// `sensor_to_tip_m` outside [`SENSOR_TO_TIP_RANGE_M`] (or not finite).
    #[error(
        "geometry.sensor_to_tip_m = {value_m} m ({mm} mm) is out of range: {lo}-{hi} m ({lo_mm}-{hi_mm} mm), IMU to tip along the shaft",
        mm = Mm(*value_m),
        lo = SENSOR_TO_TIP_RANGE_M.0,
        hi = SENSOR_TO_TIP_RANGE_M.1,
        lo_mm = Mm(SENSOR_TO_TIP_RANGE_M.0),
        hi_mm = Mm(SENSOR_TO_TIP_RANGE_M.1),
    )]
    SensorToTip {
        /// The value given, metres.
        value_m: f64,
    },
    /// A coordinate of `port_m` beyond ±[`PORT_LIMIT_M`] (or not finite).
    #[error(
        "geometry.port_m = [{x}, {y}, {z}] m is outside the scene: each coordinate within ±{PORT_LIMIT_M} m (±{limit_mm} mm)",
        x = value_m[0],
        y = value_m[1],
        z = value_m[2],
        limit_mm = Mm(PORT_LIMIT_M),
    )]
    Port {
        /// The value given, metres.
        value_m: [f64; 3],
    },
}

/// Metres written as millimetres, to 0.1 mm without a trailing `.0`.
struct Mm(f64);

impl fmt::Display for Mm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let tenths = (self.0 * 1e4).round() / 10.0;
        if tenths.fract() == 0.0 {
            write!(f, "{tenths:.0}")
        } else {
            write!(f, "{tenths:.1}")
        }
    }
}

impl InstrumentGeometry {
    /// `Err` naming the first value out of its range. Values are compared to the micrometre
    /// (rounded), so that a bound typed in millimetres passes however the page converts it
    /// (700 mm × 1e-3 is 0.7000000000000001 m).
    pub fn validate(&self) -> Result<(), GeometryError> {
        let um = |m: f64| (m * 1e6).round();
        if let Some(value_m) = self.sensor_to_tip_m {
            let (lo, hi) = SENSOR_TO_TIP_RANGE_M;
            if !(um(lo)..=um(hi)).contains(&um(value_m)) {
                return Err(GeometryError::SensorToTip { value_m });
            }
        }
        if let Some(value_m) = self.port_m {
            if !value_m.iter().all(|&c| um(c.abs()) <= um(PORT_LIMIT_M)) {
                return Err(GeometryError::Port { value_m });
            }
        }
        Ok(())
    }

    /// The instrument to track: this geometry's axis and length where it gives them,
    /// `fallback`'s elsewhere (and for everything it does not describe).
    pub fn over(&self, fallback: &Geometry) -> Result<Geometry, GeometryError> {
        self.validate()?;
        Ok(Geometry {
            shaft_axis: self.shaft_axis.unwrap_or(fallback.shaft_axis),
            sensor_to_tip_m: self.sensor_to_tip_m.unwrap_or(fallback.sensor_to_tip_m),
            ..*fallback
        })
    }
}

/// One device of a session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeviceSetup {
    /// The device id in its frames.
    pub device_id: u8,
    /// Which instrument it is on (grasper, scissors, …; free text).
    #[serde(default)]
    pub instrument: String,
    /// `left` or `right` (free text; the assessment reads these two words).
    #[serde(default)]
    pub hand: String,
    /// How the page tracked it; `None`: not said.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mode: Option<DeviceMode>,
    /// The instrument; `None`: not said.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub geometry: Option<InstrumentGeometry>,
}

/// A device's set-up that cannot be used: which device, and what is wrong.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("device {device_id}: {error}")]
pub struct SetupError {
    /// The device.
    pub device_id: u8,
    /// What is wrong with its geometry.
    pub error: GeometryError,
}

impl DeviceSetup {
    /// Device `device_id` with nothing else said.
    pub fn new(device_id: u8) -> Self {
        Self {
            device_id,
            instrument: String::new(),
            hand: String::new(),
            mode: None,
            geometry: None,
        }
    }

    /// `Err` naming the device and the first value out of its range.
    pub fn validate(&self) -> Result<(), SetupError> {
        self.geometry
            .as_ref()
            .map_or(Ok(()), InstrumentGeometry::validate)
            .map_err(|error| SetupError {
                device_id: self.device_id,
                error,
            })
    }

    /// The instrument to track this device as: its geometry over `fallback`
    /// ([`InstrumentGeometry::over`]).
    pub fn instrument_geometry(&self, fallback: &Geometry) -> Result<Geometry, SetupError> {
        self.geometry
            .unwrap_or_default()
            .over(fallback)
            .map_err(|error| SetupError {
                device_id: self.device_id,
                error,
            })
    }

    /// The instrument-mode tracker's settings for this device: its geometry over `fallback`,
    /// the defaults for everything else, the noise of `profile`.
    pub fn instrument_settings(
        &self,
        fallback: &Geometry,
        profile: ProfileId,
    ) -> Result<InstrumentSettings, SetupError> {
        let geometry = self.instrument_geometry(fallback)?;
        let mut settings =
            InstrumentSettings::new(geometry.shaft_axis, geometry.sensor_to_tip_m, profile);
        settings.geometry = geometry;
        Ok(settings)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn geometry(axis: &str, length_m: f64, port_m: [f64; 3]) -> serde_json::Value {
        json!({"shaft_axis": axis, "sensor_to_tip_m": length_m, "port_m": port_m})
    }

    #[test]
    fn a_full_setup_round_trips_through_json_in_the_pages_spelling() {
        let text = json!({
            "device_id": 1, "instrument": "grasper", "hand": "left", "mode": "instrument",
            "geometry": geometry("-y", 0.38, [-0.04, 0.01, 0.0]),
        });
        let setup: DeviceSetup = serde_json::from_value(text.clone()).unwrap();
        assert_eq!(setup.mode, Some(DeviceMode::Instrument));
        let g = setup.geometry.unwrap();
        assert_eq!(g.shaft_axis, Some(ShaftAxis::NegY));
        assert_eq!(g.sensor_to_tip_m, Some(0.38));
        assert_eq!(g.port_m, Some([-0.04, 0.01, 0.0]));
        assert_eq!(setup.validate(), Ok(()));
        assert_eq!(serde_json::to_value(&setup).unwrap(), text);
        // Every axis by its name, and the spellings the command line also reads.
        for axis in ShaftAxis::ALL {
            let back: ShaftAxis = serde_json::from_value(json!(axis.name())).unwrap();
            assert_eq!(back, axis);
            assert_eq!(serde_json::to_value(axis).unwrap(), json!(axis.name()));
        }
        assert_eq!(
            serde_json::from_value::<ShaftAxis>(json!(" +Z ")).unwrap(),
            ShaftAxis::PosZ
        );
    }

    #[test]
    fn what_is_not_said_stays_unsaid() {
        let bare: DeviceSetup = serde_json::from_value(json!({"device_id": 0})).unwrap();
        assert_eq!(bare, DeviceSetup::new(0));
        assert_eq!(
            serde_json::to_value(&bare).unwrap(),
            json!({"device_id": 0, "instrument": "", "hand": ""})
        );
        let only_length: DeviceSetup =
            serde_json::from_value(json!({"device_id": 3, "geometry": {"sensor_to_tip_m": 0.4}}))
                .unwrap();
        assert_eq!(
            serde_json::to_value(only_length.geometry).unwrap(),
            json!({"sensor_to_tip_m": 0.4})
        );
        let nulls: DeviceSetup =
            serde_json::from_value(json!({"device_id": 0, "mode": null, "geometry": null}))
                .unwrap();
        assert_eq!(nulls, DeviceSetup::new(0));
    }

    #[test]
    fn malformed_setups_are_refused_by_name() {
        let refused = |v: serde_json::Value| {
            serde_json::from_value::<DeviceSetup>(v)
                .unwrap_err()
                .to_string()
        };
        let e = refused(json!({"device_id": 0, "mode": "trocar"}));
        assert!(e.contains("trocar") && e.contains("instrument"), "{e}");
        let e = refused(json!({"device_id": 0, "geometry": {"shaft_axis": "w"}}));
        assert!(e.contains("x, -x, y, -y, z, -z"), "{e}");
        let e = refused(json!({"device_id": 0, "geometry": {"sensor_to_tip_m": "0.4"}}));
        assert!(e.contains("invalid type"), "{e}");
        let e = refused(json!({"device_id": 0, "geometry": {"shaft_m": 0.36}}));
        assert!(
            e.contains("shaft_m") && e.contains("sensor_to_tip_m"),
            "{e}"
        );
        let e = refused(json!({"device_id": 0, "geometry": {"port_m": [0.0, 0.0]}}));
        assert!(e.contains("3"), "{e}");
        let e = refused(json!({"device_id": 256}));
        assert!(e.contains("256"), "{e}");
        let e = refused(json!({"device_id": 0, "geometery": {}}));
        assert!(e.contains("geometery"), "{e}");
    }

    #[test]
    fn ranges_are_checked_and_named() {
        let with = |sensor_to_tip_m, port_m| DeviceSetup {
            geometry: Some(InstrumentGeometry {
                shaft_axis: None,
                sensor_to_tip_m,
                port_m,
            }),
            ..DeviceSetup::new(2)
        };
        let (lo, hi) = SENSOR_TO_TIP_RANGE_M;
        for ok in [lo, 0.4, hi] {
            assert_eq!(with(Some(ok), None).validate(), Ok(()), "{ok}");
        }
        // The form's millimetres at both ends of the range, as the page converts them.
        for mm in [100.0, 700.0_f64] {
            assert_eq!(with(Some(mm * 1e-3), None).validate(), Ok(()), "{mm} mm");
        }
        assert!(with(Some(0.7001), None).validate().is_err());
        assert!(with(Some(0.0999), None).validate().is_err());
        let short = with(Some(0.04), None).validate().unwrap_err();
        assert_eq!(short.device_id, 2);
        assert_eq!(short.error, GeometryError::SensorToTip { value_m: 0.04 });
        let text = short.to_string();
        assert!(
            text.starts_with("device 2: geometry.sensor_to_tip_m = 0.04 m (40 mm)")
                && text.contains("0.1-0.7 m (100-700 mm)"),
            "{text}"
        );
        for bad in [-1.0, 0.0, 5.0, f64::NAN, f64::INFINITY] {
            assert!(with(Some(bad), None).validate().is_err(), "{bad}");
        }
        assert_eq!(
            with(None, Some([0.5, -0.5, 0.0])).validate(),
            Ok(()),
            "the limit itself is in the scene"
        );
        let far = with(None, Some([0.6, 0.0, 0.0])).validate().unwrap_err();
        assert!(matches!(far.error, GeometryError::Port { .. }), "{far}");
        assert!(far.to_string().contains("±0.5 m (±500 mm)"), "{far}");
        assert!(with(None, Some([0.0, f64::NAN, 0.0])).validate().is_err());
        assert_eq!(DeviceSetup::new(0).validate(), Ok(()));
    }

    #[test]
    fn the_trackers_settings_take_the_setup_over_the_fallback() {
        let fallback = Geometry {
            shaft_axis: ShaftAxis::NegZ,
            sensor_to_tip_m: 0.45,
            min_depth_m: 0.02,
            ..Geometry::default()
        };
        let bare = DeviceSetup::new(0);
        let s = bare
            .instrument_settings(&fallback, ProfileId::SeedAnalog)
            .unwrap();
        assert_eq!(s.geometry, fallback);
        let expected = InstrumentSettings::new(ShaftAxis::NegZ, 0.45, ProfileId::SeedAnalog);
        assert_eq!(s.filter, expected.filter);
        // With the default depths, exactly what the trackers were given before.
        let plain = Geometry {
            shaft_axis: ShaftAxis::NegZ,
            sensor_to_tip_m: 0.45,
            ..Geometry::default()
        };
        assert_eq!(
            bare.instrument_settings(&plain, ProfileId::SeedAnalog),
            Ok(expected)
        );
        let mut setup = DeviceSetup::new(1);
        setup.geometry = Some(InstrumentGeometry {
            shaft_axis: Some(ShaftAxis::PosY),
            sensor_to_tip_m: None,
            port_m: None,
        });
        let g = setup.instrument_geometry(&fallback).unwrap();
        assert_eq!((g.shaft_axis, g.sensor_to_tip_m), (ShaftAxis::PosY, 0.45));
        assert_eq!(g.min_depth_m, 0.02);
        setup.geometry = Some(InstrumentGeometry {
            sensor_to_tip_m: Some(9.0),
            ..InstrumentGeometry::default()
        });
        let e = setup
            .instrument_settings(&fallback, ProfileId::Mpu6050)
            .unwrap_err();
        assert_eq!(e.device_id, 1);
    }

    #[test]
    fn modes_parse_from_the_forms_words_only() {
        assert_eq!(" free ".parse(), Ok(DeviceMode::Free));
        assert_eq!("instrument".parse(), Ok(DeviceMode::Instrument));
        let e = "trocar".parse::<DeviceMode>().unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown mode \"trocar\": pick free or instrument"
        );
        assert_eq!(DeviceMode::Instrument.key(), "instrument");
    }
}
