// The live tracker as wasm in headless Chromium: throughput, and the checksum of its poses
// against the native build's on the same simulated input (web/src/bench.rs).
//
// The built app (web/dist/pkg) is served from a made-up origin by playwright's request
// routing, so no bridge is needed; the page is blank (the app's own start-up finds no canvas
// and stops, which is logged and harmless).
//
// Environment:
//   LAPTRACE_NATIVE_BENCH  the native result, the JSON line of
//                          `cargo run -p laptrace-web --example bench -- N RUNS`: its checksum
//                          must equal ours, and its samples/s is the ratio's denominator
//   BENCH_SAMPLES, BENCH_RUNS  what to run [default: the native result's samples, 5 runs]
//   LAPTRACE_PKG_DIR       the wasm-bindgen output [default: web/dist/pkg]
//   BENCH_NO_RATIO         set: no ratio line (`cargo xtask bench` prints its own)
// Prints one `wasm-bench {json}` line for `cargo xtask bench`, and TAP lines.
import { readFileSync } from 'node:fs';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';
import { launch } from './chromium.mjs';
import { assert, tap } from './page.mjs';

const PKG = process.env.LAPTRACE_PKG_DIR || join(dirname(fileURLToPath(import.meta.url)), '../../web/dist/pkg');
const ORIGIN = 'http://laptrace-bench.invalid';

const native = process.env.LAPTRACE_NATIVE_BENCH ? JSON.parse(process.env.LAPTRACE_NATIVE_BENCH) : null;
const samples = Number(process.env.BENCH_SAMPLES || (native && native.samples) || 200000);
const runs = Number(process.env.BENCH_RUNS || 5);

const { check, counts } = tap();
const context = await launch('webgl2');
try {
  await context.route(`${ORIGIN}/**`, (route) => {
    const path = new URL(route.request().url()).pathname;
    if (path === '/') {
      return route.fulfill({ contentType: 'text/html', body: '<!doctype html><title>LapTrace bench</title>' });
    }
    const file = { '/pkg/laptrace_web.js': 'text/javascript', '/pkg/laptrace_web_bg.wasm': 'application/wasm' }[path];
    if (!file) return route.fulfill({ status: 404, body: 'not found' });
    return route.fulfill({ contentType: file, body: readFileSync(join(PKG, path.slice('/pkg/'.length))) });
  });
  const page = await context.newPage();
  await page.goto(`${ORIGIN}/`);
  let wasm;
  await check(`wasm: the live tracker runs ${samples} simulated samples (best of ${runs})`, async () => {
    const json = await page.evaluate(async ([n, r]) => {
      const m = await import('/pkg/laptrace_web.js');
      await m.default();
      return m.bench_live_tracker(n, r);
    }, [samples, runs]);
    wasm = JSON.parse(json);
    assert(wasm.samples === samples && wasm.samples_per_s > 0, `result ${json}`);
    console.log(`wasm-bench ${json}`);
  });
  if (native) {
    await check('wasm and native give identical poses in free mode (checksum of every quaternion and position)', async () => {
      assert(wasm, 'no wasm result');
      assert(native.samples === wasm.samples, `native ran ${native.samples} samples, wasm ${wasm.samples}`);
      assert(native.checksum === wasm.checksum, `checksum native ${native.checksum}, wasm ${wasm.checksum}`);
    });
    // Instrument mode too: core takes its transcendental functions from libm (pure Rust), not
    // from the platform, so the same input gives the same bits natively and in wasm.
    await check('wasm and native give identical poses in instrument mode (checksum of every pose)', async () => {
      assert(wasm, 'no wasm result');
      assert(native.instrument_checksum === wasm.instrument_checksum,
        `checksum native ${native.instrument_checksum}, wasm ${wasm.instrument_checksum}`);
    });
    if (wasm && !process.env.BENCH_NO_RATIO) {
      const ratio = wasm.samples_per_s / native.samples_per_s;
      console.log(`# live tracker: wasm in headless Chromium ${(wasm.samples_per_s / 1e6).toFixed(2)} M samples/s, `
        + `native ${(native.samples_per_s / 1e6).toFixed(2)} M samples/s: wasm at ${(100 * ratio).toFixed(0)} % of native`);
    }
  }
} finally {
  await context.close();
}
console.log(`# ${counts.passed} passed, ${counts.failed} failed`);
process.exit(counts.failed === 0 ? 0 : 1);
