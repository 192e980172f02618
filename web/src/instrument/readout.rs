//! What an instrument's card says, live and in a replay alike: whether its tip is known
//! yet, its depth, whether it is in its port ([`PortView`]), where its pivot calibration
//! stands ([`CalibrationView`]), and the [`Readout`] that puts them in words and `data-*`
//! attributes. Both views build their
//! cards through [`Readout::of`], so they cannot drift apart.

use std::fmt;

use laptrace_core::instrument::{CalibrationError, CalibrationStatus};
use laptrace_core::stream::InstrumentFix;

use super::settings::ModeChoice;

/// Whether a pose's tip is worth drawing and its depth worth showing: once the pivot
/// calibration is over (done, or failed and tracking on with what the filter has). Before
/// it, the depth is still the filter's wide prior (centimetres off) and only the shaft's
/// direction means something, so the shaft is drawn and the path and depth wait. Nor while
/// the instrument is out of its port: the tip is then a free strapdown's guess, metres off
/// within seconds, so the path breaks there and the depth waits for the reinsertion.
pub fn tip_is_known(fix: &InstrumentFix) -> bool {
    fix.tracking && fix.in_port && !matches!(fix.calibration, CalibrationStatus::Pending)
}

/// The readout's port for a device in `mode` whose newest pose carried `fix`.
pub fn port_view(mode: ModeChoice, fix: Option<&InstrumentFix>) -> PortView {
    match (mode, fix) {
        (ModeChoice::Free, _) => PortView::Free,
        (ModeChoice::Instrument, Some(f)) if !f.in_port => PortView::Out,
        // No pose yet: the tracker starts in the port (it waits for a rest there).
        (ModeChoice::Instrument, _) => PortView::In,
    }
}

/// Whether an instrument is in its port, as its readout shows it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PortView {
    /// Free mode: no port.
    Free,
    /// In its port (or no pose yet): the tip follows the shaft through the port.
    In,
    /// Withdrawn from its port: no tip, no depth, no path until it is back in.
    Out,
}

impl PortView {
    /// Stable name for `data-port`: `in`, `out`, empty in free mode.
    pub fn key(self) -> &'static str {
        match self {
            Self::Free => "",
            Self::In => "in",
            Self::Out => "out",
        }
    }

    /// The words, only while out: `out of the port`.
    pub fn text(self) -> &'static str {
        match self {
            Self::Out => "out of the port",
            Self::Free | Self::In => "",
        }
    }
}

/// The depth to show for a pose ([`tip_is_known`]), metres.
pub fn shown_depth_m(fix: &InstrumentFix) -> Option<f64> {
    tip_is_known(fix).then_some(fix.depth_m)
}

/// `length_m` in millimetres with `decimals` decimals; a length that rounds to zero from
/// below (a depth at the port's mouth) reads `0`, not `-0`.
fn millimetres(length_m: f64, decimals: usize) -> String {
    let text = format!("{:.*}", decimals, length_m * 1e3);
    match text.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_owned(),
        _ => text,
    }
}

/// The readout's calibration for a device in `mode` whose newest pose carried `fix`;
/// `sigma_m` is the sensor-to-pivot distance's uncertainty while calibrating, if known.
pub fn calibration_view(
    mode: ModeChoice,
    fix: Option<&InstrumentFix>,
    sigma_m: Option<f64>,
) -> CalibrationView {
    if mode == ModeChoice::Free {
        return CalibrationView::Free;
    }
    let Some(fix) = fix.filter(|f| f.tracking) else {
        return CalibrationView::WaitingForRest;
    };
    match fix.calibration {
        CalibrationStatus::Pending => CalibrationView::Calibrating {
            sigma_mm: sigma_m.filter(|s| s.is_finite()).map(|s| s * 1e3),
        },
        CalibrationStatus::Calibrated(c) => CalibrationView::Calibrated {
            sigma_mm: c.sensor_to_pivot_sigma_m * 1e3,
        },
        CalibrationStatus::Failed(kind) => {
            CalibrationView::Failed(CalibrationError::from(kind).to_string())
        }
    }
}

/// Where an instrument's calibration stands, as its readout shows it.
#[derive(Clone, Debug, PartialEq)]
pub enum CalibrationView {
    /// Free mode: nothing to calibrate.
    Free,
    /// Waiting for the instrument to be left still in its port (the initial rest).
    WaitingForRest,
    /// Pivoting; the sensor-to-pivot distance's uncertainty so far, millimetres.
    Calibrating { sigma_mm: Option<f64> },
    /// Done; the calibrated uncertainty, millimetres.
    Calibrated { sigma_mm: f64 },
    /// Over and not good enough; tracking goes on. The tracker's reason.
    Failed(String),
}

impl CalibrationView {
    /// Stable name for `data-calibration`.
    pub fn key(&self) -> &'static str {
        match self {
            Self::Free => "free",
            Self::WaitingForRest => "waiting",
            Self::Calibrating { .. } => "calibrating",
            Self::Calibrated { .. } => "calibrated",
            Self::Failed(_) => "failed",
        }
    }

    /// The words, e.g. `pivot about the port to calibrate (±4.2 mm)`.
    pub fn text(&self) -> String {
        match self {
            Self::Free => "free mode: position drifts within seconds".to_owned(),
            Self::WaitingForRest => "hold still in the port to start".to_owned(),
            Self::Calibrating { sigma_mm: None } => "pivot about the port to calibrate".to_owned(),
            Self::Calibrating {
                sigma_mm: Some(sigma),
            } => format!("pivot about the port to calibrate (±{sigma:.1} mm)"),
            Self::Calibrated { sigma_mm } => format!("calibrated ±{sigma_mm:.1} mm"),
            Self::Failed(reason) => format!("not calibrated: {reason}"),
        }
    }
}

/// One instrument's readout: the depth, the port and the calibration, in words and
/// attributes.
#[derive(Clone, Debug, PartialEq)]
pub struct Readout {
    pub device_id: u8,
    pub mode: ModeChoice,
    /// Pivot to tip now, metres; `None` before the tracker gives one, and while out of the
    /// port.
    pub depth_m: Option<f64>,
    pub port: PortView,
    pub calibration: CalibrationView,
}

impl Readout {
    /// The readout of `device_id` in `mode` whose pose at this moment carried `fix` (`None`:
    /// no pose yet, or free mode); `sigma_m` is the calibration's uncertainty now, where
    /// the view knows it ([`calibration_view`]). The live view and the replay both build
    /// their cards here.
    pub fn of(
        device_id: u8,
        mode: ModeChoice,
        fix: Option<&InstrumentFix>,
        sigma_m: Option<f64>,
    ) -> Self {
        Self {
            device_id,
            mode,
            depth_m: fix.and_then(shown_depth_m),
            port: port_view(mode, fix),
            calibration: calibration_view(mode, fix, sigma_m),
        }
    }

    /// The depth as shown: `depth 123 mm`, or `depth —`.
    pub fn depth_text(&self) -> String {
        match (self.mode, self.depth_m) {
            (ModeChoice::Free, _) => String::new(),
            (ModeChoice::Instrument, Some(d)) if d.is_finite() => {
                format!("depth {} mm", millimetres(d, 0))
            }
            (ModeChoice::Instrument, _) => "depth —".to_owned(),
        }
    }

    /// `(attribute, value)` pairs for the instrument's element: `data-device`,
    /// `data-mode`, `data-depth-mm` (one decimal; empty without a depth),
    /// `data-calibration`, `data-sigma-mm`, `data-port` (`in`, `out`; empty in free mode).
    pub fn attributes(&self) -> [(&'static str, String); 6] {
        let depth = match (self.mode, self.depth_m) {
            (ModeChoice::Instrument, Some(d)) if d.is_finite() => millimetres(d, 1),
            _ => String::new(),
        };
        let sigma = match &self.calibration {
            CalibrationView::Calibrating {
                sigma_mm: Some(sigma),
            }
            | CalibrationView::Calibrated { sigma_mm: sigma } => format!("{sigma:.2}"),
            _ => String::new(),
        };
        [
            ("data-device", self.device_id.to_string()),
            ("data-mode", self.mode.key().to_owned()),
            ("data-depth-mm", depth),
            ("data-calibration", self.calibration.key().to_owned()),
            ("data-sigma-mm", sigma),
            ("data-port", self.port.key().to_owned()),
        ]
    }
}

impl fmt::Display for Readout {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "device {}", self.device_id)?;
        for part in [self.depth_text().as_str(), self.port.text()] {
            if !part.is_empty() {
                write!(f, " · {part}")?;
            }
        }
        write!(f, " · {}", self.calibration.text())
    }
}

/// Under the instruments: why the two ports' frames are only translated, not turned.
pub const HEADING_NOTE: &str = "Each instrument is drawn in its own port's frame, at the port \
     position entered (mm); its heading is arbitrary: there is no magnetometer.";

#[cfg(test)]
mod tests {
    use glam::DVec3;

    use super::*;

    /// A pivot calibration that is over, ±0.8 mm.
    fn calibrated() -> CalibrationStatus {
        CalibrationStatus::Calibrated(laptrace_core::instrument::Calibration {
            shaft_axis: laptrace_core::instrument::ShaftAxis::PosX,
            sensor_to_pivot_m: 0.3,
            sensor_to_pivot_sigma_m: 0.0008,
            depth_m: 0.12,
            shaft_offset_m: [0.0; 2],
            shaft_misalignment_rad: 0.0,
            mean_nis: 1.0,
            pivoting_rad: 1.0,
            duration_s: 10.0,
            ended_at_s: 12.0,
            gyr_bias_rad_s: DVec3::ZERO,
            gravity_m_s2: 9.81,
        })
    }

    #[test]
    fn readouts_read_like_the_page() {
        let mut r = Readout {
            device_id: 1,
            mode: ModeChoice::Instrument,
            depth_m: None,
            port: PortView::In,
            calibration: CalibrationView::WaitingForRest,
        };
        assert_eq!(
            r.to_string(),
            "device 1 · depth — · hold still in the port to start"
        );
        assert_eq!(r.attributes()[2], ("data-depth-mm", String::new()));
        r.depth_m = Some(0.1234);
        r.calibration = CalibrationView::Calibrating {
            sigma_mm: Some(4.25),
        };
        assert_eq!(
            r.to_string(),
            "device 1 · depth 123 mm · pivot about the port to calibrate (±4.2 mm)"
        );
        r.calibration = CalibrationView::Calibrated { sigma_mm: 0.8 };
        let attributes = r.attributes();
        assert_eq!(attributes[0], ("data-device", "1".into()));
        assert_eq!(attributes[1], ("data-mode", "instrument".into()));
        assert_eq!(attributes[2], ("data-depth-mm", "123.4".into()));
        assert_eq!(attributes[3], ("data-calibration", "calibrated".into()));
        assert_eq!(attributes[4], ("data-sigma-mm", "0.80".into()));
        assert_eq!(attributes[5], ("data-port", "in".into()));
        assert!(r.to_string().ends_with("calibrated ±0.8 mm"));
        let free = Readout {
            mode: ModeChoice::Free,
            port: PortView::Free,
            calibration: CalibrationView::Free,
            ..r
        };
        assert_eq!(free.depth_text(), "");
        assert_eq!(free.attributes()[2].1, "");
        assert_eq!(free.attributes()[5].1, "");
        assert!(free.to_string().starts_with("device 1 · free mode"));
        let failed = CalibrationView::Failed("not enough pivoting".into());
        assert_eq!(failed.text(), "not calibrated: not enough pivoting");
        assert_eq!(failed.key(), "failed");
    }

    #[test]
    fn calibration_views_follow_the_tracker() {
        let fix = |tracking, calibration| InstrumentFix {
            tip_m: DVec3::ZERO,
            depth_m: 0.12,
            calibration,
            tracking,
            in_port: true,
        };
        let instrument = ModeChoice::Instrument;
        assert_eq!(
            calibration_view(ModeChoice::Free, None, None),
            CalibrationView::Free
        );
        assert_eq!(
            calibration_view(instrument, None, None),
            CalibrationView::WaitingForRest
        );
        let waiting = fix(false, CalibrationStatus::Pending);
        assert_eq!(
            calibration_view(instrument, Some(&waiting), None),
            CalibrationView::WaitingForRest
        );
        let pivoting = fix(true, CalibrationStatus::Pending);
        assert_eq!(
            calibration_view(instrument, Some(&pivoting), Some(0.0042)),
            CalibrationView::Calibrating {
                sigma_mm: Some(4.2)
            }
        );
        assert_eq!(
            calibration_view(instrument, Some(&pivoting), Some(f64::NAN)),
            CalibrationView::Calibrating { sigma_mm: None }
        );
        let failed = fix(
            true,
            CalibrationStatus::Failed(
                laptrace_core::instrument::CalibrationErrorKind::NotEnoughMotion {
                    sigma_m: 0.012,
                    max_sigma_m: 0.003,
                    pivoting_rad: 0.1,
                },
            ),
        );
        let view = calibration_view(instrument, Some(&failed), None);
        assert_eq!(view.key(), "failed");
        assert!(
            view.text().contains("pivot the instrument"),
            "{}",
            view.text()
        );
    }

    #[test]
    fn both_views_readouts_show_the_depth_only_once_the_tip_is_known() {
        let fix = |calibration| InstrumentFix {
            tip_m: DVec3::ZERO,
            depth_m: 0.12,
            calibration,
            tracking: true,
            in_port: true,
        };
        let pivoting = fix(CalibrationStatus::Pending);
        let r = Readout::of(0, ModeChoice::Instrument, Some(&pivoting), Some(0.002));
        assert_eq!(r.depth_m, None);
        assert_eq!(
            r.calibration,
            CalibrationView::Calibrating {
                sigma_mm: Some(2.0)
            }
        );
        let calibrated = fix(calibrated());
        let r = Readout::of(0, ModeChoice::Instrument, Some(&calibrated), None);
        assert_eq!(r.depth_m, Some(0.12));
        assert_eq!(
            r.to_string(),
            "device 0 · depth 120 mm · calibrated ±0.8 mm"
        );
        let none = Readout::of(1, ModeChoice::Instrument, None, None);
        assert_eq!(none.calibration, CalibrationView::WaitingForRest);
        assert_eq!(none.depth_text(), "depth —");
        let free = Readout::of(1, ModeChoice::Free, None, None);
        assert_eq!(free.calibration, CalibrationView::Free);
        assert_eq!(free.depth_m, None);
    }

    #[test]
    fn a_depth_that_rounds_to_zero_from_below_has_no_sign() {
        assert_eq!(millimetres(-0.0003, 0), "0");
        assert_eq!(millimetres(-0.00004, 1), "0.0");
        assert_eq!(millimetres(-0.0006, 0), "-1");
        assert_eq!(millimetres(0.1234, 1), "123.4");
    }

    #[test]
    fn out_of_the_port_the_card_says_so_and_shows_no_depth() {
        let out = InstrumentFix {
            tip_m: DVec3::new(1.5, -2.0, 0.3),
            depth_m: 0.12,
            calibration: calibrated(),
            tracking: true,
            in_port: false,
        };
        assert!(!tip_is_known(&out));
        assert_eq!(shown_depth_m(&out), None);
        let r = Readout::of(2, ModeChoice::Instrument, Some(&out), None);
        assert_eq!(r.port, PortView::Out);
        assert_eq!(r.depth_m, None);
        assert_eq!(r.depth_text(), "depth —");
        assert_eq!(
            r.to_string(),
            "device 2 · depth — · out of the port · calibrated ±0.8 mm"
        );
        let attributes = r.attributes();
        assert_eq!(attributes[2], ("data-depth-mm", String::new()));
        assert_eq!(attributes[5], ("data-port", "out".into()));
        // Back in: the depth again, and nothing about the port in the words.
        let back = InstrumentFix {
            in_port: true,
            ..out
        };
        let r = Readout::of(2, ModeChoice::Instrument, Some(&back), None);
        assert_eq!((r.port, r.depth_m), (PortView::In, Some(0.12)));
        assert_eq!(r.port.text(), "");
        assert_eq!(r.attributes()[5], ("data-port", "in".into()));
        assert_eq!(
            r.to_string(),
            "device 2 · depth 120 mm · calibrated ±0.8 mm"
        );
        // No pose yet: in (the tracker starts in the port); free mode has no port.
        let none = Readout::of(2, ModeChoice::Instrument, None, None);
        assert_eq!(none.port, PortView::In);
        let free = Readout::of(2, ModeChoice::Free, Some(&out), None);
        assert_eq!((free.port.key(), free.port.text()), ("", ""));
    }
}
