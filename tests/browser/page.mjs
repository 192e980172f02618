// Helpers for driving the LapTrace page: TAP-style checks, the status line's data
// attributes, and pixel comparison of screenshots (decoded by the browser itself).

export function tap() {
  const counts = { passed: 0, failed: 0 };
  async function check(name, fn) {
    try {
      await fn();
      counts.passed += 1;
      console.log(`ok - ${name}`);
    } catch (err) {
      counts.failed += 1;
      console.log(`not ok - ${name}\n  ${String((err && err.stack) || err).replace(/\n/g, '\n  ')}`);
    }
  }
  return { check, counts };
}

export function assert(cond, msg) {
  if (!cond) throw new Error(msg);
}

export const status = (page) => page.evaluate(() => {
  const el = document.getElementById('status');
  return el && { ...el.dataset, text: el.textContent };
});

export async function waitForStatus(page, pred, what, timeoutMs = 20000) {
  const t0 = Date.now();
  let last;
  while (Date.now() - t0 < timeoutMs) {
    last = await status(page);
    if (last && pred(last)) return last;
    await page.waitForTimeout(50);
  }
  throw new Error(`timed out waiting for ${what}; status was ${JSON.stringify(last)}`);
}

/// Waits until the canvas has rendered `n` frames; on a timeout the error says how many it had
/// and what the status line said, so a slow machine is told from a stalled render loop.
export async function waitForFrames(page, n, timeoutMs = 20000) {
  const frames = () => page.evaluate(() => Number(document.getElementById('view')?.dataset.framesRendered || 0));
  try {
    await page.waitForFunction((n) => {
      const c = document.getElementById('view');
      return c && Number(c.dataset.framesRendered || 0) >= n;
    }, n, { timeout: timeoutMs });
  } catch (err) {
    throw new Error(`${n} frames not rendered in ${timeoutMs} ms: ${await frames().catch(() => '?')} so far; `
      + `status ${JSON.stringify(await status(page).catch(() => null))}`);
  }
}

/// Time a freshly opened page may take to fetch and compile the wasm module and draw its
/// first frames. CI shares two cores with the bridge, Chromium's other pages and SwiftShader,
/// and a page's start there has been seen to take well over the 20 s of a steady-state wait.
export const PAGE_START_MS = 90000;

/// A new page of `context` at `url`, brought to the front (a page behind another gets its
/// animation frames throttled) and waited on until it has rendered `frames` frames.
export async function openPage(context, url, frames = 5) {
  const p = await context.newPage();
  await p.bringToFront();
  await p.goto(url);
  await waitForFrames(p, frames, PAGE_START_MS);
  return p;
}

/// Hides everything drawn over the canvas, so a canvas screenshot shows the scene alone.
export async function hideOverlays(page) {
  await page.addStyleTag({
    content: 'header, footer, #notice, #labels, #panel { visibility: hidden !important; }',
  });
}

/// Colours of the two devices' paths at their newest (`web/src/instrument/colours.rs`,
/// `DEVICE_RAMPS`): a pixel counts for a device when it is near its hue, bright enough to be the path and not
/// the grid, and not the red X or blue Z axis (geometry.rs `AXIS_*`: greener, bluer).
export const DEVICE_HUE = [
  ([r, g, b]) => r > 170 && r - b > 90 && g > 100 && g < r - 30,          // orange
  ([r, g, b]) => b > 170 && b - r > 90 && g > 90 && b - g < 85,           // blue
];

/// The expert's path in a replay's comparison (compare.rs `expert_colour`): ivory, warm
/// unlike the neutral markers, ports and grid, and far less saturated than the orange path.
export const EXPERT_IVORY = ([r, g, b]) => r > 150 && r - b >= 30 && r - b < 90
  && g <= r && g > r - 30;

/// A PNG (base64) decoded by the browser into its ImageData; run inside the page, so it is
/// handed over as source text.
const decodePng = async (b64) => {
  const img = new Image();
  img.src = `data:image/png;base64,${b64}`;
  await img.decode();
  const c = new OffscreenCanvas(img.width, img.height);
  const ctx = c.getContext('2d');
  ctx.drawImage(img, 0, 0);
  return ctx.getImageData(0, 0, img.width, img.height);
};

/// Pixels of a PNG screenshot that pass each of `tests` (functions of `[r, g, b]`), counted
/// per vertical band: `bands` equal strips left to right, `result[band][test]`.
export async function colourPixels(page, png, tests, bands = 1) {
  return page.evaluate(async ([decodeSrc, b64, sources, bands]) => {
    const [decode, ...fns] = [decodeSrc, ...sources].map((t) => new Function(`return ${t}`)());
    const { width, data: d } = await decode(b64);
    const n = Array.from({ length: bands }, () => fns.map(() => 0));
    for (let i = 0; i < d.length; i += 4) {
      const x = (i / 4) % width;
      const band = Math.min(bands - 1, Math.floor((x * bands) / width));
      const px = [d[i], d[i + 1], d[i + 2]];
      fns.forEach((f, k) => { if (f(px)) n[band][k] += 1; });
    }
    return n;
  }, [String(decodePng), png.toString('base64'), tests.map(String), bands]);
}

/// Counts pixels that differ by more than `tol` (any channel) between two PNG screenshots.
export async function differingPixels(page, pngA, pngB, tol = 24) {
  return page.evaluate(async ([decodeSrc, a, b, tol]) => {
    const decode = new Function(`return ${decodeSrc}`)();
    const [ia, ib] = [await decode(a), await decode(b)];
    if (ia.width !== ib.width || ia.height !== ib.height) return -1;
    let n = 0;
    for (let i = 0; i < ia.data.length; i += 4) {
      for (let k = 0; k < 3; k += 1) {
        if (Math.abs(ia.data[i + k] - ib.data[i + k]) > tol) { n += 1; break; }
      }
    }
    return n;
  }, [String(decodePng), pngA.toString('base64'), pngB.toString('base64'), tol]);
}
