//! The replay's clock: where the time cursor is, whether it runs, how fast, and the steps
//! the controls and the keyboard make. Wall-clock time comes in from the caller, so the
//! whole thing is testable without a browser.

/// Playback speeds offered, slowest first.
pub const SPEEDS: [f64; 6] = [0.25, 0.5, 1.0, 2.0, 5.0, 10.0];
/// Index of 1× in [`SPEEDS`].
const NORMAL_SPEED: usize = 2;
/// One "short step" of the controls and the arrow keys (s).
pub const SHORT_STEP_S: f64 = 0.1;
/// A frame longer than this (the first after a hidden tab) advances the clock by this much
/// only, so the cursor never leaps; slow frames (a software renderer draws a few a second)
/// still play in real time.
const MAX_WALL_STEP_S: f64 = 1.0;

/// The time cursor of a recording `0..=duration_s` long.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Playback {
    duration_s: f64,
    /// One sample period of the recording: the "frame" of a frame step (s).
    frame_s: f64,
    position_s: f64,
    playing: bool,
    speed_index: usize,
}

impl Playback {
    /// Paused at the start, at 1×.
    pub fn new(duration_s: f64, frame_s: f64) -> Self {
        let finite_or = |x: f64, fallback: f64| if x.is_finite() { x } else { fallback };
        Self {
            duration_s: finite_or(duration_s, 0.0).max(0.0),
            frame_s: finite_or(frame_s, 1e-3).max(1e-6),
            position_s: 0.0,
            playing: false,
            speed_index: NORMAL_SPEED,
        }
    }

    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    pub fn position_s(&self) -> f64 {
        self.position_s
    }

    pub fn frame_s(&self) -> f64 {
        self.frame_s
    }

    pub fn is_playing(&self) -> bool {
        self.playing
    }

    pub fn at_end(&self) -> bool {
        self.position_s >= self.duration_s
    }

    /// Plays; from the end, it starts again from the beginning.
    pub fn play(&mut self) {
        if self.duration_s <= 0.0 {
            return;
        }
        if self.at_end() {
            self.position_s = 0.0;
        }
        self.playing = true;
    }

    pub fn pause(&mut self) {
        self.playing = false;
    }

    /// Space bar / the play button.
    pub fn toggle(&mut self) {
        if self.playing {
            self.pause();
        } else {
            self.play();
        }
    }

    /// Advances by `wall_dt_s` of real time at the current speed; stops at the end.
    pub fn advance(&mut self, wall_dt_s: f64) {
        if !self.playing || !wall_dt_s.is_finite() || wall_dt_s <= 0.0 {
            return;
        }
        self.position_s += wall_dt_s.min(MAX_WALL_STEP_S) * self.speed();
        if self.at_end() {
            self.position_s = self.duration_s;
            self.playing = false;
        }
    }

    /// Moves the cursor to `t_s` (clamped to the recording); keeps playing if it was, unless
    /// that is the very end.
    pub fn seek(&mut self, t_s: f64) {
        if !t_s.is_finite() {
            return;
        }
        self.position_s = t_s.clamp(0.0, self.duration_s);
        if self.at_end() {
            self.playing = false;
        }
    }

    /// Seeks to a fraction `0..=1` of the recording (the slider).
    pub fn seek_fraction(&mut self, fraction: f64) {
        self.seek(fraction * self.duration_s);
    }

    /// Where the cursor is as a fraction of the recording (0 for an empty one).
    pub fn fraction(&self) -> f64 {
        if self.duration_s > 0.0 {
            self.position_s / self.duration_s
        } else {
            0.0
        }
    }

    /// Steps `frames` sample periods (negative: back), pausing: stepping is for looking
    /// closely, and a running clock would carry the cursor straight on.
    pub fn step_frames(&mut self, frames: i32) {
        self.pause();
        self.seek(self.position_s + f64::from(frames) * self.frame_s);
    }

    /// Steps `dt_s` (negative: back), pausing.
    pub fn step_seconds(&mut self, dt_s: f64) {
        self.pause();
        self.seek(self.position_s + dt_s);
    }

    pub fn speed(&self) -> f64 {
        SPEEDS[self.speed_index]
    }

    pub fn speed_index(&self) -> usize {
        self.speed_index
    }

    /// Picks `SPEEDS[index]` (clamped to the list).
    pub fn set_speed_index(&mut self, index: usize) {
        self.speed_index = index.min(SPEEDS.len() - 1);
    }

    /// The next speed up, staying at the fastest.
    pub fn faster(&mut self) {
        self.set_speed_index(self.speed_index + 1);
    }

    /// The next speed down, staying at the slowest.
    pub fn slower(&mut self) {
        self.set_speed_index(self.speed_index.saturating_sub(1));
    }
}

/// `0.25×`, `1×`, `10×`.
pub fn speed_label(speed: f64) -> String {
    let text = format!("{speed:.2}");
    let text = text.trim_end_matches('0').trim_end_matches('.');
    format!("{text}×")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn starts_paused_at_zero_at_normal_speed() {
        let p = Playback::new(95.0, 0.001);
        assert_eq!(p.position_s(), 0.0);
        assert!(!p.is_playing());
        assert_eq!(p.speed(), 1.0);
        assert_eq!(p.fraction(), 0.0);
    }

    #[test]
    fn plays_at_the_chosen_speed_and_stops_at_the_end() {
        let mut p = Playback::new(10.0, 0.001);
        p.advance(1.0);
        assert_eq!(p.position_s(), 0.0, "paused: the clock stands");
        p.play();
        for _ in 0..60 {
            p.advance(1.0 / 60.0);
        }
        assert!(close(p.position_s(), 1.0), "{}", p.position_s());
        p.set_speed_index(5);
        assert_eq!(p.speed(), 10.0);
        for _ in 0..30 {
            p.advance(1.0 / 60.0);
        }
        assert!(close(p.position_s(), 6.0), "{}", p.position_s());
        for _ in 0..60 {
            p.advance(1.0 / 60.0);
        }
        assert_eq!(p.position_s(), 10.0);
        assert!(!p.is_playing(), "stops at the end");
        // Play from the end starts over.
        p.play();
        assert_eq!(p.position_s(), 0.0);
        assert!(p.is_playing());
    }

    #[test]
    fn a_long_frame_does_not_make_the_cursor_leap() {
        let mut p = Playback::new(100.0, 0.001);
        p.play();
        p.advance(0.4);
        assert!(close(p.position_s(), 0.4), "a slow frame is played in full");
        p.advance(30.0);
        assert!(close(p.position_s(), 1.4));
        p.advance(f64::NAN);
        p.advance(-1.0);
        assert!(close(p.position_s(), 1.4));
    }

    #[test]
    fn seeking_is_clamped_and_keeps_playing() {
        let mut p = Playback::new(20.0, 0.001);
        p.play();
        p.seek(5.0);
        assert_eq!(p.position_s(), 5.0);
        assert!(p.is_playing());
        p.seek(-3.0);
        assert_eq!(p.position_s(), 0.0);
        p.seek_fraction(0.25);
        assert_eq!(p.position_s(), 5.0);
        assert!(close(p.fraction(), 0.25));
        p.seek(f64::NAN);
        assert_eq!(p.position_s(), 5.0);
        p.seek(1e9);
        assert_eq!(p.position_s(), 20.0);
        assert!(!p.is_playing(), "seeking to the end stops");
    }

    #[test]
    fn steps_pause_and_move_by_frames_or_tenths() {
        let mut p = Playback::new(2.0, 0.001);
        p.play();
        p.seek(1.0);
        p.step_frames(1);
        assert!(!p.is_playing());
        assert!(close(p.position_s(), 1.001));
        p.step_frames(-3);
        assert!(close(p.position_s(), 0.998));
        p.step_seconds(SHORT_STEP_S);
        assert!(close(p.position_s(), 1.098));
        p.step_seconds(-5.0);
        assert_eq!(p.position_s(), 0.0);
        p.step_frames(-1);
        assert_eq!(p.position_s(), 0.0);
    }

    #[test]
    fn toggle_plays_and_pauses() {
        let mut p = Playback::new(3.0, 0.001);
        p.toggle();
        assert!(p.is_playing());
        p.toggle();
        assert!(!p.is_playing());
    }

    #[test]
    fn an_empty_recording_never_plays() {
        let mut p = Playback::new(0.0, 0.001);
        p.play();
        assert!(!p.is_playing());
        let p = Playback::new(f64::NAN, f64::NAN);
        assert_eq!(p.duration_s(), 0.0);
        assert_eq!(p.frame_s(), 1e-3);
    }

    #[test]
    fn speeds_step_through_the_list_and_stop_at_its_ends() {
        let mut p = Playback::new(1.0, 0.001);
        p.faster();
        p.faster();
        p.faster();
        p.faster();
        assert_eq!(p.speed(), 10.0);
        for _ in 0..10 {
            p.slower();
        }
        assert_eq!(p.speed(), 0.25);
        p.set_speed_index(99);
        assert_eq!(p.speed(), 10.0);
    }

    #[test]
    fn speed_labels() {
        let labels: Vec<String> = SPEEDS.iter().map(|&s| speed_label(s)).collect();
        assert_eq!(labels, ["0.25×", "0.5×", "1×", "2×", "5×", "10×"]);
    }
}
