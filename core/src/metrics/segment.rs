//! Movement segmentation from the tip's speed profile, as ICSAD counts hand movements
//! (Datta, Mackay, Mandalia & Darzi, "The use of electromagnetic motion tracking analysis
//! to objectively measure open surgical skill in the laboratory-based model", J. Am. Coll.
//! Surg. 193(5), 2001): a movement starts where the speed rises above an onset threshold
//! and ends where it falls below a lower offset threshold (hysteresis, so noise near one
//! threshold does not chatter); movements apart by less than a minimum pause are one
//! movement, movements shorter than a minimum duration are dropped, and each movement's
//! ends are then carried out to the speed's local minima (so a reach's smoothness is judged
//! from rest to rest, not from threshold to threshold). The thresholds are ours (stated in
//! [`super::MetricSettings`]); ICSAD's are not published in a reusable form.

use super::MetricSettings;

/// Sample index ranges `[start, end)` of movements: `active` the thresholded span (what
/// idle time and task time use), `extended` carried out to the local speed minima (what
/// the smoothness measures and economy of motion use).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Movement {
    /// First and one-past-last sample above the thresholds (with hysteresis).
    pub active: (usize, usize),
    /// The same movement from the local speed minimum before to the one after.
    pub extended: (usize, usize),
}

pub(crate) fn segment(speed: &[f64], dt_s: f64, s: &MetricSettings) -> Vec<Movement> {
    let mut spans: Vec<(usize, usize)> = Vec::new();
    let mut start = None;
    for (k, &v) in speed.iter().enumerate() {
        match start {
            None if v > s.movement_onset_m_s => start = Some(k),
            Some(s0) if v < s.movement_offset_m_s => {
                spans.push((s0, k));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s0) = start {
        spans.push((s0, speed.len()));
    }
    let min_gap = (s.min_pause_s / dt_s).round() as usize;
    let mut merged: Vec<(usize, usize)> = Vec::with_capacity(spans.len());
    for span in spans {
        match merged.last_mut() {
            Some(last) if span.0 - last.1 < min_gap => last.1 = span.1,
            _ => merged.push(span),
        }
    }
    let min_len = (s.min_movement_s / dt_s).round() as usize;
    merged.retain(|&(a, b)| b - a >= min_len.max(1));
    let max_ext = (s.max_extension_s / dt_s).round() as usize;
    let mut out: Vec<Movement> = Vec::with_capacity(merged.len());
    for (i, &(a, b)) in merged.iter().enumerate() {
        let floor = out.last().map_or(0, |m: &Movement| m.extended.1);
        let ceiling = merged.get(i + 1).map_or(speed.len(), |n| n.0);
        let mut lo = a;
        while lo > floor && a - lo < max_ext && speed[lo - 1] < speed[lo] {
            lo -= 1;
        }
        let mut hi = b;
        while hi < ceiling && hi - b < max_ext && speed[hi] < speed[hi - 1] {
            hi += 1;
        }
        out.push(Movement {
            active: (a, b),
            extended: (lo, hi),
        });
    }
    out
}
