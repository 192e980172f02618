//! Decoding a captured stream, and the PC's commands, with core's one encoder and decoder.

use laptrace_core::protocol::{
    encode, Command, Decoder, DecoderStats, Event, Info, Message, Sample, Status, DELIMITER,
};

/// Decodes a whole capture.
pub fn decode(bytes: &[u8]) -> (Vec<Event>, DecoderStats) {
    let mut decoder = Decoder::new();
    let mut events = Vec::new();
    decoder.push(bytes, |e| events.push(e));
    (events, decoder.stats())
}

/// The wire bytes of one command.
pub fn command_bytes(command: Command) -> Vec<u8> {
    let mut out = Vec::new();
    encode(&Message::Command(command), &mut out);
    out
}

/// The bytes up to and including the last delimiter: the frames a capture holds whole (the
/// simulation can end in the middle of one).
pub fn complete_frames(bytes: &[u8]) -> &[u8] {
    let end = bytes
        .iter()
        .rposition(|&b| b == DELIMITER)
        .map_or(0, |i| i + 1);
    &bytes[..end]
}

/// Every decoded message encoded again by core, concatenated: equal to the capture, byte
/// for byte, when the firmware's encoder and core's agree.
pub fn reencode(events: &[Event]) -> Vec<u8> {
    let mut out = Vec::new();
    for e in events {
        if let Event::Message(m) = e {
            encode(m, &mut out);
        }
    }
    out
}

/// The samples among `events`.
pub fn samples(events: &[Event]) -> Vec<Sample> {
    events
        .iter()
        .filter_map(|e| match e {
            Event::Message(Message::Sample(s)) => Some(*s),
            _ => None,
        })
        .collect()
}

/// The Info messages among `events`.
pub fn infos(events: &[Event]) -> Vec<Info> {
    events
        .iter()
        .filter_map(|e| match e {
            Event::Message(Message::Info(i)) => Some(*i),
            _ => None,
        })
        .collect()
}

/// The Status messages among `events`.
pub fn statuses(events: &[Event]) -> Vec<Status> {
    events
        .iter()
        .filter_map(|e| match e {
            Event::Message(Message::Status(s)) => Some(*s),
            _ => None,
        })
        .collect()
}

/// Sequence numbers made continuous across 2^16 wraps.
pub fn unwrapped_seqs(samples: &[Sample]) -> Vec<u64> {
    let mut out = Vec::with_capacity(samples.len());
    let mut base = 0u64;
    let mut last: Option<u16> = None;
    for s in samples {
        if let Some(l) = last {
            if s.seq < l {
                base += 1 << 16;
            }
        }
        out.push(base + u64::from(s.seq));
        last = Some(s.seq);
    }
    out
}
