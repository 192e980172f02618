// The live view, end to end: `laptrace serve --simulate` → WebSocket → wasm tracker → wgpu,
// in headless Chromium, once forced to WebGPU and once to WebGL2.
//
// Asserts the status line (2000 ± 100 samples/s: two simulated instruments at 1 kHz each; 0
// frames dropped; the backend asked for),
// that the path is drawn (the canvas differs from the empty scene), and that the page
// reconnects by itself when the bridge restarts. Screenshots go to $SCREENSHOT_DIR.
// Also that the app arrives compressed (the .wasm with `content-encoding: br`, as Chromium
// asks with `Accept-Encoding: gzip, deflate, br`), and prints the time from navigation to
// the first drawn frame (asserted only drawn: a loaded CI machine says nothing of the page).
import { mkdirSync } from 'node:fs';
import { join } from 'node:path';
import { launch } from './chromium.mjs';
import { startBridge } from './bridge.mjs';
import {
  assert, differingPixels, status, tap, waitForFrames, openPage, waitForStatus, PAGE_START_MS,
} from './page.mjs';

const SCREENSHOT_DIR = process.env.SCREENSHOT_DIR || 'screenshots';
mkdirSync(SCREENSHOT_DIR, { recursive: true });

const { check, counts } = tap();

/// `laptrace serve --simulate` streams two instruments (device ids 0 and 1) at 1 kHz each.
const SIM_SPS = 2000;

async function runBackend(backend) {
  const bridge = startBridge(['--simulate']);
  const base = await bridge.url;
  const context = await launch(backend);
  const page = await context.newPage();
  const consoleLines = [];
  page.on('console', (m) => consoleLines.push(`[${m.type()}] ${m.text()}`));
  const wasmResponses = [];
  page.on('response', (r) => {
    if (new URL(r.url()).pathname.endsWith('.wasm')) wasmResponses.push(r);
  });
  // The first drawn frame's time since navigation started (performance.now()'s origin).
  await page.addInitScript(() => {
    new MutationObserver((changes, observer) => {
      if (changes.some((c) => Number(c.target.dataset.framesRendered || 0) >= 1)) {
        window.laptraceFirstFrameMs = performance.now();
        observer.disconnect();
      }
    }).observe(document, { subtree: true, attributes: true, attributeFilter: ['data-frames-rendered'] });
  });
  try {
    await page.goto(`${base}/?backend=${backend}`);

    await check(`${backend}: the wasm module arrives brotli-compressed; first frame drawn`, async () => {
      await waitForFrames(page, 1, PAGE_START_MS);
      assert(wasmResponses.length >= 1, 'no .wasm response seen');
      const wasm = wasmResponses[0];
      const headers = await wasm.allHeaders();
      const sent = (await wasm.request().allHeaders())['accept-encoding'];
      const encoding = headers['content-encoding'];
      const wireBytes = (await wasm.request().sizes()).responseBodySize;
      const firstMs = await page.evaluate(() => window.laptraceFirstFrameMs);
      console.log(`  ${backend}: first frame drawn ${firstMs === undefined ? '?' : firstMs.toFixed(0)} ms after navigation; `
        + `wasm ${wasm.status()} content-encoding ${encoding}, ${wireBytes} bytes on the wire (Accept-Encoding: ${sent})`);
      assert(wasm.status() === 200, `wasm status ${wasm.status()}`);
      assert(encoding === 'br', `wasm content-encoding ${encoding} (Accept-Encoding: ${sent})`);
      assert(headers.etag && headers.vary === 'Accept-Encoding', `wasm ETag ${headers.etag}, Vary ${headers.vary}`);
      assert(typeof firstMs === 'number' && firstMs > 0, `first frame time ${firstMs}`);
    });

    await check(`${backend}: status line reports ${SIM_SPS} ± 5 % samples/s, 0 dropped, backend ${backend}`, async () => {
      await waitForStatus(page, (s) => s.connected === 'true', 'connected');
      // Let the meter fill a whole window after ≥ 2 s of data.
      await page.waitForTimeout(3000);
      const s = await status(page);
      const sps = Number(s.sps);
      assert(Math.abs(sps - SIM_SPS) <= SIM_SPS * 0.05, `samples/s ${sps} (status: ${s.text})`);
      assert(s.dropped === '0', `frames dropped ${s.dropped} (status: ${s.text})`);
      assert(s.backend === backend, `backend ${s.backend}, asked for ${backend}`);
      assert(s.text.includes(backend === 'webgpu' ? 'WebGPU' : 'WebGL2'), `status text names the backend: ${s.text}`);
    });

    await check(`${backend}: the path is drawn (canvas differs from the empty scene)`, async () => {
      await waitForFrames(page, 30);
      await page.locator('#view').screenshot({ path: join(SCREENSHOT_DIR, `live-${backend}.png`) });
      // Same fixed camera for both (no auto-framing), so only the path and its marker differ.
      const shot = async (query, name) => {
        const p = await openPage(context, `${base}/?backend=${backend}&autoframe=0${query}`, 10);
        if (!query) {
          await waitForStatus(p, (s) => s.connected === 'true', 'connected (fixed camera)');
          await p.waitForTimeout(2500);
        }
        const s = await status(p);
        assert(s.backend === backend, `${name}: backend ${s.backend}`);
        const png = await p.locator('#view').screenshot({ path: join(SCREENSHOT_DIR, `${name}-${backend}.png`) });
        await p.close();
        return png;
      };
      const emptyPng = await shot('&connect=0', 'empty');
      const livePng = await shot('', 'live-fixed-camera');
      const changed = await differingPixels(page, livePng, emptyPng);
      console.log(`  ${backend}: ${changed} pixels differ from the empty scene (fixed camera)`);
      assert(changed > 300, `only ${changed} pixels differ from the empty scene: no path drawn?`);
    });

    await check(`${backend}: reconnects by itself when the bridge restarts`, async () => {
      const port = new URL(base).port;
      bridge.child.kill('SIGTERM');
      await waitForStatus(page, (s) => s.connected === 'false', 'disconnected after the bridge stopped', 10000);
      const again = startBridge(['--simulate'], `127.0.0.1:${port}`);
      try {
        await again.url;
        await waitForStatus(page, (s) => s.connected === 'true', 'reconnected', 10000);
        await page.waitForTimeout(1500);
        const s = await status(page);
        assert(Number(s.sps) > 500, `samples flowing again after reconnect: ${s.text}`);
      } finally {
        again.child.kill('SIGTERM');
      }
    });
  } finally {
    if (counts.failed) console.log(consoleLines.slice(-30).join('\n'));
    await context.close();
    bridge.child.kill('SIGTERM');
  }
}

for (const backend of ['webgpu', 'webgl2']) {
  await runBackend(backend);
}
console.log(`\nbrowser tests: ${counts.passed} passed, ${counts.failed} failed`);
process.exit(counts.failed ? 1 : 0);
