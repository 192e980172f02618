//! Reading a recording a chunk at a time: an hour of two instruments is ~180 MB, never held
//! whole. The session's close, start-up recovery and the JSON export read through here.

use std::io::{self, Read};

use laptrace_core::summary::{SessionSummary, Summarizer};

/// Bytes read at a time.
pub const CHUNK_BYTES: usize = 64 * 1024;

/// Reads `raw` to its end, [`CHUNK_BYTES`] at a time, handing each chunk to `each` in order
/// (reads cut short by a signal are tried again); the number of bytes read.
pub fn for_each_chunk(mut raw: impl Read, mut each: impl FnMut(&[u8])) -> io::Result<u64> {
    let (mut len, mut chunk) = (0u64, vec![0u8; CHUNK_BYTES]);
    loop {
        match raw.read(&mut chunk) {
            Ok(0) => return Ok(len),
            Ok(n) => {
                len += n as u64;
                each(&chunk[..n]);
            }
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
}

/// The length and summary of the recording `raw`, read by [`for_each_chunk`]; each chunk is
/// also handed to `each`, for a reader that wants more from the same pass.
pub fn summarize_chunks(
    raw: impl Read,
    mut each: impl FnMut(&[u8]),
) -> io::Result<(u64, SessionSummary)> {
    let mut summarizer = Summarizer::new();
    let len = for_each_chunk(raw, |chunk| {
        summarizer.push(chunk);
        each(chunk);
    })?;
    Ok((len, summarizer.finish()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use laptrace_core::sim::{SimConfig, Simulator};
    use laptrace_core::summary::summarize;

    /// A reader that hands out at most 1000 bytes a call and is interrupted every other call.
    struct Choppy<'a> {
        bytes: &'a [u8],
        interrupt: bool,
    }

    impl Read for Choppy<'_> {
        fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
            self.interrupt = !self.interrupt;
            if self.interrupt {
                return Err(io::ErrorKind::Interrupted.into());
            }
            let n = buf.len().min(1000).min(self.bytes.len());
            buf[..n].copy_from_slice(&self.bytes[..n]);
            self.bytes = &self.bytes[n..];
            Ok(n)
        }
    }

    #[test]
    fn chunks_give_the_whole_summary_and_every_byte_in_order() {
        let mut raw = Vec::new();
        Simulator::new(SimConfig::default()).encode_periods(6000, None, &mut raw);
        assert!(raw.len() > 2 * CHUNK_BYTES, "{}", raw.len());
        let mut seen = Vec::new();
        let (len, summary) =
            summarize_chunks(raw.as_slice(), |c| seen.extend_from_slice(c)).unwrap();
        assert_eq!((len, summary), (raw.len() as u64, summarize(&raw)));
        assert_eq!(seen, raw);
        let choppy = Choppy {
            bytes: &raw,
            interrupt: false,
        };
        assert_eq!(
            summarize_chunks(choppy, |_| {}).unwrap(),
            (len, summarize(&raw))
        );
    }
}
