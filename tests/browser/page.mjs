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

export async function waitForFrames(page, n, timeoutMs = 20000) {
  await page.waitForFunction((n) => {
    const c = document.getElementById('view');
    return c && Number(c.dataset.framesRendered || 0) >= n;
  }, n, { timeout: timeoutMs });
}

/// Hides everything drawn over the canvas, so a canvas screenshot shows the scene alone.
export async function hideOverlays(page) {
  await page.addStyleTag({
    content: 'header, footer, #notice, #labels, #panel { visibility: hidden !important; }',
  });
}

/// Counts pixels that differ by more than `tol` (any channel) between two PNG screenshots.
export async function differingPixels(page, pngA, pngB, tol = 24) {
  return page.evaluate(async ([a, b, tol]) => {
    const load = async (b64) => {
      const img = new Image();
      img.src = `data:image/png;base64,${b64}`;
      await img.decode();
      const c = new OffscreenCanvas(img.width, img.height);
      const ctx = c.getContext('2d');
      ctx.drawImage(img, 0, 0);
      return ctx.getImageData(0, 0, img.width, img.height);
    };
    const [ia, ib] = [await load(a), await load(b)];
    if (ia.width !== ib.width || ia.height !== ib.height) return -1;
    let n = 0;
    for (let i = 0; i < ia.data.length; i += 4) {
      for (let k = 0; k < 3; k += 1) {
        if (Math.abs(ia.data[i + k] - ib.data[i + k]) > tol) { n += 1; break; }
      }
    }
    return n;
  }, [pngA.toString('base64'), pngB.toString('base64'), tol]);
}
