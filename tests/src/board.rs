//! The simulated board: `tests/simavr/harness` running a firmware ELF, and a link to its pty.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use laptrace_core::protocol::{self, Decoder, Event};

/// How the harness runs.
#[derive(Debug, Clone)]
pub struct HarnessOptions {
    /// Per-period ADC voltages (see `harness.c`); `None`: every input at 1650 mV.
    pub voltages: Option<PathBuf>,
    /// Simulated seconds to run.
    pub seconds: f64,
    /// AREF of the simulated board, millivolts.
    pub aref_mv: u16,
    /// MPU-6050 models on the I²C bus (see `harness.c`); an address not listed answers nothing.
    pub mpus: Vec<MpuOptions>,
}

impl Default for HarnessOptions {
    fn default() -> Self {
        Self {
            voltages: None,
            seconds: 10.0,
            aref_mv: 3300,
            mpus: Vec::new(),
        }
    }
}

/// One MPU-6050 model on the simulated board's I²C bus.
#[derive(Debug, Clone)]
pub struct MpuOptions {
    /// 7-bit address: 0x68 (AD0 low) or 0x69 (AD0 high).
    pub address: u8,
    /// Counts file (`crate::mpu::write_counts_file`); `None`: 1 g on z, no rotation.
    pub counts: Option<PathBuf>,
    /// From this simulated second on it answers nothing, as if unplugged; `None`: never.
    pub silent_from_s: Option<f64>,
    /// What its WHO_AM_I reads (a register-compatible part or a clone); `None`: the
    /// MPU-6050's 0x68.
    pub who_am_i: Option<u8>,
}

/// What the harness said when its simulated time was over.
#[derive(Debug, Clone, Default)]
pub struct Done {
    /// Simulated seconds run.
    pub seconds: f64,
    /// Bytes the firmware sent.
    pub tx_bytes: u64,
    /// Bytes delivered into the simulated UART.
    pub rx_bytes: u64,
    /// ADC conversions answered.
    pub adc_conversions: u64,
    /// Conversions that came after the last voltage row (answered with it).
    pub rows_past_end: u64,
    /// Conversions of a voltage above AREF.
    pub clipped: u64,
    /// Every `key=value` of the line, including the MPU models' `mpuXX_*` counters.
    pub fields: BTreeMap<String, String>,
}

impl Done {
    fn parse(line: &str) -> Self {
        let mut done = Done::default();
        for field in line.split_whitespace().skip(1) {
            let Some((key, value)) = field.split_once('=') else {
                continue;
            };
            done.fields.insert(key.to_owned(), value.to_owned());
            let int = || value.parse::<u64>().unwrap_or(0);
            match key {
                "seconds" => done.seconds = value.parse().unwrap_or(0.0),
                "tx_bytes" => done.tx_bytes = int(),
                "rx_bytes" => done.rx_bytes = int(),
                "adc_conversions" => done.adc_conversions = int(),
                "rows_past_end" => done.rows_past_end = int(),
                "clipped" => done.clipped = int(),
                "state" => assert_eq!(value, "running", "the firmware stopped: {line}"),
                _ => {}
            }
        }
        done
    }

    /// An integer counter of the MPU model at `address` (`mpu68_bursts` is `mpu(0x68,
    /// "bursts")`); panics if the harness did not report it.
    pub fn mpu(&self, address: u8, key: &str) -> u64 {
        let name = format!("mpu{address:02x}_{key}");
        self.fields
            .get(&name)
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("the harness reported no integer {name}: {:?}", self.fields))
    }

    /// A decimal field of the MPU model at `address`, as [`Done::mpu`].
    pub fn mpu_f64(&self, address: u8, key: &str) -> f64 {
        let name = format!("mpu{address:02x}_{key}");
        self.fields
            .get(&name)
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("the harness reported no number {name}: {:?}", self.fields))
    }
}

/// A running harness. It waits for [`Harness::go`] before the firmware starts, so whoever
/// reads the pty can open it first; dropping it kills the process.
#[derive(Debug)]
pub struct Harness {
    child: Child,
    stdin: Option<ChildStdin>,
    lines: Receiver<String>,
    pty: PathBuf,
}

impl Harness {
    /// Starts `harness` on `elf` and waits for its pty.
    pub fn start(harness: &Path, elf: &Path, options: &HarnessOptions) -> Self {
        let mut cmd = Command::new(harness);
        cmd.arg(elf)
            .arg("--wait")
            .arg("--seconds")
            .arg(options.seconds.to_string())
            .arg("--aref-mv")
            .arg(options.aref_mv.to_string())
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        if let Some(v) = &options.voltages {
            cmd.arg("--voltages").arg(v);
        }
        for mpu in &options.mpus {
            let mut spec = std::ffi::OsString::from(format!("{:#04x}", mpu.address));
            if let Some(counts) = &mpu.counts {
                spec.push("=");
                spec.push(counts);
            }
            cmd.arg("--mpu").arg(spec);
            if let Some(s) = mpu.silent_from_s {
                cmd.arg("--mpu-silent-from")
                    .arg(format!("{:#04x}:{s}", mpu.address));
            }
            if let Some(id) = mpu.who_am_i {
                cmd.arg("--mpu-who-am-i")
                    .arg(format!("{:#04x}:{id:#04x}", mpu.address));
            }
        }
        let mut child = cmd
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {}: {e}", harness.display()));
        let stdin = child.stdin.take();
        let stdout = child.stdout.take().expect("piped stdout");
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let mut harness = Self {
            child,
            stdin,
            lines,
            pty: PathBuf::new(),
        };
        let line = harness
            .next_line_starting("pty ", Duration::from_secs(20))
            .unwrap_or_else(|| panic!("the harness printed no pty path for {}", elf.display()));
        harness.pty = PathBuf::from(line.trim_start_matches("pty ").trim());
        harness
    }

    /// The pty the firmware's UART is connected to.
    pub fn pty(&self) -> &Path {
        &self.pty
    }

    /// Starts the firmware.
    pub fn go(&mut self) {
        let stdin = self.stdin.as_mut().expect("go() before finish()");
        stdin
            .write_all(b"go\n")
            .and_then(|()| stdin.flush())
            .expect("telling the harness to go");
    }

    /// The end-of-run report, if the simulated time is over.
    pub fn try_done(&self) -> Option<Done> {
        self.next_line_starting("done ", Duration::ZERO)
            .map(|l| Done::parse(&l))
    }

    /// Waits for the end-of-run report.
    pub fn wait_done(&self, timeout: Duration) -> Done {
        let line = self
            .next_line_starting("done ", timeout)
            .unwrap_or_else(|| panic!("the harness did not finish within {timeout:?}"));
        Done::parse(&line)
    }

    /// Lets the harness close the pty and exit; call once the pty has been drained.
    pub fn finish(mut self) {
        drop(self.stdin.take());
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            match self.child.try_wait() {
                Ok(Some(status)) => {
                    assert!(status.success(), "the harness exited with {status}");
                    return;
                }
                Ok(None) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(20));
                }
                _ => panic!("the harness did not exit after its stdin closed"),
            }
        }
    }

    fn next_line_starting(&self, prefix: &str, timeout: Duration) -> Option<String> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) if line.starts_with(prefix) => return Some(line),
                Ok(_) => continue, // simavr's own "Loaded ..." lines
                Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => return None,
            }
        }
    }
}

impl Drop for Harness {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// The PC's end of the pty: sends commands, collects and decodes what the firmware sends.
#[derive(Debug)]
pub struct PtyLink {
    writer: File,
    chunks: Receiver<Vec<u8>>,
    decoder: Decoder,
    /// Every byte received, as received.
    pub bytes: Vec<u8>,
    /// Every decoded event, in stream order.
    pub events: Vec<Event>,
}

impl PtyLink {
    /// Opens the pty (already in raw mode: the harness set it).
    pub fn open(pty: &Path) -> Self {
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_NOCTTY)
            .open(pty)
            .unwrap_or_else(|e| panic!("opening {}: {e}", pty.display()));
        let mut reader = file.try_clone().expect("cloning the pty handle");
        let (tx, chunks) = mpsc::channel();
        std::thread::spawn(move || {
            let mut buf = vec![0u8; 4096];
            // Ends with EIO when the harness closes the pty.
            while let Ok(n @ 1..) = reader.read(&mut buf) {
                if tx.send(buf[..n].to_vec()).is_err() {
                    break;
                }
            }
        });
        Self {
            writer: file,
            chunks,
            decoder: Decoder::new(),
            bytes: Vec::new(),
            events: Vec::new(),
        }
    }

    /// Sends one command frame.
    pub fn send(&mut self, command: protocol::Command) {
        self.send_raw(&crate::wire::command_bytes(command));
    }

    /// Sends arbitrary bytes (to test what the firmware rejects).
    pub fn send_raw(&mut self, bytes: &[u8]) {
        self.writer
            .write_all(bytes)
            .and_then(|()| self.writer.flush())
            .expect("writing to the pty");
    }

    /// Receives for up to `timeout`; returns whether anything came.
    pub fn pump(&mut self, timeout: Duration) -> bool {
        match self.chunks.recv_timeout(timeout) {
            Ok(chunk) => {
                self.take(&chunk);
                while let Ok(more) = self.chunks.try_recv() {
                    self.take(&more);
                }
                true
            }
            Err(_) => false,
        }
    }

    /// Receives until an event after index `from` satisfies `pred`; returns its index.
    pub fn wait_for(
        &mut self,
        from: usize,
        timeout: Duration,
        pred: impl Fn(&Event) -> bool,
    ) -> Option<usize> {
        let deadline = Instant::now() + timeout;
        let mut checked = from;
        loop {
            if let Some(i) = self.events[checked..].iter().position(&pred) {
                return Some(checked + i);
            }
            checked = self.events.len();
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return None;
            }
            self.pump(left.min(Duration::from_millis(50)));
        }
    }

    /// Receives until `quiet` passes without a byte (or `timeout` in all).
    pub fn drain(&mut self, quiet: Duration, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline && self.pump(quiet) {}
    }

    fn take(&mut self, chunk: &[u8]) {
        self.bytes.extend_from_slice(chunk);
        let events = &mut self.events;
        self.decoder.push(chunk, |e| events.push(e));
    }

    /// The decoder's counters so far.
    pub fn stats(&self) -> protocol::DecoderStats {
        self.decoder.stats()
    }
}

/// `laptrace serve --port <pty> --listen 127.0.0.1:0`, the real bridge; dropping it kills it.
#[derive(Debug)]
pub struct Bridge {
    child: Child,
    /// Where it serves, `IP:PORT`.
    pub addr: String,
}

impl Bridge {
    /// Starts the bridge on `pty` and waits until it says where it serves.
    pub fn start(exe: &Path, pty: &Path) -> Self {
        Self::start_with(exe, pty, &[])
    }

    /// As [`Bridge::start`], with more arguments to `laptrace serve` (`["--baud", "1000000"]`).
    pub fn start_with(exe: &Path, pty: &Path, args: &[&str]) -> Self {
        let mut child = Command::new(exe)
            .arg("serve")
            .arg("--port")
            .arg(pty)
            .args(["--listen", "127.0.0.1:0"])
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {}: {e}", exe.display()));
        let stdout = child.stdout.take().expect("piped stdout");
        let (tx, addr) = mpsc::channel();
        // Keeps reading its log after the address, so a full pipe never blocks it.
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if let Some(rest) = line.strip_prefix("LapTrace is serving on http://") {
                    let _ = tx.send(rest.trim_end_matches('/').to_owned());
                }
            }
        });
        let addr = addr
            .recv_timeout(Duration::from_secs(30))
            .unwrap_or_else(|_| panic!("laptrace serve did not say where it serves within 30 s"));
        Self { child, addr }
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
