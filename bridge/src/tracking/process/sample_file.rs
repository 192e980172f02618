//! The samples on disk while `laptrace process` works (`OUT.samples.tmp`, f64), so that
//! instrument mode's offline pass holds one segment of them.

use std::ffi::OsString;
use std::fs::File;
use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context as _};
use glam::DVec3;
use laptrace_core::instrument;
use laptrace_core::profile::ImuSample;

/// Bytes of one sample in a [`SampleFile`]: its time, then gyro and accelerometer xyz,
/// f64 little-endian.
const RECORD_BYTES: usize = 7 * 8;

/// A recording's samples and times in a temporary file, in full f64 precision (so what is
/// read back is bit-identical to what was read), for the sweeps of the offline pass
/// without the recording in memory (48 + 8 bytes a sample: 200 MB an hour at 1 kHz, on
/// disk; the page cache may hold it, but that is not the process's memory and the system
/// can drop it).
///
/// The file is `OUT.samples.tmp` beside the output (the output's folder is writable, and
/// a temporary folder may be a RAM disk). It is removed as soon as it is open on Unix (it
/// then vanishes with the process whatever happens), else when this is dropped.
#[derive(Debug)]
pub struct SampleFile {
    file: File,
    path: PathBuf,
    removed: bool,
    writer: Option<BufWriter<File>>,
    len: usize,
    /// Steps between consecutive times, seconds (for [`super::step_summary`]; taken out
    /// once reading is done).
    pub steps_s: Vec<f64>,
    /// The latest time, seconds.
    pub last_time_s: f64,
    /// Bytes of one read, reused.
    bytes: Vec<u8>,
}

impl SampleFile {
    /// An empty file at `path` (replacing one left there).
    pub fn create(path: &Path) -> anyhow::Result<Self> {
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(path)
            .with_context(|| {
                format!(
                    "cannot create {} (the samples, while processing)",
                    path.display()
                )
            })?;
        let removed = cfg!(unix) && std::fs::remove_file(path).is_ok();
        let writer = file
            .try_clone()
            .with_context(|| format!("cannot write {}", path.display()))?;
        Ok(Self {
            file,
            path: path.to_owned(),
            removed,
            writer: Some(BufWriter::with_capacity(1 << 16, writer)),
            len: 0,
            steps_s: Vec::new(),
            last_time_s: f64::NAN,
            bytes: Vec::new(),
        })
    }

    /// Appends a sample.
    pub fn push(&mut self, t_s: f64, s: ImuSample) -> anyhow::Result<()> {
        let w = self.writer.as_mut().ok_or_else(|| {
            anyhow!(
                "internal error: {} is already complete",
                self.path.display()
            )
        })?;
        let mut record = [0u8; RECORD_BYTES];
        let values = [
            t_s,
            s.gyr_rad_s.x,
            s.gyr_rad_s.y,
            s.gyr_rad_s.z,
            s.acc_m_s2.x,
            s.acc_m_s2.y,
            s.acc_m_s2.z,
        ];
        for (chunk, v) in record.chunks_exact_mut(8).zip(values) {
            chunk.copy_from_slice(&v.to_le_bytes());
        }
        w.write_all(&record)
            .with_context(|| format!("cannot write {}", self.path.display()))?;
        if self.len > 0 {
            self.steps_s.push(t_s - self.last_time_s);
        }
        self.last_time_s = t_s;
        self.len += 1;
        Ok(())
    }

    /// Ends the writing: what was pushed can now be read.
    pub fn finish(&mut self) -> anyhow::Result<()> {
        if let Some(w) = self.writer.take() {
            w.into_inner()
                .map_err(|e| e.into_error())
                .with_context(|| format!("cannot write {}", self.path.display()))?;
        }
        Ok(())
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Calls `on_record(t_s, sample)` for the samples of `range`, in order.
    pub fn read_with(
        &mut self,
        range: std::ops::Range<usize>,
        on_record: impl FnMut(f64, ImuSample),
    ) -> anyhow::Result<()> {
        if range.end > self.len || self.writer.is_some() {
            bail!(
                "internal error: samples {range:?} of {} not readable",
                self.len
            );
        }
        read_records(
            &mut self.file,
            &self.path,
            range,
            &mut self.bytes,
            on_record,
        )
    }

    /// A second reader of the times alone, in blocks (the CSV's `time_s` while the offline
    /// pass reads the samples).
    pub fn times_reader(&self) -> anyhow::Result<TimesReader> {
        Ok(TimesReader {
            file: self
                .file
                .try_clone()
                .with_context(|| format!("cannot read {}", self.path.display()))?,
            path: self.path.clone(),
            len: self.len,
            first: 0,
            times_s: Vec::new(),
            bytes: Vec::new(),
        })
    }

    /// Everything, in memory (for the trackers that take a slice).
    pub fn read_all(&mut self) -> anyhow::Result<(Vec<ImuSample>, Vec<f64>)> {
        let (mut samples, mut times_s) =
            (Vec::with_capacity(self.len), Vec::with_capacity(self.len));
        self.read_with(0..self.len, |t, s| {
            times_s.push(t);
            samples.push(s);
        })?;
        Ok((samples, times_s))
    }
}

/// Records `range` of `file`, read in blocks (the range may be a whole recording).
fn read_records(
    file: &mut File,
    path: &Path,
    range: std::ops::Range<usize>,
    bytes: &mut Vec<u8>,
    mut on_record: impl FnMut(f64, ImuSample),
) -> anyhow::Result<()> {
    use std::io::{Seek as _, SeekFrom};
    const BLOCK: usize = 4096;
    let context = || {
        format!(
            "cannot read {} (the samples, while processing)",
            path.display()
        )
    };
    let mut start = range.start;
    while start < range.end {
        let end = (start + BLOCK).min(range.end);
        bytes.resize((end - start) * RECORD_BYTES, 0);
        // Cloned handles share one offset: seek before every read.
        file.seek(SeekFrom::Start((start * RECORD_BYTES) as u64))
            .with_context(context)?;
        file.read_exact(bytes).with_context(context)?;
        for record in bytes.chunks_exact(RECORD_BYTES) {
            let v = |i: usize| {
                let mut b = [0u8; 8];
                b.copy_from_slice(&record[8 * i..8 * i + 8]);
                f64::from_le_bytes(b)
            };
            on_record(
                v(0),
                ImuSample {
                    gyr_rad_s: DVec3::new(v(1), v(2), v(3)),
                    acc_m_s2: DVec3::new(v(4), v(5), v(6)),
                },
            );
        }
        start = end;
    }
    Ok(())
}

/// The times of a [`SampleFile`], read a block at a time.
#[derive(Debug)]
pub struct TimesReader {
    file: File,
    path: PathBuf,
    len: usize,
    /// Index of `times_s[0]`.
    first: usize,
    times_s: Vec<f64>,
    bytes: Vec<u8>,
}

impl TimesReader {
    /// The time of sample `index`, seconds (cheap when the indices come in order).
    pub fn time_of(&mut self, index: usize) -> anyhow::Result<f64> {
        if !(self.first..self.first + self.times_s.len()).contains(&index) {
            if index >= self.len {
                bail!("internal error: the time of sample {index} of {}", self.len);
            }
            self.first = index;
            self.times_s.clear();
            let end = (index + 4096).min(self.len);
            let times_s = &mut self.times_s;
            read_records(
                &mut self.file,
                &self.path,
                index..end,
                &mut self.bytes,
                |t, _| times_s.push(t),
            )?;
        }
        Ok(self.times_s[index - self.first])
    }
}

impl Drop for SampleFile {
    fn drop(&mut self) {
        if !self.removed {
            self.writer = None;
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

impl instrument::SampleSource for SampleFile {
    type Error = anyhow::Error;

    fn len(&self) -> usize {
        self.len
    }

    fn read(
        &mut self,
        range: std::ops::Range<usize>,
        out: &mut Vec<ImuSample>,
    ) -> anyhow::Result<()> {
        out.clear();
        self.read_with(range, |_, s| out.push(s))
    }
}

/// Where `laptrace process` keeps the samples while it works: `OUT.samples.tmp`.
pub fn samples_path(out: &Path) -> PathBuf {
    let mut name: OsString = out.file_name().map(OsString::from).unwrap_or_default();
    name.push(".samples.tmp");
    out.with_file_name(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_file_gives_back_what_was_pushed_and_leaves_nothing() {
        let dir = std::env::temp_dir().join(format!("laptrace-samplefile-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("out.csv.samples.tmp");
        let sample = |i: usize| ImuSample {
            gyr_rad_s: DVec3::new(i as f64 * 0.1, -1.0 / 3.0, 1e-300),
            acc_m_s2: DVec3::new(9.81, i as f64, std::f64::consts::PI),
        };
        let n = 10_000;
        {
            let mut f = SampleFile::create(&path).unwrap();
            for i in 0..n {
                f.push(i as f64 * 1e-3, sample(i)).unwrap();
            }
            f.finish().unwrap();
            assert_eq!(f.len(), n);
            assert_eq!(f.steps_s.len(), n - 1);
            let mut times = f.times_reader().unwrap();
            let mut out = Vec::new();
            use laptrace_core::instrument::SampleSource as _;
            f.read(5000..9000, &mut out).unwrap();
            assert_eq!(out.len(), 4000);
            assert!(out.iter().enumerate().all(|(k, s)| *s == sample(5000 + k)));
            // The times reader seeks for itself, whatever the other handle read last.
            assert_eq!(times.time_of(4097).unwrap(), 4097.0 * 1e-3);
            f.read(0..3, &mut out).unwrap();
            assert_eq!(times.time_of(4098).unwrap(), 4098.0 * 1e-3);
            assert_eq!(out, vec![sample(0), sample(1), sample(2)]);
            assert!(f.read(n - 1..n + 1, &mut out).is_err());
        }
        assert!(!path.exists());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
