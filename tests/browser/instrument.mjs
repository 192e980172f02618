// Instrument mode in the live view, end to end: `laptrace serve --simulate
// --simulate-trainee` streams two simulated instruments (device ids 0 and 1, ports 10 cm
// apart), each withdrawn from its port and put back once a pass → WebSocket → the wasm
// tracker in instrument mode → wgpu, in headless Chromium (WebGL2).
//
// Asserts: two instrument cards, both in instrument mode by default; both calibrated within
// CALIBRATED_WITHIN_S of the page connecting; every depth they show afterwards within the
// simulator's range (117-177 mm for its default seed, DEPTH_RANGE_MM with margin); both
// devices' colours on the canvas (screenshot instruments-*.png); and the settings form:
// a bad length is refused with a message, free mode is applied to device 1 at once,
// remembered across a reload (localStorage), and instrument mode comes back the same way.
// Before the form: each card says "out of the port" (data-port="out", no depth) while its
// instrument is withdrawn, and shows a depth in range again once it is back in.
// Then the replay: a session recorded from the page's first moment (so it holds the
// initial rest and the pivoting) in instrument mode replays with both instruments
// calibrated, depths in range, both colours drawn (instruments-replay-webgl2.png); its
// assessment, metrics.csv and report count one withdrawal per instrument.
import { mkdirSync, mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { launch } from './chromium.mjs';
import { api, startBridge, stopBridge } from './bridge.mjs';
import {
  assert, colourPixels, DEVICE_HUE, status, tap, waitForFrames, waitForStatus,
} from './page.mjs';

const SCREENSHOT_DIR = process.env.SCREENSHOT_DIR || 'screenshots';
mkdirSync(SCREENSHOT_DIR, { recursive: true });

/// The simulator's default task: an initial rest (3 s), pivoting (6 s), a rest, the task.
/// The script starts as the page connects (the simulator waits for its first consumer), so
/// the calibration ends at the first rest after the pivoting, ~9-11 s after connecting;
/// this leaves room for a slow machine.
const CALIBRATED_WITHIN_S = 40;
/// The simulator's truth is 117-177 mm (default seed, both hands); the tracker's live
/// depth may stray a few millimetres beyond, and not more.
const DEPTH_RANGE_MM = [105, 190];
/// `--simulate-trainee` withdraws each instrument from its port once a pass of the task
/// (60 s) and puts it back after 4 s: device 0 at 27 s of the script, device 1 at 42.6 s
/// (bridge/src/source/sim.rs). Waited for this long after the depth check.
const WITHDRAWN_WITHIN_S = 45;
/// The pull out and the push back in take 0.8 s each: depths this close to a reading out
/// of the port are not held to DEPTH_RANGE_MM.
const PULLED_MS = 1500;
/// A withdrawal from the start of the pull to the end of the push back in, seconds.
const WITHDRAWAL_S = 0.8 + 4 + 0.8;

const { check, counts } = tap();

const cards = (page) => page.evaluate(() => [...document.querySelectorAll('#instrument-list .instrument')]
  .map((el) => ({ ...el.dataset, text: el.textContent })));

async function waitForCards(page, pred, what, timeoutMs) {
  const t0 = Date.now();
  let last;
  while (Date.now() - t0 < timeoutMs) {
    last = await cards(page);
    if (pred(last)) return last;
    await page.waitForTimeout(100);
  }
  throw new Error(`timed out waiting for ${what}; cards were ${JSON.stringify(last)}`);
}

async function devicePixels(page, png) {
  return (await colourPixels(page, png, DEVICE_HUE))[0];
}

const dataDir = mkdtempSync(join(tmpdir(), 'laptrace-instruments-'));
const bridge = startBridge(['--simulate', '--simulate-trainee', '--data-dir', dataDir]);
const consoleLines = [];
let context;
try {
  const base = await bridge.url;
  context = await launch('webgl2');
  const page = await context.newPage();
  page.on('console', (m) => consoleLines.push(`[${m.type()}] ${m.text()}`));
  // The page is the simulator's first consumer: its script (rest, pivoting, task) starts
  // as the page connects, so the page sees the whole calibration.
  await page.goto(`${base}/?backend=webgl2`);
  await waitForStatus(page, (s) => s.connected === 'true', 'connected');
  const connectedAt = Date.now();
  // Recording at once, as the live view sets the devices up by default: the recording
  // then holds the initial rest and the pivoting too.
  const geometry = (x) => ({ sensor_to_tip_m: 0.4, shaft_axis: 'x', port_m: [x, 0, 0] });
  const session = await api(base, 'POST', '/api/sessions', {
    trainee: 'Instrument Trainee',
    task: 'peg transfer',
    devices: [
      { device_id: 0, instrument: 'grasper', hand: 'left', mode: 'instrument', geometry: geometry(-0.05) },
      { device_id: 1, instrument: 'grasper', hand: 'right', mode: 'instrument', geometry: geometry(0.05) },
    ],
  });
  assert(session.status === 201, `recording: ${session.status} ${JSON.stringify(session.json)}`);

  await check('two devices, both in instrument mode, each with its port', async () => {
    const found = await waitForCards(page, (c) => c.length === 2, 'two instrument cards', 10000);
    assert(found.map((c) => c.device).join() === '0,1', `devices ${found.map((c) => c.device)}`);
    assert(found.every((c) => c.mode === 'instrument'), `modes ${found.map((c) => c.mode)}`);
    const note = await page.evaluate(() => document.getElementById('heading-note').textContent);
    assert(/heading/.test(note) && /magnetometer/.test(note), `heading note: ${note}`);
    const summaries = await page.evaluate(() => [...document.querySelectorAll('.instrument-settings summary')]
      .map((s) => s.textContent));
    assert(/port -50, 0, 0/.test(summaries[0]) && /port 50, 0, 0/.test(summaries[1]), `ports: ${summaries}`);
  });

  await check(`both instruments calibrate within ${CALIBRATED_WITHIN_S} s, saying so while they do`, async () => {
    const states = new Set();
    const sigmasSeen = [];
    const t0 = Date.now();
    let last;
    while (Date.now() - t0 < CALIBRATED_WITHIN_S * 1000) {
      last = await cards(page);
      last.forEach((c) => states.add(`${c.device}:${c.calibration}`));
      if (last.length === 2 && last.every((c) => c.calibration === 'calibrated')) break;
      const calibrating = last.find((c) => c.calibration === 'calibrating');
      if (calibrating) {
        assert(/pivot about the port to calibrate/.test(calibrating.text), `while calibrating: ${calibrating.text}`);
        // The uncertainty so far, as the filter has it now.
        const sigma = calibrating.text.match(/\(±(\d+\.\d) mm\)/);
        if (sigma) sigmasSeen.push(Number(sigma[1]));
      }
      await page.waitForTimeout(100);
    }
    const took = (Date.now() - connectedAt) / 1000;
    console.log(`  calibrated ${took.toFixed(1)} s after connecting; states seen: ${[...states].join(' ')}`);
    assert(last.every((c) => c.calibration === 'calibrated'), `not calibrated: ${JSON.stringify(last)}`);
    assert([...states].some((s) => s.endsWith(':calibrating')), `never showed the calibration: ${[...states]}`);
    console.log(`  uncertainty shown while calibrating: ${sigmasSeen.length ? `${Math.max(...sigmasSeen)} → ${Math.min(...sigmasSeen)} mm` : 'none'}`);
    assert(sigmasSeen.length > 0 && sigmasSeen.every((x) => x > 0), `σ while calibrating: ${sigmasSeen}`);
    for (const c of last) {
      const sigma = Number(c.sigmaMm);
      assert(c.sigmaMm !== '' && sigma > 0 && sigma < 5, `device ${c.device}: uncertainty ${c.sigmaMm} mm`);
      assert(/calibrated ±\d+\.\d mm/.test(c.text), `device ${c.device}: ${c.text}`);
    }
  });

  await check(`depths stay within the simulator's range (${DEPTH_RANGE_MM.join('-')} mm) for 8 s`, async () => {
    const readings = [[], []];
    const t0 = Date.now();
    while (Date.now() - t0 < 8000) {
      for (const c of await cards(page)) {
        const at = Date.now();
        // Out of the port (--simulate-trainee) there is no depth; the pull out and the push
        // back in are left out too (PULLED_MS either side of it).
        if (c.port === 'out') {
          readings[Number(c.device)].push({ at, out: true });
          continue;
        }
        assert(c.port === 'in', `device ${c.device}: data-port ${c.port}`);
        assert(c.depthMm !== '', `device ${c.device} shows no depth: ${c.text}`);
        readings[Number(c.device)].push({ at, depth: Number(c.depthMm) });
        assert(new RegExp(`depth ${Math.round(Number(c.depthMm))} mm`).test(c.text)
          || new RegExp(`depth ${Math.round(Number(c.depthMm) + 0.5)} mm`).test(c.text)
          || new RegExp(`depth ${Math.round(Number(c.depthMm) - 0.5)} mm`).test(c.text), `depth text: ${c.text}`);
      }
      await page.waitForTimeout(200);
    }
    readings.forEach((rs, id) => {
      const outAt = rs.filter((r) => r.out).map((r) => r.at);
      const depths = rs.filter((r) => !r.out && outAt.every((t) => Math.abs(r.at - t) > PULLED_MS))
        .map((r) => r.depth);
      const lo = Math.min(...depths);
      const hi = Math.max(...depths);
      console.log(`  device ${id}: depth ${lo.toFixed(1)}-${hi.toFixed(1)} mm over ${depths.length} readings${outAt.length ? ` (${outAt.length} out of the port left out)` : ''}`);
      assert(depths.length > 10, `device ${id}: ${depths.length} readings in the port`);
      assert(lo >= DEPTH_RANGE_MM[0] && hi <= DEPTH_RANGE_MM[1], `device ${id}: depth ${lo}-${hi} mm`);
    });
  });

  await check('each instrument is withdrawn from its port and put back (--simulate-trainee): the card says so', async () => {
    for (const id of ['0', '1']) {
      const t0 = Date.now();
      const out = await waitForCards(page, (c) => c.length === 2 && c[Number(id)].port === 'out',
        `device ${id} out of the port`, WITHDRAWN_WITHIN_S * 1000);
      const card = out[Number(id)];
      const outSeen = Date.now();
      const outAt = (outSeen - connectedAt) / 1000;
      assert(/out of the port/.test(card.text) && card.depthMm === '' && /depth —/.test(card.text),
        `device ${id} out: ${card.text}`);
      assert(card.calibration === 'calibrated', `device ${id} out: ${JSON.stringify(card)}`);
      const other = out[1 - Number(id)];
      assert(other.port === 'in' && !/out of the port/.test(other.text), `the other card while ${id} is out: ${other.text}`);
      const back = await waitForCards(page, (c) => c[Number(id)].port === 'in' && c[Number(id)].depthMm !== '',
        `device ${id} back in the port`, 15000);
      const backAt = (Date.now() - connectedAt) / 1000;
      const again = back[Number(id)];
      assert(!/out of the port/.test(again.text) && /depth -?\d+ mm/.test(again.text), `device ${id} back: ${again.text}`);
      // Tracked again once the push back in is over (WITHDRAWAL_S after the pull began,
      // which is about when the card said "out") and the port fit's window is past it:
      // the tracker may say "in" a little before the tip is truly back.
      const settled = outSeen + WITHDRAWAL_S * 1000 + PULLED_MS;
      await page.waitForTimeout(Math.max(0, settled - Date.now()));
      const depths = [];
      const t1 = Date.now();
      while (Date.now() - t1 < 2000) {
        const c = (await cards(page))[Number(id)];
        assert(c.port === 'in' && c.depthMm !== '', `device ${id} after it is back: ${c.text}`);
        depths.push(Number(c.depthMm));
        await page.waitForTimeout(200);
      }
      const lo = Math.min(...depths);
      const hi = Math.max(...depths);
      console.log(`  device ${id}: out ${outAt.toFixed(1)} s after connecting (waited ${((Date.now() - t0) / 1000).toFixed(1)} s in all), back in at ${backAt.toFixed(1)} s, depth from ${((settled - connectedAt) / 1000).toFixed(1)} s ${lo.toFixed(1)}-${hi.toFixed(1)} mm`);
      assert(lo >= DEPTH_RANGE_MM[0] && hi <= DEPTH_RANGE_MM[1], `device ${id} after it is back: depth ${lo}-${hi} mm`);
    }
  });

  await check('both instruments are drawn in their own colours (instruments-webgl2.png)', async () => {
    await waitForFrames(page, 30);
    await page.screenshot({ path: join(SCREENSHOT_DIR, 'instruments-page-webgl2.png') });
    // The canvas alone: the cards' colour swatches must not count.
    const style = await page.addStyleTag({
      content: 'header, footer, #labels, #instruments { visibility: hidden !important; }',
    });
    const frames = Number(await page.evaluate(() => document.getElementById('view').dataset.framesRendered));
    await waitForFrames(page, frames + 3);
    const png = await page.locator('#view').screenshot({ path: join(SCREENSHOT_DIR, 'instruments-webgl2.png') });
    await style.evaluate((el) => el.remove());
    const [orange, blue] = await devicePixels(page, png);
    console.log(`  ${orange} pixels of device 0's colour, ${blue} of device 1's`);
    assert(orange > 150 && blue > 150, `device colours on the canvas: ${orange} orange, ${blue} blue`);
  });

  await check('the settings form refuses a bad length, applies free mode, remembers it per device', async () => {
    const form = page.locator('.instrument[data-device="1"] .instrument-settings');
    await form.locator('summary').focus();
    await page.keyboard.press('Enter');
    const length = form.locator('input[name="length"]');
    await length.fill('12');
    await length.press('Enter');
    const message = await form.locator('.message').textContent();
    assert(/out of range/.test(message), `message for 12 mm: ${message}`);
    assert((await cards(page))[1].mode === 'instrument', 'a refused form changed nothing');
    await length.fill('400');
    await form.locator('select[name="mode"]').selectOption('free');
    await length.press('Enter');
    await waitForCards(page, (c) => c[1] && c[1].mode === 'free' && c[1].calibration === 'free', 'device 1 free', 5000);
    assert((await cards(page))[0].mode === 'instrument', 'device 0 kept its mode');
    const stored = await page.evaluate(() => localStorage.getItem('laptrace.device.v1.seed-analog.1'));
    assert(stored && JSON.parse(stored).mode === 'free', `stored: ${stored}`);
    await page.reload();
    await waitForStatus(page, (s) => s.connected === 'true', 'connected after reload');
    const after = await waitForCards(page, (c) => c.length === 2, 'two cards after reload', 10000);
    assert(after[1].mode === 'free' && after[0].mode === 'instrument', `after reload: ${after.map((c) => c.mode)}`);
    // And back, for the next run in this profile.
    const again = page.locator('.instrument[data-device="1"] .instrument-settings');
    await again.locator('summary').click();
    await again.locator('select[name="mode"]').selectOption('instrument');
    await again.locator('button[type="submit"]').click();
    await waitForCards(page, (c) => c[1] && c[1].mode === 'instrument', 'device 1 back in instrument mode', 5000);
    const s = await status(page);
    assert(s.dropped === '0', `frames dropped: ${s.dropped}`);
  });

  await check('the recorded session replays both instruments through their ports, calibrated', async () => {
    const stopped = await api(base, 'POST', `/api/sessions/${session.json.id}/stop`);
    assert(stopped.status === 200, `stop: ${stopped.status}`);
    assert(stopped.json.duration_s > 15, `recorded ${stopped.json.duration_s} s`);
    // The live page is done: a page left open behind the replay's would keep the replay's
    // from drawing (a hidden page gets no animation frames).
    await page.close();
    const p = await context.newPage();
    await p.bringToFront();
    p.on('console', (m) => consoleLines.push(`[replay ${m.type()}] ${m.text()}`));
    await p.goto(`${base}/?session=${session.json.id}&backend=webgl2`);
    await waitForStatus(p, (s) => s.state === 'ready', 'replay ready', 60000);
    // The replay opens at its end.
    const end = await waitForCards(p, (c) => c.length === 2 && c.every((x) => x.depthMm !== ''), 'replay cards', 10000);
    assert(end.every((c) => c.mode === 'instrument' && c.calibration === 'calibrated'), `at the end: ${JSON.stringify(end)}`);
    end.forEach((c) => {
      const d = Number(c.depthMm);
      assert(d >= DEPTH_RANGE_MM[0] && d <= DEPTH_RANGE_MM[1], `device ${c.device}: depth ${d} mm`);
    });
    assert(await p.locator('.instrument-settings').count() === 0, 'a replay shows its settings, no form');
    await waitForFrames(p, 5);
    await p.screenshot({ path: join(SCREENSHOT_DIR, 'instruments-replay-page-webgl2.png') });
    const style = await p.addStyleTag({ content: 'header, footer, #labels, #instruments { visibility: hidden !important; }' });
    await waitForFrames(p, Number(await p.evaluate(() => document.getElementById('view').dataset.framesRendered)) + 3);
    const png = await p.locator('#view').screenshot({ path: join(SCREENSHOT_DIR, 'instruments-replay-webgl2.png') });
    const [orange, blue] = await devicePixels(p, png);
    console.log(`  replay: ${orange} pixels of device 0's colour, ${blue} of device 1's`);
    assert(orange > 150 && blue > 150, `device colours in the replay: ${orange} orange, ${blue} blue`);
    await style.evaluate((el) => el.remove());
    // Early in the recording, before the calibration was over: no depth yet.
    await p.locator('#rp-seek').fill('500');
    const early = await waitForCards(p, (c) => c.length === 2
      && c.every((x) => x.calibration === 'waiting' || x.calibration === 'calibrating'), 'not calibrated at 0.5 s', 5000);
    assert(early.every((c) => c.depthMm === '' && /depth —/.test(c.text)), `no depth before the calibration: ${JSON.stringify(early)}`);
    await p.close();
  });

  await check('the assessment and the report count the withdrawals and leave the time out of the metrics', async () => {
    const a = await api(base, 'GET', `/api/sessions/${session.json.id}/assessment`);
    assert(a.status === 200, `assessment: ${a.status} ${JSON.stringify(a.json)}`);
    for (const inst of a.json.instruments) {
      console.log(`  ${inst.role}: withdrawn ${inst.withdrawals} times, ${inst.out_of_port_s.toFixed(1)} s out of the port`);
      assert(inst.error === null, `${inst.role}: ${inst.error}`);
      // One withdrawal each in the recording (27 s and 42.6 s into the script; the tip out
      // ~4.6 s between its crossings of the port; the tracker may see it back a little
      // early); the left one's next (87 s) too if this machine took that long to stop.
      const n = inst.withdrawals;
      assert(n === 1 || n === 2, `${inst.role}: ${n} withdrawals`);
      assert(inst.out_of_port_s >= 2 && inst.out_of_port_s <= 7 * n, `${inst.role}: ${inst.out_of_port_s} s out`);
    }
    const csv = await fetch(`${base}/api/sessions/${session.json.id}/metrics.csv`).then((r) => r.text());
    assert(/,left,0,withdrawals,[12],/.test(csv) && /,right,1,out_of_port_s,\d/.test(csv), `metrics.csv: ${csv}`);
    const p = await context.newPage();
    await p.goto(`${base}/report/${session.json.id}`);
    for (const role of ['left', 'right']) {
      const text = await p.locator(`#withdrawals-${role}`).textContent();
      assert(/^Withdrawn (1 time|2 times), \d+\.\d s out of the port \(left out of the metrics\)\.$/.test(text), `report, ${role}: ${text}`);
    }
    await p.close();
  });
} finally {
  if (counts.failed) console.log(consoleLines.slice(-30).join('\n'));
  if (context) await context.close();
  await stopBridge(bridge.child);
  rmSync(dataDir, { recursive: true, force: true });
}
console.log(`\nbrowser tests: ${counts.passed} passed, ${counts.failed} failed`);
process.exit(counts.failed ? 1 : 0);
