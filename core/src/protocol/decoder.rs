//! Stream decoder: splits the byte stream at 0x00, COBS-decodes, checks the CRC, parses,
//! and watches each device's sequence numbers.
//!
//! It never stops on bad input: garbage, a torn frame or a bad CRC costs exactly the bytes up
//! to the next delimiter, and every such loss is counted in [`DecoderStats`].

use super::{cobs, parse, FrameError, Message, DELIMITER};

/// Longest COBS block accepted between two delimiters; longer runs are garbage (a frame of
/// this protocol is far shorter) and are discarded without being buffered.
const MAX_BLOCK_LEN: usize = 256;

/// Sequence jumps of at least this size are read as the device restarting or counting
/// backwards, not as lost samples (2^15: half the sequence space).
const SEQ_RESET_THRESHOLD: u16 = 0x8000;

/// What the decoder found in the stream, in stream order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event {
    /// An intact message.
    Message(Message),
    /// Samples of a device are missing before the sample that follows this event.
    Gap {
        /// The device whose samples are missing.
        device_id: u8,
        /// The sequence number the next sample should have had.
        expected_seq: u16,
        /// The sequence number it had.
        got_seq: u16,
        /// How many samples were lost (`got_seq - expected_seq`, modulo 2^16).
        missing: u32,
    },
}

/// Counters of everything the decoder saw, so that no loss goes unreported. Serialised
/// field by field in a recording's JSON export.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct DecoderStats {
    /// Frames decoded intact.
    pub frames_ok: u64,
    /// Frames whose CRC did not match (bit errors on the line).
    pub crc_errors: u64,
    /// Blocks that were not a valid frame: torn, wrong length, unknown type or version.
    pub malformed: u64,
    /// Bytes that did not belong to an intact frame, delimiters of bad frames included.
    pub bytes_discarded: u64,
    /// Sequence gaps seen (one per [`Event::Gap`]).
    pub gaps: u64,
    /// Samples lost in those gaps.
    pub samples_missing: u64,
    /// Backward jumps of a sequence number (a device restart), after which counting resumes.
    pub seq_resets: u64,
}

/// Incremental decoder for the frame stream of any number of devices.
#[derive(Debug, Clone)]
pub struct Decoder {
    block: Vec<u8>,
    frame: Vec<u8>,
    /// Set while skipping an over-long run of non-zero bytes up to the next delimiter.
    overflowed: bool,
    last_seq: [Option<u16>; 256],
    stats: DecoderStats,
}

impl Default for Decoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Decoder {
    /// A decoder that has seen nothing yet.
    pub fn new() -> Self {
        Self {
            block: Vec::with_capacity(MAX_BLOCK_LEN),
            frame: Vec::with_capacity(MAX_BLOCK_LEN),
            overflowed: false,
            last_seq: [None; 256],
            stats: DecoderStats::default(),
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> DecoderStats {
        self.stats
    }

    /// Feeds a chunk of bytes; frames may be split across calls at any byte. Events are
    /// passed to `on_event` in stream order.
    pub fn push(&mut self, bytes: &[u8], mut on_event: impl FnMut(Event)) {
        for &byte in bytes {
            if byte == DELIMITER {
                self.end_block(&mut on_event);
            } else if self.overflowed {
                self.stats.bytes_discarded += 1;
            } else if self.block.len() == MAX_BLOCK_LEN {
                self.stats.bytes_discarded += self.block.len() as u64 + 1;
                self.stats.malformed += 1;
                self.block.clear();
                self.overflowed = true;
            } else {
                self.block.push(byte);
            }
        }
    }

    fn end_block(&mut self, on_event: &mut impl FnMut(Event)) {
        if self.overflowed {
            self.overflowed = false;
            self.stats.bytes_discarded += 1;
            return;
        }
        if self.block.is_empty() {
            // Two delimiters in a row: harmless, senders may use one to flush the line.
            return;
        }
        let result = cobs::decode(&self.block, &mut self.frame)
            .map_err(|_| FrameError::Malformed)
            .and_then(|()| parse(&self.frame));
        match result {
            Ok(msg) => {
                self.stats.frames_ok += 1;
                self.track_sequence(&msg, on_event);
                on_event(Event::Message(msg));
            }
            Err(err) => {
                match err {
                    FrameError::BadCrc => self.stats.crc_errors += 1,
                    FrameError::Malformed => self.stats.malformed += 1,
                }
                self.stats.bytes_discarded += self.block.len() as u64 + 1;
            }
        }
        self.block.clear();
    }

    fn track_sequence(&mut self, msg: &Message, on_event: &mut impl FnMut(Event)) {
        match *msg {
            Message::Sample(s) => {
                let slot = &mut self.last_seq[usize::from(s.device_id)];
                if let Some(last) = *slot {
                    let expected_seq = last.wrapping_add(1);
                    let jump = s.seq.wrapping_sub(expected_seq);
                    if jump >= SEQ_RESET_THRESHOLD {
                        self.stats.seq_resets += 1;
                    } else if jump > 0 {
                        self.stats.gaps += 1;
                        self.stats.samples_missing += u64::from(jump);
                        on_event(Event::Gap {
                            device_id: s.device_id,
                            expected_seq,
                            got_seq: s.seq,
                            missing: u32::from(jump),
                        });
                    }
                }
                *slot = Some(s.seq);
            }
            // The firmware sends Info at start-up: its next sample may start a new count.
            Message::Info(i) => self.last_seq[usize::from(i.device_id)] = None,
            Message::Status(_) | Message::Command(_) | Message::Mark(_) => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::{encode, Info, ProfileId, Sample, SAMPLE_WIRE_LEN};
    use super::*;
    use proptest::prelude::*;

    fn sample(seq: u16) -> Message {
        Message::Sample(Sample {
            device_id: 0,
            seq,
            t_us: u32::from(seq) * 1000,
            raw: [512, 500, 620, 381, 382, 383],
        })
    }

    fn wire(msgs: &[Message]) -> Vec<u8> {
        let mut out = Vec::new();
        for m in msgs {
            encode(m, &mut out);
        }
        out
    }

    fn decode_all(bytes: &[u8]) -> (Vec<Event>, DecoderStats) {
        let mut d = Decoder::new();
        let mut events = Vec::new();
        d.push(bytes, |e| events.push(e));
        (events, d.stats())
    }

    fn seqs(events: &[Event]) -> Vec<u16> {
        events
            .iter()
            .filter_map(|e| match e {
                Event::Message(Message::Sample(s)) => Some(s.seq),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn a_bit_flip_loses_that_frame_only() {
        let mut bytes = wire(&[sample(0), sample(1), sample(2)]);
        bytes[SAMPLE_WIRE_LEN + 7] ^= 0x10; // inside frame 1
        let (events, stats) = decode_all(&bytes);
        assert_eq!(seqs(&events), [0, 2]);
        assert_eq!(stats.crc_errors, 1);
        assert_eq!(stats.frames_ok, 2);
        assert_eq!(stats.bytes_discarded, SAMPLE_WIRE_LEN as u64);
        assert!(matches!(
            events[1],
            Event::Gap {
                expected_seq: 1,
                got_seq: 2,
                missing: 1,
                ..
            }
        ));
    }

    #[test]
    fn a_flipped_delimiter_is_recovered_at_the_next_frame() {
        let mut bytes = wire(&[sample(0), sample(1), sample(2), sample(3)]);
        // Turning a delimiter into data merges two frames into one bad block.
        bytes[SAMPLE_WIRE_LEN - 1] = 0x42;
        let (events, stats) = decode_all(&bytes);
        assert_eq!(seqs(&events), [2, 3]);
        assert_eq!(stats.crc_errors + stats.malformed, 1);
    }

    #[test]
    fn a_torn_frame_is_dropped_and_the_next_one_decodes() {
        let full = wire(&[sample(0), sample(1)]);
        // The reader joined mid-frame: the first 10 bytes never arrived.
        let (events, stats) = decode_all(&full[10..]);
        assert_eq!(seqs(&events), [1]);
        assert_eq!(stats.frames_ok, 1);
        assert_eq!(stats.crc_errors + stats.malformed, 1);
        // A frame cut short by an unplug, followed by a fresh frame.
        let mut bytes = full[..12].to_vec();
        bytes.push(0);
        bytes.extend(wire(&[sample(2)]));
        let (events, _) = decode_all(&bytes);
        assert_eq!(seqs(&events), [2]);
    }

    #[test]
    fn garbage_between_frames_is_counted_and_skipped() {
        let mut bytes = wire(&[sample(0)]);
        bytes.extend_from_slice(b"hello from the bootloader\r\n\0");
        bytes.extend(std::iter::repeat_n(0xAB, 1000)); // longer than any block
        bytes.push(0);
        bytes.extend(wire(&[sample(1)]));
        let (events, stats) = decode_all(&bytes);
        assert_eq!(seqs(&events), [0, 1]);
        assert_eq!(stats.malformed, 2);
        assert_eq!(stats.bytes_discarded, 28 + 1001);
        assert_eq!(stats.gaps, 0);
    }

    #[test]
    fn sequence_gaps_are_reported_with_their_size_and_wrap() {
        let (events, stats) =
            decode_all(&wire(&[sample(65534), sample(65535), sample(0), sample(5)]));
        assert_eq!(seqs(&events), [65534, 65535, 0, 5]);
        assert_eq!(stats.gaps, 1);
        assert_eq!(stats.samples_missing, 4);
        // A restart (info, then seq 0) is no gap.
        let info = Message::Info(Info {
            device_id: 0,
            firmware_version: [0, 1, 0],
            profile: ProfileId::SeedAnalog,
            sample_rate_hz: 1000,
            adc_ref_mv: 3300,
            adc_bits: 10,
            oversampling: 1,
        });
        let (_, stats) = decode_all(&wire(&[sample(900), info, sample(0)]));
        assert_eq!(stats.gaps, 0);
        assert_eq!(stats.seq_resets, 0);
        // A silent restart counts as a reset, not as 60000 lost samples.
        let (_, stats) = decode_all(&wire(&[sample(900), sample(3)]));
        assert_eq!((stats.gaps, stats.seq_resets), (0, 1));
    }

    #[test]
    fn devices_are_tracked_separately() {
        let mut msgs = Vec::new();
        for seq in 0..10u16 {
            for device_id in 0..2 {
                msgs.push(Message::Sample(Sample {
                    device_id,
                    seq,
                    t_us: 0,
                    raw: [0; 6],
                }));
            }
        }
        let (_, stats) = decode_all(&wire(&msgs));
        assert_eq!(stats.frames_ok, 20);
        assert_eq!(stats.gaps, 0);
    }

    fn arb_message() -> impl Strategy<Value = Message> {
        prop_oneof![
            (any::<u8>(), any::<u16>(), any::<u32>(), any::<[i16; 6]>()).prop_map(
                |(device_id, seq, t_us, raw)| Message::Sample(Sample {
                    device_id,
                    seq,
                    t_us,
                    raw
                })
            ),
            (
                any::<u8>(),
                any::<[u8; 3]>(),
                0u8..3,
                any::<u16>(),
                any::<u16>(),
                any::<u8>(),
                any::<u8>()
            )
                .prop_map(|(device_id, fw, p, rate, aref, bits, os)| Message::Info(
                    Info {
                        device_id,
                        firmware_version: fw,
                        profile: ProfileId::from_code(p),
                        sample_rate_hz: rate,
                        adc_ref_mv: aref,
                        adc_bits: bits,
                        oversampling: os,
                    }
                )),
            (any::<u8>(), any::<u32>(), any::<bool>()).prop_map(
                |(device_id, overruns, streaming)| Message::Status(super::super::Status {
                    device_id,
                    overruns,
                    streaming
                })
            ),
        ]
    }

    proptest! {
        #[test]
        fn random_frames_roundtrip_through_any_chunking(
            msgs in proptest::collection::vec(arb_message(), 1..40),
            cuts in proptest::collection::vec(any::<usize>(), 0..8),
        ) {
            let bytes = wire(&msgs);
            let mut cuts: Vec<usize> = cuts.into_iter().map(|c| c % (bytes.len() + 1)).collect();
            cuts.sort_unstable();
            let mut d = Decoder::new();
            let mut got = Vec::new();
            let mut start = 0;
            for cut in cuts.into_iter().chain([bytes.len()]) {
                d.push(&bytes[start..cut], |e| if let Event::Message(m) = e { got.push(m) });
                start = cut;
            }
            prop_assert_eq!(got, msgs);
            prop_assert_eq!(d.stats().crc_errors + d.stats().malformed, 0);
        }

        #[test]
        fn any_single_corruption_costs_at_most_two_frames(
            n in 3usize..20,
            pos_frac in 0.0f64..1.0,
            flip in 1u8..=255,
        ) {
            let msgs: Vec<Message> = (0..n as u16).map(sample).collect();
            let mut bytes = wire(&msgs);
            let pos = ((bytes.len() - 1) as f64 * pos_frac) as usize;
            bytes[pos] ^= flip;
            let (events, stats) = decode_all(&bytes);
            let got = seqs(&events);
            // A flip damages its own frame, or (if it creates/removes a delimiter) two.
            prop_assert!(got.len() + 2 >= n, "lost {} of {}", n - got.len(), n);
            // Nothing corrupt gets through: every decoded sample is one that was sent.
            for s in &got {
                prop_assert!(usize::from(*s) < n);
            }
            prop_assert!(stats.crc_errors + stats.malformed >= 1 || got.len() == n);
        }
    }
}
