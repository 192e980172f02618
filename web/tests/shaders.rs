//! Every WGSL shader of the app must parse and validate with naga, the compiler wgpu itself
//! uses, so a broken shader fails `cargo test` on any machine, without a GPU or a browser.

use std::path::{Path, PathBuf};

fn wgsl_files(dir: &Path, found: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            wgsl_files(&path, found);
        } else if path.extension().is_some_and(|ext| ext == "wgsl") {
            found.push(path);
        }
    }
}

#[test]
fn every_wgsl_shader_validates() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut shaders = Vec::new();
    wgsl_files(&src, &mut shaders);
    assert!(
        !shaders.is_empty(),
        "no .wgsl files under {}",
        src.display()
    );

    for path in shaders {
        let source = std::fs::read_to_string(&path).unwrap();
        let module = naga::front::wgsl::parse_str(&source).unwrap_or_else(|e| {
            panic!(
                "{}",
                e.emit_to_string_with_path(&source, &path.to_string_lossy())
            )
        });
        // Default capabilities: what WebGPU and WebGL2 guarantee, nothing more.
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::default(),
        )
        .validate(&module)
        .unwrap_or_else(|e| {
            panic!(
                "{}",
                e.emit_to_string_with_path(&source, &path.to_string_lossy())
            )
        });
    }
}

#[test]
fn the_line_shader_has_the_entry_points_the_renderer_names() {
    let source = include_str!("../src/render/lines.wgsl");
    let module = naga::front::wgsl::parse_str(source).unwrap();
    let names: Vec<&str> = module
        .entry_points
        .iter()
        .map(|e| e.name.as_str())
        .collect();
    for expected in ["vs_thin", "fs_grid", "vs_thick", "fs_main"] {
        assert!(names.contains(&expected), "{expected} missing: {names:?}");
    }
}

#[test]
fn the_globals_uniform_is_the_size_the_renderer_writes() {
    // `render::GLOBALS_SIZE_BYTES` (wasm-only code) writes 24 f32: a wrong size would only
    // show up as a GPU validation error in the browser.
    let module = naga::front::wgsl::parse_str(include_str!("../src/render/lines.wgsl")).unwrap();
    let span = module
        .types
        .iter()
        .find_map(|(_, ty)| match (&ty.name, &ty.inner) {
            (Some(name), naga::TypeInner::Struct { span, .. }) if name == "Globals" => Some(*span),
            _ => None,
        })
        .expect("struct Globals");
    assert_eq!(span, 96);
}
