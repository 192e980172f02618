//! Building what the tests run: the sketches with Debian's arduino-mk, the simavr harness
//! and the native frame-vector program with gcc/g++, and the bridge with cargo.
//!
//! Everything lands under `target/` or the sketch's own `build-*` folder (git-ignored).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::{Mutex, OnceLock};

use crate::{out_dir, profile_dir_name, target_dir, workspace_root};

/// What the firmware tests need, and the Debian package that brings each.
const FIRMWARE_TOOLS: &[(&str, &str)] = &[
    ("make", "make"),
    ("avr-gcc", "gcc-avr"),
    ("avr-size", "binutils-avr"),
    ("/usr/lib/avr/include/util/crc16.h", "avr-libc"),
    (
        "/usr/share/arduino/hardware/arduino/avr/cores/arduino/Arduino.h",
        "arduino-core-avr",
    ),
    ("/usr/share/arduino/Arduino.mk", "arduino-mk"),
    ("gcc", "gcc"),
    ("g++", "g++"),
    ("pkg-config", "pkg-config"),
    ("/usr/include/simavr/sim_avr.h", "libsimavr-dev"),
    ("/usr/include/libelf.h", "libelf-dev"),
];

/// Fails, naming every missing package at once, unless the firmware toolchain is installed.
pub fn require_firmware_tools() {
    let missing: Vec<(&str, &str)> = FIRMWARE_TOOLS
        .iter()
        .copied()
        .filter(|(thing, _)| !present(thing))
        .collect();
    if missing.is_empty() {
        return;
    }
    let what: Vec<String> = missing
        .iter()
        .map(|(thing, package)| format!("{thing} (package {package})"))
        .collect();
    let mut packages: Vec<&str> = missing.iter().map(|(_, p)| *p).collect();
    packages.dedup();
    panic!(
        "the firmware tests need tools that are not installed: {}.\n\
         Install them with: sudo apt-get install -y {}\n\
         (CI's setup installs them; these tests fail rather than skip without them.)",
        what.join(", "),
        packages.join(" ")
    );
}

fn present(thing: &str) -> bool {
    if thing.starts_with('/') {
        return Path::new(thing).exists();
    }
    std::env::var_os("PATH")
        .map(|paths| std::env::split_paths(&paths).any(|dir| dir.join(thing).is_file()))
        .unwrap_or(false)
}

/// A built sketch.
#[derive(Debug, Clone)]
pub struct Sketch {
    /// The ELF file (what simavr loads).
    pub elf: PathBuf,
    /// Flash used, bytes (`.text + .data`, as avr-size reports it).
    pub flash_bytes: u32,
    /// Static RAM used, bytes (`.data + .bss`); the stack comes out of the rest.
    pub ram_bytes: u32,
}

/// ATmega328P flash available to a sketch under the Uno's 512-byte bootloader.
pub const FLASH_BYTES: u32 = 32_256;
/// ATmega328P SRAM.
pub const RAM_BYTES: u32 = 2048;

/// Builds `firmware/<name>` with arduino-mk, once per process for each setting list.
/// `settings` become make variables (`LAPTRACE_BAUD=1000000`) and pick a build folder of
/// their own, so variants never overwrite each other.
pub fn sketch(name: &str, settings: &[(&str, &str)]) -> Sketch {
    static BUILT: OnceLock<Mutex<HashMap<String, Sketch>>> = OnceLock::new();
    let objdir = std::iter::once("build-uno".to_owned())
        .chain(settings.iter().map(|(k, v)| format!("{k}-{v}")))
        .collect::<Vec<_>>()
        .join("-");
    let key = format!("{name}/{objdir}");
    let mut built = BUILT
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    if let Some(sketch) = built.get(&key) {
        return sketch.clone();
    }
    require_firmware_tools();
    let dir = workspace_root().join("firmware").join(name);
    let mut make = Command::new("make");
    make.arg("-C").arg(&dir).arg(format!("OBJDIR={objdir}"));
    for (k, v) in settings {
        make.arg(format!("{k}={v}"));
    }
    run(&mut make, &format!("building firmware/{name} ({objdir})"));
    let elf = dir.join(&objdir).join(format!("{name}_.elf"));
    assert!(
        elf.is_file(),
        "make succeeded but {} is missing",
        elf.display()
    );
    let (flash_bytes, ram_bytes) = avr_size(&elf);
    let sketch = Sketch {
        elf,
        flash_bytes,
        ram_bytes,
    };
    built.insert(key, sketch.clone());
    sketch
}

/// Flash and RAM use of an ELF, from `avr-size --format=avr`.
fn avr_size(elf: &Path) -> (u32, u32) {
    let out = run(
        Command::new("avr-size")
            .args(["--mcu=atmega328p", "-C", "--format=avr"])
            .arg(elf),
        "avr-size",
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let bytes_after = |label: &str| -> u32 {
        text.lines()
            .find_map(|l| l.trim().strip_prefix(label))
            .and_then(|rest| rest.split_whitespace().next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("no '{label}' line in avr-size output:\n{text}"))
    };
    (bytes_after("Program:"), bytes_after("Data:"))
}

/// Builds `tests/simavr/harness.c` (once per process); returns the program.
pub fn harness() -> PathBuf {
    static BUILT: OnceLock<PathBuf> = OnceLock::new();
    BUILT
        .get_or_init(|| {
            require_firmware_tools();
            let src = workspace_root().join("tests/simavr/harness.c");
            let exe = out_dir("bin").join("harness");
            let flags = run(
                Command::new("pkg-config").args(["--cflags", "--libs", "simavr"]),
                "pkg-config simavr (package libsimavr-dev)",
            );
            let flags = String::from_utf8_lossy(&flags.stdout).into_owned();
            run(
                Command::new("gcc")
                    .args(["-O2", "-Wall", "-Wextra", "-Werror"])
                    .arg(&src)
                    .args(flags.split_whitespace())
                    .args(["-lelf", "-lutil", "-o"])
                    .arg(&exe),
                "building tests/simavr/harness.c",
            );
            exe
        })
        .clone()
}

/// Builds `tests/simavr/frame_vectors.cpp` natively against the firmware's frame header
/// (once per process).
pub fn frame_vectors() -> PathBuf {
    static BUILT: OnceLock<PathBuf> = OnceLock::new();
    BUILT
        .get_or_init(|| {
            require_firmware_tools();
            let root = workspace_root();
            let exe = out_dir("bin").join("frame_vectors");
            run(
                Command::new("g++")
                    .args(["-std=c++11", "-O1", "-Wall", "-Wextra", "-Werror", "-I"])
                    .arg(root.join("firmware/libraries/LapTraceFrame/src"))
                    .arg(root.join("tests/simavr/frame_vectors.cpp"))
                    .arg("-o")
                    .arg(&exe),
                "building tests/simavr/frame_vectors.cpp",
            );
            exe
        })
        .clone()
}

/// The `laptrace` binary of the bridge crate (built once per process), by the cargo that
/// runs these tests, into the same target directory and profile.
///
/// It runs `cargo test --workspace --no-run` rather than `cargo build -p laptrace-bridge`:
/// the bridge alone resolves its dependencies' features differently from the whole
/// workspace, so under `cargo test --workspace` (CI, `cargo xtask test`) a `-p` build
/// rebuilt 27 crates (3.7 min here) and replaced the binary the other tests use, only for
/// the next workspace build to rebuild them again. The same command as the surrounding
/// run is a no-op there; run alone, it builds what CI builds.
pub fn bridge() -> PathBuf {
    static BUILT: OnceLock<PathBuf> = OnceLock::new();
    BUILT
        .get_or_init(|| {
            let profile = profile_dir_name();
            let mut cargo = Command::new(env!("CARGO"));
            cargo
                .current_dir(workspace_root())
                .env("CARGO_TARGET_DIR", target_dir())
                .args(["test", "--workspace", "--no-run"]);
            if profile == "release" {
                cargo.arg("--release");
            }
            run(
                &mut cargo,
                "building the bridge (cargo test --workspace --no-run)",
            );
            let exe = target_dir().join(profile).join("laptrace");
            assert!(
                exe.is_file(),
                "cargo built the workspace but {} is missing",
                exe.display()
            );
            exe
        })
        .clone()
}

/// Runs a command to completion; on failure, panics with what it said.
pub fn run(cmd: &mut Command, what: &str) -> Output {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("{what}: cannot run {:?}: {e}", cmd.get_program()));
    if !out.status.success() {
        let tail = |b: &[u8]| {
            let s = String::from_utf8_lossy(b);
            let lines: Vec<&str> = s.lines().collect();
            lines[lines.len().saturating_sub(40)..].join("\n")
        };
        panic!(
            "{what} failed ({}):\n--- stdout (tail) ---\n{}\n--- stderr (tail) ---\n{}",
            out.status,
            tail(&out.stdout),
            tail(&out.stderr)
        );
    }
    out
}
