//! From the simulator's ground truth to the voltages on A0..A5, and the codes the firmware
//! must report for them.
//!
//! `core::sim::AnalogImu` models the seed board but returns counts; the firmware test needs
//! the voltages before the ADC, so the same model is written out here from core's public
//! constants (`profile::seed_analog`) and error spreads (`sim::AnalogNoise`/`AnalogErrors`):
//! per axis `V = V_zero + dV_zero + S (1 + e) x + n`, with `dV_zero` and `e` drawn once and
//! `n` the datasheet's white noise density through the board's single-pole output filter.
//!
//! The noise is simulated as that filter's output (a first-order autoregressive process),
//! not as independent draws: the firmware reads each channel several times per period, and
//! what oversampling buys depends on how much the noise changes between the reads.

use std::io::Write;
use std::path::Path;

use laptrace_core::profile::seed_analog::{
    ACC_CHANNELS, ACC_V_PER_G, ACC_ZERO_V, GYR_AXES, GYR_V_PER_DEG_S, GYR_ZERO_V,
};
use laptrace_core::sim::rng::Rng;
use laptrace_core::sim::{AnalogErrors, AnalogNoise, SimConfig, Simulator, Truth};
use laptrace_core::STANDARD_GRAVITY_M_S2;

/// One simulated seed board: its per-device errors, noise levels (volts) and filter state.
#[derive(Debug, Clone)]
pub struct AnalogBoard {
    acc_zero_v: [f64; 3],
    acc_v_per_m_s2: [f64; 3],
    gyr_zero_v: [f64; 3],
    gyr_v_per_rad_s: [f64; 3],
    /// Stationary RMS noise per ADC channel, volts.
    noise_rms_v: [f64; 6],
    /// Output filter bandwidth per ADC channel, Hz.
    bandwidth_hz: [f64; 6],
    /// Filtered noise now, per ADC channel, volts.
    noise_v: [f64; 6],
    rng: Rng,
}

impl AnalogBoard {
    /// Draws a board's errors from core's default spreads.
    pub fn new(seed: u64) -> Self {
        let errors = AnalogErrors::default();
        let noise = AnalogNoise::default();
        let mut rng = Rng::new(seed);
        let acc_nominal = ACC_V_PER_G / STANDARD_GRAVITY_M_S2;
        let gyr_nominal = GYR_V_PER_DEG_S.to_degrees();
        let acc_zero_v = std::array::from_fn(|i| ACC_ZERO_V[i] + errors.acc_zero_v * rng.normal());
        let acc_v_per_m_s2 =
            std::array::from_fn(|_| acc_nominal * (1.0 + errors.scale * rng.normal()));
        let gyr_zero_v = std::array::from_fn(|_| GYR_ZERO_V + errors.gyr_zero_v * rng.normal());
        let gyr_v_per_rad_s =
            std::array::from_fn(|_| gyr_nominal * (1.0 + errors.scale * rng.normal()));
        let (noise_rms_v, bandwidth_hz) = noise.per_channel();
        let mut rng = Rng::new(seed ^ 0x0A0A_0A0A_0A0A_0A0A);
        let noise_v = std::array::from_fn(|ch| noise_rms_v[ch] * rng.normal());
        Self {
            acc_zero_v,
            acc_v_per_m_s2,
            gyr_zero_v,
            gyr_v_per_rad_s,
            noise_rms_v,
            bandwidth_hz,
            noise_v,
            rng,
        }
    }

    /// The six output voltages, in ADC channel order A0..A5, `dt_s` after the last call.
    pub fn volts(&mut self, truth: &Truth, dt_s: f64) -> [f64; 6] {
        // Exact discretisation of a single-pole low-pass driven by white noise: it keeps
        // the stationary RMS and correlates samples over 1 / (2π bandwidth).
        for ch in 0..6 {
            let a = (-std::f64::consts::TAU * self.bandwidth_hz[ch] * dt_s).exp();
            self.noise_v[ch] = a * self.noise_v[ch]
                + (1.0 - a * a).sqrt() * self.noise_rms_v[ch] * self.rng.normal();
        }
        let mut v = self.noise_v;
        let f = truth.specific_force_m_s2.to_array();
        for axis in 0..3 {
            v[ACC_CHANNELS[axis]] += self.acc_zero_v[axis] + self.acc_v_per_m_s2[axis] * f[axis];
        }
        let w = truth.gyr_rad_s.to_array();
        for (axis, &(channel, sign)) in GYR_AXES.iter().enumerate() {
            v[channel] += self.gyr_zero_v[axis] + sign * self.gyr_v_per_rad_s[axis] * w[axis];
        }
        v
    }
}

/// A simulated session: the voltages of every ADC read slot and the truth behind them.
#[derive(Debug, Clone)]
pub struct Session {
    /// Sampling rate.
    pub rate_hz: f64,
    /// Voltage rows per sample period: the firmware's reads per channel, spread evenly
    /// over the period (so row `k · rows_per_sample + j` feeds read `j` of sample `k`).
    pub rows_per_sample: usize,
    /// Per row, A0..A5 in whole millivolts (what simavr takes).
    pub rows_mv: Vec<[u16; 6]>,
    /// Ground truth at the start of each sample period.
    pub truths: Vec<Truth>,
}

impl Session {
    /// `seconds` of the simulator's peg-transfer task (seed `seed`) sampled at `rate_hz`
    /// with `rows_per_sample` reads per channel and period.
    pub fn simulate(seed: u64, rate_hz: f64, rows_per_sample: usize, seconds: f64) -> Self {
        let sim = Simulator::new(SimConfig {
            seed,
            sample_rate_hz: rate_hz,
            ..SimConfig::default()
        });
        let mut board = AnalogBoard::new(seed ^ 0xB0A2_D000_0000_0005);
        let samples = (seconds * rate_hz).ceil() as usize;
        let row_dt_s = 1.0 / (rate_hz * rows_per_sample as f64);
        let mut rows_mv = Vec::with_capacity(samples * rows_per_sample);
        let mut truths = Vec::with_capacity(samples);
        for row in 0..samples * rows_per_sample {
            let truth = sim.truth_at(row as f64 * row_dt_s);
            let v = board.volts(&truth, row_dt_s);
            rows_mv.push(v.map(|volts| (volts * 1000.0).round().clamp(0.0, 5000.0) as u16));
            if row % rows_per_sample == 0 {
                truths.push(truth);
            }
        }
        Self {
            rate_hz,
            rows_per_sample,
            rows_mv,
            truths,
        }
    }

    /// Writes the rows in the harness's voltage-file format.
    pub fn write_voltage_file(&self, path: &Path) {
        let period_us = (1e6 / (self.rate_hz * self.rows_per_sample as f64)).round() as u32;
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

    /// The voltage rows sample `k` was read from.
    pub fn rows_of(&self, k: usize) -> &[[u16; 6]] {
        &self.rows_mv[k * self.rows_per_sample..(k + 1) * self.rows_per_sample]
    }
}

/// The code simavr's ADC gives for `mv` millivolts: `mV · 1023 / AREF_mV`, truncated and
/// clipped at 1023 (simavr's `avr_adc.c`; the datasheet's §24.7 has `· 1024`).
pub fn simavr_code(mv: u16, aref_mv: u16) -> u16 {
    ((u32::from(mv) * 1023) / u32::from(aref_mv)).min(1023) as u16
}

/// What the firmware reports for channel `ch` read from `rows` (one read each): the sum of
/// the codes shifted right by `shift`, where `rows.len() == 4^shift` (Atmel AVR121).
pub fn expected_raw(rows: &[[u16; 6]], ch: usize, aref_mv: u16, shift: u8) -> i16 {
    let sum: u32 = rows
        .iter()
        .map(|r| u32::from(simavr_code(r[ch], aref_mv)))
        .sum();
    (sum >> shift) as i16
}

/// [`expected_raw`] for an input held at `mv` through all `4^shift` reads.
pub fn expected_raw_constant(mv: u16, aref_mv: u16, shift: u8) -> i16 {
    let reads = 1u32 << (2 * shift);
    ((reads * u32::from(simavr_code(mv, aref_mv))) >> shift) as i16
}
