//! From the simulator's ground truth to the voltages on A0..A5, and the codes the firmware
//! must report for them.
//!
//! `core::sim::AnalogImu` models the seed board but returns counts; the firmware test needs
//! the voltages before the ADC, so the same model is written out here from core's public
//! constants (`profile::seed_analog`) and error spreads (`sim::AnalogNoise`/`AnalogErrors`):
//! per axis `V = V_zero + dV_zero + S (1 + e) x + n`, with `dV_zero` and `e` drawn once and
//! `n` white at the datasheet density over the board's output bandwidth.

use std::io::Write;
use std::path::Path;

use laptrace_core::profile::seed_analog::{
    ACC_CHANNELS, ACC_V_PER_G, ACC_ZERO_V, GYR_AXES, GYR_V_PER_DEG_S, GYR_ZERO_V,
};
use laptrace_core::sim::rng::Rng;
use laptrace_core::sim::{AnalogErrors, AnalogNoise, SimConfig, Simulator, Truth};
use laptrace_core::STANDARD_GRAVITY_M_S2;

/// One simulated seed board: its per-device errors and noise levels, volts.
#[derive(Debug, Clone)]
pub struct AnalogBoard {
    acc_zero_v: [f64; 3],
    acc_v_per_m_s2: [f64; 3],
    gyr_zero_v: [f64; 3],
    gyr_v_per_rad_s: [f64; 3],
    acc_noise_v: [f64; 3],
    gyr_noise_v: f64,
    noise: Rng,
}

/// RMS of white noise of density `d` through a single-pole low-pass of bandwidth `f`
/// (equivalent noise bandwidth `f π/2`), as in core's sensor model.
fn rms_through_single_pole(density: f64, bandwidth_hz: f64) -> f64 {
    density * (bandwidth_hz * std::f64::consts::FRAC_PI_2).sqrt()
}

impl AnalogBoard {
    /// Draws a board's errors from core's default spreads.
    pub fn new(seed: u64) -> Self {
        let errors = AnalogErrors::default();
        let noise = AnalogNoise::default();
        let mut rng = Rng::new(seed);
        let acc_nominal = ACC_V_PER_G / STANDARD_GRAVITY_M_S2;
        let gyr_nominal = GYR_V_PER_DEG_S.to_degrees();
        Self {
            acc_zero_v: std::array::from_fn(|i| ACC_ZERO_V[i] + errors.acc_zero_v * rng.normal()),
            acc_v_per_m_s2: std::array::from_fn(|_| {
                acc_nominal * (1.0 + errors.scale * rng.normal())
            }),
            gyr_zero_v: std::array::from_fn(|_| GYR_ZERO_V + errors.gyr_zero_v * rng.normal()),
            gyr_v_per_rad_s: std::array::from_fn(|_| {
                gyr_nominal * (1.0 + errors.scale * rng.normal())
            }),
            acc_noise_v: std::array::from_fn(|i| {
                let density_v = noise.acc_density_ug_sqrt_hz[i] * 1e-6 * ACC_V_PER_G;
                rms_through_single_pole(density_v, noise.acc_bandwidth_hz)
            }),
            gyr_noise_v: rms_through_single_pole(
                noise.gyr_density_deg_s_sqrt_hz * GYR_V_PER_DEG_S,
                noise.gyr_bandwidth_hz,
            ),
            noise: Rng::new(seed ^ 0x0A0A_0A0A_0A0A_0A0A),
        }
    }

    /// The six output voltages, in ADC channel order A0..A5.
    pub fn volts(&mut self, truth: &Truth) -> [f64; 6] {
        let mut v = [0.0; 6];
        let f = truth.specific_force_m_s2.to_array();
        for axis in 0..3 {
            v[ACC_CHANNELS[axis]] = self.acc_zero_v[axis]
                + self.acc_v_per_m_s2[axis] * f[axis]
                + self.acc_noise_v[axis] * self.noise.normal();
        }
        let w = truth.gyr_rad_s.to_array();
        for (axis, &(channel, sign)) in GYR_AXES.iter().enumerate() {
            v[channel] = self.gyr_zero_v[axis]
                + sign * self.gyr_v_per_rad_s[axis] * w[axis]
                + self.gyr_noise_v * self.noise.normal();
        }
        v
    }
}

/// A simulated session: the voltages of every sampling period and the truth behind them.
#[derive(Debug, Clone)]
pub struct Session {
    /// Sampling rate the rows are for.
    pub rate_hz: f64,
    /// Per period, A0..A5 in whole millivolts (what simavr takes).
    pub rows_mv: Vec<[u16; 6]>,
    /// Ground truth at the start of each period.
    pub truths: Vec<Truth>,
}

impl Session {
    /// `seconds` of the simulator's peg-transfer task (seed `seed`) at `rate_hz`.
    pub fn simulate(seed: u64, rate_hz: f64, seconds: f64) -> Self {
        let sim = Simulator::new(SimConfig {
            seed,
            sample_rate_hz: rate_hz,
            ..SimConfig::default()
        });
        let mut board = AnalogBoard::new(seed ^ 0xB0A2_D000_0000_0005);
        let n = (seconds * rate_hz).ceil() as usize;
        let mut rows_mv = Vec::with_capacity(n);
        let mut truths = Vec::with_capacity(n);
        for k in 0..n {
            let truth = sim.truth_at(k as f64 / rate_hz);
            let v = board.volts(&truth);
            rows_mv.push(v.map(|volts| (volts * 1000.0).round().clamp(0.0, 5000.0) as u16));
            truths.push(truth);
        }
        Self {
            rate_hz,
            rows_mv,
            truths,
        }
    }

    /// Writes the rows in the harness's voltage-file format.
    pub fn write_voltage_file(&self, path: &Path) {
        let period_us = (1e6 / self.rate_hz).round() as u32;
        let mut out = String::with_capacity(self.rows_mv.len() * 32 + 64);
        out.push_str(&format!(
            "laptrace-adc-voltages 1\nperiod_us {period_us}\nchannels 6\n"
        ));
        for row in &self.rows_mv {
            let cells: Vec<String> = row.iter().map(u16::to_string).collect();
            out.push_str(&cells.join(" "));
            out.push('\n');
        }
        std::fs::File::create(path)
            .and_then(|mut f| f.write_all(out.as_bytes()))
            .unwrap_or_else(|e| panic!("writing {}: {e}", path.display()));
    }
}

/// The code simavr's ADC gives for `mv` millivolts: `mV · 1023 / AREF_mV`, truncated and
/// clipped at 1023 (simavr's `avr_adc.c`; the datasheet's §24.7 has `· 1024`).
pub fn simavr_code(mv: u16, aref_mv: u16) -> u16 {
    ((u32::from(mv) * 1023) / u32::from(aref_mv)).min(1023) as u16
}

/// What the firmware reports for an input held at `mv` through its `4^shift` reads:
/// their sum shifted right by `shift` (Atmel AVR121).
pub fn expected_raw(mv: u16, aref_mv: u16, shift: u8) -> i16 {
    let reads = 1u32 << (2 * shift);
    ((reads * u32::from(simavr_code(mv, aref_mv))) >> shift) as i16
}
