// The skill report in headless Chromium: a data dir seeded with two expert sessions and an
// earlier session of the trainee (bridge/examples/seed_sessions.rs: core's simulator,
// written as an older bridge would have left them, so the bridge computes their metrics at
// start-up), then the real `laptrace serve --simulate --data-dir` records the trainee's
// session through its API (~25 s of the simulated two-instrument task from its start:
// initial rest, pivot calibration, peg transfer), and /report/<id> opens.
//
// Asserts that the metric table has rows with numbers and filled expert columns, that the
// speed and depth plots and both path views exist with the closest expert's aligned path
// overlaid, that the progress charts are there, that the CSV/JSON links answer, that a
// share link opens the same report without the other sessions' names or the progress, and
// that the print layout (print media, and page.pdf) hides the controls.
// Then the 3-D replay of the same session compares with the expert: overlaid (the expert's
// path drawn, its cursor at the time the warping pairs match to the trainee's), side by side
// (trainee left, expert right, one camera), off again with `c`, and behind a share link.
// Screenshots: $SCREENSHOT_DIR/report.png, report-print.png, report.pdf, compare-overlay.png,
// compare-side.png.
import { execFileSync } from 'node:child_process';
import { mkdirSync, mkdtempSync, readFileSync, rmSync, statSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { launch } from './chromium.mjs';
import { api, exampleBin, startBridge, stopBridge } from './bridge.mjs';
import { assert, colourPixels, DEVICE_HUE, EXPERT_IVORY, tap, waitForFrames } from './page.mjs';

const SCREENSHOT_DIR = process.env.SCREENSHOT_DIR || 'screenshots';
mkdirSync(SCREENSHOT_DIR, { recursive: true });
const RECORD_S = Number(process.env.REPORT_SESSION_S || 25);
const { check, counts } = tap();
const TRAINEE = 'Test Trainee';
const TASK = 'peg transfer';

/// Seeds `dir` with closed sessions (built on demand, like replay.mjs's long recording).
function seed(dir) {
  const bin = exampleBin('laptrace-bridge', 'seed_sessions', 'SEED_SESSIONS_BIN');
  execFileSync(bin, ['--data-dir', dir, '--task', TASK, '--experts', '2', '--trainee', TRAINEE,
    '--earlier', '1', '--seconds', '30'], { stdio: 'inherit' });
}

const dataDir = mkdtempSync(join(tmpdir(), 'laptrace-report-'));
seed(dataDir);
const bridge = startBridge(['--simulate', '--data-dir', dataDir]);
let context;
try {
  const base = await bridge.url;
  let session;
  let assessment;

  await check(`a ${RECORD_S} s session of the simulator is recorded and its metrics computed at close`, async () => {
    // At once: the simulator starts with the instrument at rest in its port.
    const started = await api(base, 'POST', '/api/sessions', {
      trainee: TRAINEE, task: TASK, notes: 'report test', expert: false,
      devices: [
        { device_id: 0, instrument: 'grasper', hand: 'left', mode: 'instrument', geometry: { sensor_to_tip_m: 0.4 } },
        { device_id: 1, instrument: 'grasper', hand: 'right', mode: 'instrument', geometry: { sensor_to_tip_m: 0.4 } },
      ],
    });
    assert(started.status === 201, `start: ${started.status} ${JSON.stringify(started.json)}`);
    await new Promise((r) => setTimeout(r, RECORD_S * 1000));
    const stopped = await api(base, 'POST', `/api/sessions/${started.json.id}/stop`);
    assert(stopped.status === 200, `stop: ${stopped.status} ${JSON.stringify(stopped.json)}`);
    session = stopped.json;
    const t0 = Date.now();
    const a = await api(base, 'GET', `/api/sessions/${session.id}/assessment`);
    assert(a.status === 200, `assessment: ${a.status} ${JSON.stringify(a.json)}`);
    console.log(`# assessment answered ${Date.now() - t0} ms after the stop`);
    assessment = a.json;
    assert(a.json.expert_sessions === 2, `expert sessions: ${a.json.expert_sessions}`);
    for (const inst of a.json.instruments) {
      assert(inst.error === null, `${inst.role}: ${inst.error}`);
      const path = inst.metrics.find((m) => m.name === 'path_length_m');
      console.log(`# ${inst.role}: ${path.sentence}`);
    }
  });
  if (!session) throw new Error('no session to report');

  context = await launch('webgl2');
  const page = await context.newPage();
  await page.setViewportSize({ width: 1100, height: 900 });
  const consoleErrors = [];
  page.on('console', (m) => { if (m.type() === 'error') consoleErrors.push(m.text()); });

  await check('/report/<id> shows the metric table with numbers and the expert columns', async () => {
    const res = await page.goto(`${base}/report/${session.id}`);
    assert(res.status() === 200, `status ${res.status()}`);
    const table = await page.evaluate(() => {
      const rows = [...document.querySelectorAll('#metrics-left tbody tr')];
      const cell = (r, c) => r.querySelector(`td.${c}`)?.textContent.trim();
      return rows.map((r) => ({
        metric: r.dataset.metric, value: cell(r, 'value'), median: cell(r, 'median'),
        range: cell(r, 'range'), n: cell(r, 'n'), sentence: cell(r, 'sentence'),
      }));
    });
    assert(table.length >= 15, `${table.length} rows`);
    const numeric = table.filter((r) => /^−?\d/.test(r.value));
    assert(numeric.length >= 15, `rows with numbers: ${numeric.length}: ${JSON.stringify(table)}`);
    const path = table.find((r) => r.metric === 'path_length_m');
    assert(path && /^\d+(\.\d+)? m$/.test(path.value), `path: ${JSON.stringify(path)}`);
    assert(/^\d+(\.\d+)? m$/.test(path.median) && path.n === '2', `expert columns: ${JSON.stringify(path)}`);
    assert(/ – /.test(path.range), `range: ${path.range}`);
    assert(/^Your tip path length was (\d+\.\d× the expert median — (better|worse)|within 5 % of the expert median);/.test(path.sentence),
      `sentence: ${path.sentence}`);
    const headers = await page.$$eval('#metrics-left thead th', (ths) => ths.map((t) => t.textContent));
    assert(headers.includes('expert median') && headers.includes('expert range'), `headers: ${headers}`);
    assert(await page.locator('#metrics-right tbody tr').count() >= 15, 'the right instrument has its table');
    assert(await page.locator('#metrics-pair tbody tr').count() >= 1, 'the pair has its table');
  });

  await check('speed and depth plots with idle periods, both path views with the aligned expert overlay', async () => {
    const svg = await page.evaluate(() => {
      const d = (sel) => document.querySelector(sel)?.getAttribute('d') || '';
      const box = (id) => {
        const r = document.getElementById(id)?.getBoundingClientRect();
        return r ? [Math.round(r.width), Math.round(r.height)] : null;
      };
      return {
        speed: d('#speed-left path.you').length,
        depth: d('#depth-right path.you').length,
        idle: document.querySelectorAll('#speed-left rect.idle').length,
        top: d('#path-top-left path.you').length,
        side: d('#path-side-left path.you').length,
        expertTop: d('#path-top-left path.expert').length,
        expertSide: d('#path-side-right path.expert').length,
        boxes: [box('speed-left'), box('path-top-left'), box('path-side-left')],
        progress: document.querySelectorAll('#progress svg').length,
        scripts: document.scripts.length,
      };
    });
    assert(svg.speed > 500 && svg.depth > 500, `time plots: ${JSON.stringify(svg)}`);
    assert(svg.idle >= 1, `idle periods shaded: ${svg.idle}`);
    assert(svg.top > 500 && svg.side > 500, `path views: ${JSON.stringify(svg)}`);
    assert(svg.expertTop > 500 && svg.expertSide > 500, `expert overlay: ${JSON.stringify(svg)}`);
    assert(svg.boxes.every((b) => b && b[0] > 200 && b[1] > 100), `rendered sizes: ${JSON.stringify(svg.boxes)}`);
    assert(svg.progress >= 5, `progress charts: ${svg.progress}`);
    assert(svg.scripts === 0, 'no script on the page');
    await page.screenshot({ path: join(SCREENSHOT_DIR, 'report.png'), fullPage: true });
    await page.locator('header').screenshot({ path: join(SCREENSHOT_DIR, 'report-header.png') });
    await page.locator('#instrument-left').screenshot({ path: join(SCREENSHOT_DIR, 'report-left.png') });
    await page.locator('#progress').screenshot({ path: join(SCREENSHOT_DIR, 'report-progress.png') });
  });

  await check('the CSV and JSON links answer with the metrics', async () => {
    const links = await page.$$eval('#controls a', (as) => as.map((a) => a.getAttribute('href')));
    const csv = await api(base, 'GET', links[0]);
    assert(csv.status === 200 && csv.headers.get('content-type').startsWith('text/csv'), `csv ${csv.status}`);
    assert(String(csv.json).split('\n')[0].startsWith('session_id,trainee,task,expert,instrument'), 'csv header');
    const json = await api(base, 'GET', links[1]);
    assert(json.status === 200 && json.json.instruments.length === 2, `json ${json.status}`);
  });

  await check('printed: no controls, figures kept, a PDF', async () => {
    await page.emulateMedia({ media: 'print' });
    const printed = await page.evaluate(() => ({
      controls: getComputedStyle(document.getElementById('controls')).display,
      svg: getComputedStyle(document.getElementById('path-top-left')).display,
    }));
    assert(printed.controls === 'none', `controls in print: ${printed.controls}`);
    assert(printed.svg !== 'none', 'figures are printed');
    await page.screenshot({ path: join(SCREENSHOT_DIR, 'report-print.png'), fullPage: true });
    const pdfPath = join(SCREENSHOT_DIR, 'report.pdf');
    await page.pdf({ path: pdfPath, format: 'A4', printBackground: true });
    const pdf = readFileSync(pdfPath);
    assert(pdf.subarray(0, 5).toString() === '%PDF-', 'a PDF');
    const pages = (pdf.toString('latin1').match(/\/Type\s*\/Page[^s]/g) || []).length;
    console.log(`# report.pdf: ${statSync(pdfPath).size} bytes, ${pages} A4 pages`);
    assert(pages >= 2 && pages <= 8, `${pages} pages`);
    await page.emulateMedia({ media: 'screen' });
  });

  await check('a share link opens the report read-only, without the other sessions', async () => {
    const made = await api(base, 'POST', `/api/sessions/${session.id}/shares`);
    assert(made.status === 201, `share: ${made.status}`);
    const shared = await context.newPage();
    const res = await shared.goto(`${base}/s/${made.json.token}/report`);
    assert(res.status() === 200, `status ${res.status()}`);
    const seen = await shared.evaluate(() => ({
      rows: document.querySelectorAll('#metrics-left tbody tr').length,
      overlay: !!document.querySelector('#path-top-left path.expert'),
      progress: !!document.getElementById('progress'),
      text: document.body.innerText,
      csv: document.querySelector('#controls a').getAttribute('href'),
    }));
    assert(seen.rows >= 15 && seen.overlay, `report: ${seen.rows} rows, overlay ${seen.overlay}`);
    assert(!seen.progress, 'no progress over sessions that were not shared');
    assert(!/Expert A|Expert B|report test/.test(seen.text), 'no other names, no notes');
    assert(seen.csv.startsWith(`/api/shared/${made.json.token}/`), `csv link ${seen.csv}`);
    await api(base, 'DELETE', `/api/shares/${made.json.token}`);
    const gone = await shared.goto(`${base}/s/${made.json.token}/report`);
    assert(gone.status() === 404, `revoked: ${gone.status()}`);
  });

  // The expert's time matched to trainee time `t` (compare.rs `Warp::expert_time_s`).
  const expertTime = (pairs, t) => {
    const k = pairs.findIndex((p) => p[0] > t);
    if (k === 0) return pairs[0][1];
    if (k < 0) return pairs[pairs.length - 1][1];
    const [[t0, e0], [t1, e1]] = [pairs[k - 1], pairs[k]];
    return e0 + ((e1 - e0) * (t - t0)) / (t1 - t0);
  };
  const canvasOnly = 'header, footer, #labels, #instruments, #pane-captions { visibility: hidden !important; }';
  const replay = await context.newPage();
  await replay.setViewportSize({ width: 1100, height: 800 });
  replay.on('console', (m) => { if (m.type() === 'error') consoleErrors.push(`replay: ${m.text()}`); });
  const data = (p) => p.evaluate(() => ({ ...document.getElementById('view').dataset }));
  const seekTo = (p, ms) => p.evaluate((ms) => {
    const seek = document.getElementById('rp-seek');
    seek.value = String(ms);
    seek.dispatchEvent(new Event('input'));
  }, ms);
  const framesNow = async (p) => Number((await data(p)).framesRendered || 0);

  await check('the replay overlays the closest expert in 3-D, its cursor following the warping pairs (compare-overlay.png)', async () => {
    await page.goto(`${base}/report/${session.id}`);
    const compareLink = await page.locator('#compare-link').getAttribute('href');
    assert(compareLink === `/?session=${session.id}&compare=side`, `the report's 3-D link: ${compareLink}`);
    await replay.goto(`${base}/?session=${session.id}&compare=overlay`);
    await replay.waitForFunction(() => {
      const d = document.getElementById('view').dataset;
      return d.replayDrawnMs && d.experts === '2' && d.compare === 'overlay' && d.expertCursors;
    }, null, { timeout: 60000 });
    const note = await replay.locator('#rp-compare-note').textContent();
    assert(/left: Expert [AB], \d+ mm apart on average · right: Expert [AB]/.test(note), `note: ${note}`);
    const pressed = await replay.$$eval('#rp-compare button', (bs) => bs.map((b) => [b.dataset.compare, b.getAttribute('aria-pressed'), b.disabled]));
    assert(JSON.stringify(pressed) === JSON.stringify([['off', 'false', false], ['overlay', 'true', false], ['side', 'false', false]]), `buttons: ${JSON.stringify(pressed)}`);
    const duration = Number(await replay.locator('#rp-seek').getAttribute('max'));
    const byDevice = Object.fromEntries(assessment.instruments.map((i) => [i.device_id, i.expert]));
    const gaps = { 0: [], 1: [] };
    for (const f of [0.45, 0.6, 0.75, 0.9]) {
      await seekTo(replay, Math.round(f * duration));
      const n = await framesNow(replay);
      await waitForFrames(replay, n + 2);
      const cursors = JSON.parse((await data(replay)).expertCursors);
      assert(cursors.experts.length === 2, `cursors: ${JSON.stringify(cursors)}`);
      for (const c of cursors.experts) {
        const expected = expertTime(byDevice[c.device_id].pairs_s, cursors.t_s);
        assert(Math.abs(c.t_expert_s - expected) < 0.002,
          `device ${c.device_id} at ${cursors.t_s} s: expert cursor at ${c.t_expert_s} s, the pairs say ${expected.toFixed(3)} s`);
        assert(c.gap_mm !== null, `device ${c.device_id}: no gap at ${cursors.t_s} s`);
        // The simulated task's depths are 9-15 cm (the expert's, from its pivot-frame path).
        assert(c.depth_mm > 60 && c.depth_mm < 200, `device ${c.device_id}: expert depth ${c.depth_mm} mm`);
        gaps[c.device_id].push(c.gap_mm);
      }
    }
    for (const id of [0, 1]) {
      const mean = gaps[id].reduce((a, b) => a + b, 0) / gaps[id].length;
      const dtw = byDevice[id].dtw_distance_m * 1e3;
      console.log(`  device ${id}: trainee-to-expert cursor ${gaps[id].map((g) => g.toFixed(1)).join(', ')} mm (mean ${mean.toFixed(1)}), DTW mean distance ${dtw.toFixed(1)} mm`);
      // The overlay sits in the trainee's frame: matched points are as near as the
      // alignment found them, not a heading's turn away.
      assert(mean < 3 * dtw + 10, `device ${id}: cursors ${mean.toFixed(1)} mm apart, DTW ${dtw.toFixed(1)} mm`);
    }
    const style = await replay.addStyleTag({ content: canvasOnly });
    const png = await replay.locator('#view').screenshot({ path: join(SCREENSHOT_DIR, 'compare-overlay.png') });
    await style.evaluate((el) => el.remove());
    const [[orange, blue, ivory]] = await colourPixels(replay, png, [...DEVICE_HUE, EXPERT_IVORY]);
    console.log(`  overlay: ${orange} orange, ${blue} blue, ${ivory} ivory pixels`);
    assert(orange > 150 && blue > 150 && ivory > 300, `overlay colours: ${orange} orange, ${blue} blue, ${ivory} ivory`);
  });

  await check('side by side: the trainee on the left, the expert on the right, then off with `c` (compare-side.png)', async () => {
    await replay.click('#rp-compare button[data-compare="side"]');
    await replay.waitForFunction(() => document.getElementById('view').dataset.compare === 'side', null, { timeout: 5000 });
    await waitForFrames(replay, (await framesNow(replay)) + 3);
    const captions = await replay.evaluate(() => ({
      shown: !document.getElementById('pane-captions').hidden,
      you: document.getElementById('pane-you').textContent,
      expert: document.getElementById('pane-expert').textContent,
    }));
    assert(captions.shown && /^You · Test Trainee · /.test(captions.you), `captions: ${JSON.stringify(captions)}`);
    assert(/^Expert · Expert [AB].* · aligned: left at [\d.]+ s, \d+ mm deep, \d+ mm apart · right at /.test(captions.expert), `expert caption: ${captions.expert}`);
    await replay.screenshot({ path: join(SCREENSHOT_DIR, 'compare-side-page.png') });
    const style = await replay.addStyleTag({ content: canvasOnly });
    const png = await replay.locator('#view').screenshot({ path: join(SCREENSHOT_DIR, 'compare-side.png') });
    await style.evaluate((el) => el.remove());
    const [left, right] = await colourPixels(replay, png, [...DEVICE_HUE, EXPERT_IVORY], 2);
    console.log(`  side by side: left ${left[0]} orange, ${left[1]} blue, ${left[2]} ivory; right ${right[0]} orange, ${right[1]} blue, ${right[2]} ivory`);
    assert(left[0] > 150 && left[1] > 150, `the trainee on the left: ${left}`);
    assert(right[2] > 300, `the expert on the right: ${right}`);
    assert(left[2] < right[2] / 20, `no expert on the left: ${left[2]} vs ${right[2]}`);
    assert(right[0] + right[1] < (left[0] + left[1]) / 20, `no trainee on the right: ${right} vs ${left}`);
    await replay.keyboard.press('c');
    await replay.waitForFunction(() => document.getElementById('view').dataset.compare === 'off', null, { timeout: 5000 });
    await waitForFrames(replay, (await framesNow(replay)) + 3);
    const hidden = await replay.evaluate(() => document.getElementById('pane-captions').hidden);
    await replay.addStyleTag({ content: canvasOnly });
    const off = await replay.locator('#view').screenshot();
    const [[, , ivoryOff]] = await colourPixels(replay, off, [...DEVICE_HUE, EXPERT_IVORY]);
    assert(hidden && ivoryOff < right[2] / 20, `off: captions hidden ${hidden}, ${ivoryOff} ivory pixels`);
  });

  await check('a share link replays the comparison without the experts\' names', async () => {
    const made = await api(base, 'POST', `/api/sessions/${session.id}/shares`);
    assert(made.status === 201, `share: ${made.status}`);
    const shared = await context.newPage();
    await shared.goto(`${base}/s/${made.json.token}?compare=side`);
    await shared.waitForFunction(() => {
      const d = document.getElementById('view').dataset;
      return d.replayDrawnMs && d.experts === '2' && d.compare === 'side';
    }, null, { timeout: 60000 });
    const text = await shared.evaluate(() => document.body.innerText);
    assert(!/Expert A|Expert B/.test(text), 'no expert names behind a share link');
    assert(/left: closest expert, \d+ mm apart on average/.test(text), 'the anonymous note');
    await shared.close();
    await api(base, 'DELETE', `/api/shares/${made.json.token}`);
  });

  await check('no console errors', async () => {
    assert(consoleErrors.length === 0, consoleErrors.join('\n'));
  });
} finally {
  if (context) await context.close();
  await stopBridge(bridge.child);
  rmSync(dataDir, { recursive: true, force: true });
}
console.log(`# report: ${counts.passed} passed, ${counts.failed} failed`);
process.exit(counts.failed ? 1 : 0);
