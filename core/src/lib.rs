//! LapTrace's tracker core: everything between raw sensor counts and a 3-D instrument path.
//!
//! Pure and deterministic: no I/O, no clocks, no threads. The bridge runs it natively and the
//! browser runs the very same code as wasm, so both must give the same numbers.
//!
//! | module | job |
//! | --- | --- |
//! | [`protocol`] | the wire format: COBS frames with CRC-16, encoder and resynchronising decoder |
//! | [`profile`] | sensor profiles: raw counts → SI units in the sensor frame |
//! | [`calibration`] | multi-position IMU calibration without equipment (Tedaldi et al. 2014): accelerometer and gyro scale, misalignment, bias; guided-procedure progress |
//! | [`free`] | free mode: the live tracker of one IMU ([`free::Tracker`]), rest detection, orientation fusion and free-mode position (error-state filter live, RTS smoother offline, the seed's method); [`free::process_batch`] for whole recordings |
//! | [`instrument`] | instrument (trocar) mode: pivot-constrained filter, pivot calibration, live and offline smoothing |
//! | [`stream`] | a decoder plus one tracker per device: what a live view needs |
//! | [`summary`] | headline numbers of a recording (samples, losses, gaps, duration, path length) |
//! | [`setup`] | a session's device set-up (mode, instrument geometry) as the page sends it and the bridge stores it: one serde type, one range check, one conversion to instrument-mode settings |
//! | [`sim`] | a simulated instrument through a pivot and its sensor errors: ground truth |
//! | [`rotation`] | the rotation helpers both modes share: exponential and logarithmic maps, rotation and cross-product matrices |
//! | `linalg` | the small fixed-size matrices the Kalman filters and smoothers share |
//! | [`compare`] | a trainee's tip path against an expert's: heading removed, dynamic time warping |
//! | [`metrics`] | motion metrics of skill (path, depth, angular path, speed, smoothness, idle time, movements, working volume; bimanual), after a stated zero-phase low-pass |
//! | [`accuracy`] | scoring an estimate against ground truth the way the BROAD benchmark does (pure math) |
//!
//! Both modes take a [`Pass`]: live (causal) or offline (the whole recording).

pub mod accuracy;
pub mod calibration;
pub mod compare;
pub mod free;
pub mod instrument;
mod linalg;
pub mod metrics;
pub mod profile;
pub mod protocol;
pub mod rotation;
pub mod setup;
pub mod sim;
pub mod stream;
pub mod summary;

/// Causal or whole-recording tracking, in free mode and in instrument mode alike.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Pass {
    /// Causal, one sample at a time, as the live view needs (instrument mode: each pose
    /// uses samples at most [`instrument::InstrumentSettings::live_lag_s`] ahead).
    Live,
    /// The whole recording at once, future samples included (Rauch-Tung-Striebel
    /// smoothed): more accurate.
    #[default]
    Offline,
}

impl Pass {
    /// As the command line writes it: `live` or `offline`.
    pub fn name(self) -> &'static str {
        match self {
            Pass::Live => "live",
            Pass::Offline => "offline",
        }
    }
}

impl std::fmt::Display for Pass {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A pass that is neither `live` nor `offline`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown mode {0:?}: use live (causal) or offline (the whole recording, smoothed)")]
pub struct ParsePassError(pub String);

impl std::str::FromStr for Pass {
    type Err = ParsePassError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "live" => Ok(Pass::Live),
            "offline" => Ok(Pass::Offline),
            _ => Err(ParsePassError(s.to_owned())),
        }
    }
}

/// Standard gravity, m/s² (CGPM 1901). The tracker estimates the local magnitude at rest;
/// this is only the starting value and the simulator's truth.
pub const STANDARD_GRAVITY_M_S2: f64 = 9.80665;

#[cfg(test)]
mod tests {
    use super::Pass;

    #[test]
    fn a_pass_reads_back_as_it_is_written() {
        for pass in [Pass::Live, Pass::Offline] {
            assert_eq!(pass.to_string().parse::<Pass>(), Ok(pass));
        }
        assert_eq!(" Live ".parse::<Pass>(), Ok(Pass::Live));
        assert!("smoothed".parse::<Pass>().is_err());
    }
}
