// Sessions and replay, end to end: the real `laptrace serve --simulate --data-dir <tmp>`
// records a session started and stopped through its API (6 s: the live tracker integrates
// no position before the instrument's first rest, ~2 s into the simulated task); a share
// link to it opens in
// headless Chromium (WebGL2, then WebGPU) straight into the read-only replay.
//
// Asserts that the replay loads and names the session on the status line, that the path is
// drawn (the canvas differs from the empty scene under one fixed camera), that playback,
// stepping, seeking and speed work from the keyboard and the controls, that a revoked link
// says so (the API's 404), that the sessions panel records, lists, shares, deletes to the
// trash and restores from it, and that the
// page signs in with the lab token (an HttpOnly cookie, the token gone from the address bar
// and from storage) and records with it when the bridge listens beyond loopback.
//
// Also measures the time from opening the share link of a 10-minute session to its fully
// drawn path: a short session's recording file is replaced by a synthetic 10-minute `.ltraw`
// of core's simulator (web/examples/simulated_recording.rs), which the bridge then serves.
// Screenshots go to $SCREENSHOT_DIR.
import { execFileSync } from 'node:child_process';
import { existsSync, mkdirSync, mkdtempSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { dirname, join } from 'node:path';
import { launch } from './chromium.mjs';
import { api, exampleBin, startBridge, stopBridge } from './bridge.mjs';
import {
  tap, assert, status, waitForStatus, waitForFrames, openPage, hideOverlays, differingPixels,
} from './page.mjs';

const SCREENSHOT_DIR = process.env.SCREENSHOT_DIR || 'screenshots';
mkdirSync(SCREENSHOT_DIR, { recursive: true });
const LONG_MINUTES = Number(process.env.LONG_SESSION_MINUTES || 10);
const INSTRUMENT_MINUTES = Number(process.env.LONG_INSTRUMENT_SESSION_MINUTES || 5);
const { check, counts } = tap();

const TRAINEE = 'Test Trainee';
const TASK = 'peg transfer';

/// A synthetic recording of `minutes` of the simulated instrument (built on demand).
function longRecording(minutes) {
  const bin = exampleBin('laptrace-web', 'simulated_recording', 'SIMULATED_RECORDING_BIN');
  const out = join(mkdtempSync(join(tmpdir(), 'laptrace-long-')), 'long.ltraw');
  execFileSync(bin, ['--minutes', String(minutes), '--out', out], { stdio: 'inherit' });
  const bytes = readFileSync(out);
  rmSync(dirname(out), { recursive: true, force: true });
  return bytes;
}

const dataDir = mkdtempSync(join(tmpdir(), 'laptrace-data-'));
const bridge = startBridge(['--simulate', '--data-dir', dataDir]);
const consoleLines = [];
let context;
try {
  const base = await bridge.url;
  let session;
  let share;

  await check('a session recorded through the API (start, ~6 s, stop) gets a share link', async () => {
    const started = await api(base, 'POST', '/api/sessions', {
      trainee: TRAINEE, task: TASK, notes: 'browser test', expert: false,
      devices: [{ device_id: 0, instrument: 'grasper', hand: 'right', mode: 'free', geometry: { sensor_to_tip_m: 0.4 } }],
    });
    assert(started.status === 201, `start: ${started.status} ${JSON.stringify(started.json)}`);
    await new Promise((r) => setTimeout(r, 6000));
    const stopped = await api(base, 'POST', `/api/sessions/${started.json.id}/stop`);
    assert(stopped.status === 200, `stop: ${stopped.status} ${JSON.stringify(stopped.json)}`);
    session = stopped.json;
    assert(session.duration_s > 5.5 && session.duration_s < 8, `duration ${session.duration_s}`);
    const made = await api(base, 'POST', `/api/sessions/${session.id}/shares`);
    assert(made.status === 201 && made.json.url === `/s/${made.json.token}`, `share: ${JSON.stringify(made.json)}`);
    share = made.json;
  });
  if (!share) throw new Error('no session to replay');

  for (const backend of ['webgl2', 'webgpu']) {
    context = await launch(backend);
    const page = await context.newPage();
    page.on('console', (m) => consoleLines.push(`[${backend} ${m.type()}] ${m.text()}`));
    const link = `${base}${share.url}?backend=${backend}`;

    await check(`${backend}: the share link opens the read-only replay, named on the status line`, async () => {
      await page.goto(link);
      const s = await waitForStatus(page, (s) => s.state === 'ready', 'replay ready');
      assert(s.backend === backend, `backend ${s.backend}, asked for ${backend}`);
      assert(/^replay · Test Trainee · peg transfer · t = \d+\.\d s \/ \d+\.\d s$/.test(s.text), `status: ${s.text}`);
      const duration = Number(s.duration);
      assert(Math.abs(duration - session.duration_s) < 1, `replay lasts ${duration} s, the session ${session.duration_s} s`);
      const chrome = await page.evaluate(() => ({
        toggle: document.getElementById('panel-toggle').hidden,
        panel: document.getElementById('panel').hidden,
        readOnly: !document.getElementById('readonly-tag').hidden,
        deletes: document.querySelectorAll('[data-action="delete"], #rec-start').length,
        bar: !document.getElementById('replay-bar').hidden,
      }));
      assert(chrome.toggle && chrome.panel && chrome.readOnly, `read-only chrome: ${JSON.stringify(chrome)}`);
      assert(chrome.bar, 'the replay controls are shown');
      // No expert session of this task: the comparison says so, its buttons stay off.
      await page.waitForFunction(() => !/aligning/.test(document.getElementById('rp-compare-note').textContent),
        null, { timeout: 20000 });
      const compare = await page.evaluate(() => ({
        note: document.getElementById('rp-compare-note').textContent,
        disabled: [...document.querySelectorAll('#rp-compare button')].map((b) => b.disabled),
        mode: document.getElementById('view').dataset.compare,
      }));
      assert(/no expert session of this task yet/.test(compare.note) && compare.disabled.length === 3
        && compare.disabled.every(Boolean) && compare.mode === 'off', `comparison: ${JSON.stringify(compare)}`);
      await waitForFrames(page, 5);
      await page.screenshot({ path: join(SCREENSHOT_DIR, `replay-${backend}.png`) });
    });

    await check(`${backend}: the path is drawn (canvas differs from the empty scene)`, async () => {
      const shot = async (url, name) => {
        const p = await openPage(context, url);
        if (url.includes('/s/')) await waitForStatus(p, (s) => s.state === 'ready', 'replay ready (fixed camera)');
        await hideOverlays(p);
        await waitForFrames(p, Number(await p.evaluate(() => document.getElementById('view').dataset.framesRendered)) + 3);
        const png = await p.locator('#view').screenshot({ path: join(SCREENSHOT_DIR, `${name}-${backend}.png`) });
        const points = await p.evaluate(() => document.getElementById('view').dataset.replayPoints);
        await p.close();
        return { png, points };
      };
      const empty = await shot(`${base}/?backend=${backend}&autoframe=0&connect=0`, 'replay-empty');
      const drawn = await shot(`${link}&autoframe=0`, 'replay-fixed-camera');
      const changed = await differingPixels(page, drawn.png, empty.png);
      console.log(`  ${backend}: ${changed} pixels differ from the empty scene (fixed camera; ${drawn.points} path points)`);
      assert(changed > 300, `only ${changed} pixels differ from the empty scene: no path drawn?`);
    });

    await check(`${backend}: playback runs, steps, seeks and changes speed`, async () => {
      await page.bringToFront();
      await page.locator('#view').click({ position: { x: 20, y: 300 } });
      // Opened at the end (whole path coloured): play starts again from the beginning.
      await page.keyboard.press('Space');
      const playing = await waitForStatus(page, (s) => s.playing === 'true', 'playing');
      await page.waitForTimeout(800);
      let s = await status(page);
      assert(Number(s.t) > 0.2 && Number(s.t) < Number(s.duration), `t after 0.8 s of play: ${s.t} (${playing.t} at start)`);
      await page.keyboard.press('Space');
      s = await waitForStatus(page, (s) => s.playing === 'false', 'paused');
      const t0 = Number(s.t);
      await page.waitForTimeout(300);
      assert(Number((await status(page)).t) === t0, 'paused: time stands still');
      await page.keyboard.press('ArrowRight');
      s = await waitForStatus(page, (s) => Math.abs(Number(s.t) - (t0 + 0.1)) < 0.0015, `t = ${t0} + 0.1 s after →`, 3000);
      await page.keyboard.press('Shift+ArrowLeft');
      await waitForStatus(page, (s) => Math.abs(Number(s.t) - (t0 + 0.099)) < 0.0015, 'one frame back after shift+←', 3000);
      await page.locator('#rp-seek').fill('1500');
      await waitForStatus(page, (s) => Math.abs(Number(s.t) - 1.5) < 0.002, 'seeked to 1.5 s', 3000);
      await page.getByRole('button', { name: '2×', exact: true }).click();
      await waitForStatus(page, (s) => s.speed === '2', 'speed 2×', 3000);
      await page.locator('#rp-play').click();
      // The clock's rate, measured in the page: when (performance.now) and where the drawn
      // cursor is each time a frame moves it, over 1.5 s. Software rendering under load
      // draws a few frames a second, so the rate is taken between the first and the last
      // frame seen rather than from the click (whose first frame may come late).
      const moves = await page.evaluate(async () => {
        const el = document.getElementById('status');
        const seen = [];
        let last = el.dataset.t;
        const start = performance.now();
        while (performance.now() - start < 1500) {
          await new Promise((r) => setTimeout(r, 5));
          if (el.dataset.t !== last) {
            last = el.dataset.t;
            seen.push([performance.now(), Number(last)]);
          }
        }
        return seen;
      });
      s = await status(page);
      assert(moves.length >= 2, `at 2×, the cursor moved in ${moves.length} frames of 1.5 s`);
      const [[w0, t0s], [w1, t1s]] = [moves[0], moves[moves.length - 1]];
      const rate = (t1s - t0s) / ((w1 - w0) / 1000);
      console.log(`  ${backend}: at 2× the cursor ran at ${rate.toFixed(2)}× over ${moves.length} frames (${(w1 - w0).toFixed(0)} ms)`);
      assert(Math.abs(rate - 2) < 0.2 && s.speed === '2', `at 2× the cursor ran at ${rate.toFixed(3)}× (${JSON.stringify(moves)})`);
      assert(/t = \d+\.\d s/.test(s.text), `status: ${s.text}`);
      await page.screenshot({ path: join(SCREENSHOT_DIR, `replay-playing-${backend}.png`) });
    });

    await context.close();
    context = undefined;
  }

  await check('a revoked share link says it was revoked or never existed (404 from the API)', async () => {
    const revoked = await api(base, 'DELETE', `/api/shares/${share.token}`);
    assert(revoked.status === 204, `revoke: ${revoked.status}`);
    const gone = await api(base, 'GET', `/api/shared/${share.token}`);
    assert(gone.status === 404, `the API still answers ${gone.status}`);
    context = await launch('webgl2');
    const page = await context.newPage();
    await page.goto(`${base}${share.url}?backend=webgl2`);
    const s = await waitForStatus(page, (s) => s.state === 'not-found', 'not found');
    assert(s.text === 'this link was revoked or never existed', `status: ${s.text}`);
    const notice = await page.evaluate(() => !document.getElementById('notice').hidden
      && document.getElementById('notice-title').textContent);
    assert(/revoked or never existed/.test(notice || ''), `notice: ${notice}`);
    await page.screenshot({ path: join(SCREENSHOT_DIR, 'replay-revoked.png') });
    // A token that cannot exist never reaches the API.
    await page.goto(`${base}/s/not-a-token?backend=webgl2`);
    await waitForStatus(page, (s) => s.state === 'not-found', 'not found (malformed token)');
    await context.close();
    context = undefined;
  });

  // The live page with the sessions panel open (in `context`, closed by the caller).
  const openPanel = async () => {
    context = await launch('webgl2');
    const page = await context.newPage();
    await page.setViewportSize({ width: 1400, height: 860 });
    await page.goto(`${base}/?backend=webgl2`);
    await waitForStatus(page, (s) => s.connected === 'true', 'live view connected');
    if (await page.locator('#panel').isHidden()) await page.locator('#panel-toggle').click();
    return page;
  };

  await check('the sessions panel records, lists, opens the replay and shares', async () => {
    const page = await openPanel();
    await page.locator('#lib-list li.session').first().waitFor({ timeout: 10000 });
    await page.locator('#rec-trainee').fill('Panel Trainee');
    await page.locator('#rec-task').selectOption('suturing');
    await page.locator('#rec-notes').fill('from the panel');
    await page.locator('#rec-expert').check();
    await page.locator('#rec-start').click();
    await page.locator('#rec-indicator').waitFor({ state: 'visible', timeout: 5000 });
    await page.waitForTimeout(2200);
    await page.screenshot({ path: join(SCREENSHOT_DIR, 'sessions-recording.png') });
    await page.locator('#rec-stop').click();
    await page.locator('#rec-indicator').waitFor({ state: 'hidden', timeout: 5000 });
    const rows = page.locator('#lib-list li.session');
    await page.waitForFunction(() => document.querySelectorAll('#lib-list li.session').length === 2, null, { timeout: 10000 });
    const first = rows.first();
    const text = await first.textContent();
    assert(/Panel Trainee/.test(text) && /suturing/.test(text) && /expert/.test(text), `newest row: ${text}`);
    const listed = (await api(base, 'GET', '/api/sessions')).json;
    const mine = listed.find((s) => s.trainee === 'Panel Trainee');
    assert(mine && mine.task === 'suturing' && mine.expert === true && mine.notes === 'from the panel'
      && mine.devices.length === 2 && mine.devices.map((d) => d.device_id).join() === '0,1'
      // Each device's mode and geometry as the live view tracked it, for the replay.
      && mine.devices.every((d) => d.mode === 'instrument' && d.geometry.shaft_axis === 'x'
        && d.geometry.sensor_to_tip_m === 0.4 && d.geometry.port_m.length === 3),
    `the bridge has ${JSON.stringify(mine)}`);
    const exports = await first.locator('a[download]').evaluateAll((links) => links.map((a) => a.getAttribute('href')));
    assert(exports.length === 3 && exports.every((href) => href.startsWith(`/api/sessions/${mine.id}/`)), `exports ${exports}`);
    const report = await first.getByRole('link', { name: 'Report' }).getAttribute('href');
    assert(report === `/report/${mine.id}`, `report link ${report}`);
    const csv = await fetch(`${base}${exports[0]}`);
    assert(csv.status === 200 && (await csv.text()).startsWith('device,time_s,'), `CSV export: ${csv.status}`);
    // Filters.
    await page.locator('#f-trainee').fill('test');
    await page.waitForFunction(() => document.querySelectorAll('#lib-list li.session').length === 1);
    assert(/Test Trainee/.test(await rows.first().textContent()), 'trainee filter');
    await page.locator('#f-trainee').fill('');
    await page.locator('#f-sort').selectOption('oldest');
    await page.waitForFunction(() => /Test Trainee/.test(document.querySelector('#lib-list li.session').textContent));
    await page.locator('#f-sort').selectOption('newest');
    // Share from the panel: the absolute link appears (and is copied where the browser lets it).
    await page.waitForFunction(() => /Panel Trainee/.test(document.querySelector('#lib-list li.session').textContent));
    await rows.first().getByRole('button', { name: 'Share' }).click();
    const field = rows.first().locator('input[data-share]');
    await field.waitFor({ timeout: 5000 });
    const url = await field.inputValue();
    assert(url.startsWith(`${base}/s/`) && url.length === `${base}/s/`.length + 43, `share link ${url}`);
    const shared = await api(base, 'GET', `/api/shared/${url.slice(-43)}`);
    assert(shared.status === 200 && shared.json.trainee === 'Panel Trainee' && shared.json.notes === undefined,
      `the link opens ${JSON.stringify(shared.json)}`);
    await page.waitForTimeout(300);
    await page.screenshot({ path: join(SCREENSHOT_DIR, 'sessions-panel.png') });
    // Replay from the list: the lab's own view, with the panel and a way back to live.
    await rows.first().getByRole('link', { name: 'Replay' }).click();
    const s = await waitForStatus(page, (s) => s.state === 'ready', 'replay from the list');
    assert(/^replay · Panel Trainee · suturing · t = /.test(s.text), `status: ${s.text}`);
    assert(await page.locator('#live-link').isVisible(), 'a link back to the live view');
    await page.screenshot({ path: join(SCREENSHOT_DIR, 'replay-from-list.png') });
    await context.close();
    context = undefined;
  });

  await check('a session deleted from the panel goes to the trash and is restored from it', async () => {
    const page = await openPanel();
    const rows = page.locator('#lib-list li.session');
    await page.waitForFunction(() => document.querySelectorAll('#lib-list li.session').length === 2, null, { timeout: 10000 });
    assert(await page.locator('#trash').isHidden(), 'no trash while nothing is deleted');
    let question = '';
    page.once('dialog', (d) => { question = d.message(); d.accept(); });
    const row = rows.filter({ hasText: 'Panel Trainee' });
    const id = await row.getAttribute('data-id');
    await row.getByRole('button', { name: 'Delete' }).click();
    await page.waitForFunction(() => document.querySelectorAll('#lib-list li.session').length === 1, null, { timeout: 5000 });
    assert(/restored for 30 days/.test(question), `the question: ${question}`);
    const trashed = page.locator('#trash-list li');
    await trashed.first().waitFor({ state: 'attached', timeout: 5000 });
    assert(await page.locator('#trash').isVisible(), 'the trash is shown');
    const text = await trashed.first().textContent();
    assert(/Panel Trainee/.test(text) && /for good/.test(text), `trash row: ${text}`);
    assert((await api(base, 'GET', `/api/sessions/${id}`)).status === 404, 'gone from the API');
    await page.locator('#trash summary').click();
    await trashed.first().getByRole('button', { name: 'Restore' }).click();
    await page.waitForFunction(() => document.querySelectorAll('#lib-list li.session').length === 2, null, { timeout: 5000 });
    await page.locator('#trash').waitFor({ state: 'hidden', timeout: 5000 });
    const back = await api(base, 'GET', `/api/sessions/${id}`);
    assert(back.status === 200 && back.json.trainee === 'Panel Trainee', `restored: ${back.status}`);
    await context.close();
    context = undefined;
  });

  await check('beyond loopback, the page signs in with the ?token= lab token, strips it from the address bar, keeps only an HttpOnly cookie and records with it', async () => {
    const labDir = mkdtempSync(join(tmpdir(), 'laptrace-lab-'));
    const lab = startBridge(['--simulate', '--data-dir', labDir], '0.0.0.0:0');
    try {
      const labBase = `http://127.0.0.1:${new URL(await lab.url).port}`;
      const token = readFileSync(join(labDir, 'lab-token'), 'utf8').trim();
      const refused = await api(labBase, 'POST', '/api/sessions', { trainee: 'no token' });
      assert(refused.status === 401, `a write without the token: ${refused.status}`);
      const unread = await api(labBase, 'GET', '/api/sessions');
      assert(unread.status === 401, `a read without the token: ${unread.status}`);
      context = await launch('webgl2');
      const page = await context.newPage();
      await page.goto(`${labBase}/?token=${encodeURIComponent(token)}&backend=webgl2`);
      await page.waitForFunction(() => document.title === 'LapTrace');
      assert(page.url() === `${labBase}/?backend=webgl2`, `address bar: ${page.url()}`);
      const stored = await page.evaluate(() => JSON.stringify({ ...localStorage }));
      assert(!stored.includes(token), 'the page keeps no token');
      const cookies = await context.cookies(labBase);
      const session = cookies.find((c) => c.name === 'laptrace_lab');
      assert(session && session.httpOnly && session.sameSite === 'Strict' && session.value !== token,
        `the session cookie: ${JSON.stringify(cookies)}`);
      assert(!(await page.evaluate(() => document.cookie)).includes('laptrace_lab'), 'the cookie is HttpOnly');
      // A later visit without it in the URL still writes.
      await page.goto(`${labBase}/?backend=webgl2`);
      if (await page.locator('#panel').isHidden()) await page.locator('#panel-toggle').click();
      await page.locator('#rec-start:not([disabled])').waitFor({ timeout: 10000 });
      await page.locator('#rec-trainee').fill('Lab Trainee');
      await page.locator('#rec-start').click();
      await page.locator('#rec-indicator').waitFor({ state: 'visible', timeout: 5000 });
      await page.locator('#rec-stop').click();
      await page.locator('#rec-indicator').waitFor({ state: 'hidden', timeout: 5000 });
      const message = await page.locator('#rec-message').textContent();
      assert(!/token/.test(message), `message: ${message}`);
      // The sign-in form works without the app: a wrong token is refused, the right one signs in.
      const formPage = await context.newPage();
      await context.clearCookies();
      await formPage.goto(`${labBase}/login`);
      await formPage.locator('#token').fill(token);
      await formPage.locator('button[type=submit]').click();
      await formPage.waitForURL(`${labBase}/`);
      assert((await context.cookies(labBase)).some((c) => c.name === 'laptrace_lab'), 'the form signs in');
      await context.close();
      context = undefined;
    } finally {
      await stopBridge(lab.child);
      rmSync(labDir, { recursive: true, force: true });
    }
  });

  // A short session whose recording file (DIR/sessions/<id>.ltraw, docs/SESSIONS-API.md)
  // is then replaced by a synthetic long one: the bridge serves it like any recording.
  // Free mode on both backends; instrument mode (the session says so for its device, as the
  // page's settings would) on one: what a replay costs per sample, end to end.
  const longReplay = async ({ label, minutes, devices, backends }) => {
    const started = await api(base, 'POST', '/api/sessions', { trainee: 'Long Session', task: TASK, devices });
    assert(started.status === 201, `start: ${started.status}`);
    await new Promise((r) => setTimeout(r, 500));
    const stopped = await api(base, 'POST', `/api/sessions/${started.json.id}/stop`);
    assert(stopped.status === 200, `stop: ${stopped.status}`);
    const bytes = longRecording(minutes);
    const file = join(dataDir, 'sessions', `${started.json.id}.ltraw`);
    assert(existsSync(file), `no recording at ${file}`);
    writeFileSync(file, bytes);
    const made = await api(base, 'POST', `/api/sessions/${started.json.id}/shares`);
    assert(made.status === 201, `share: ${made.status}`);
    for (const backend of backends) {
      context = await launch(backend);
      const page = await context.newPage();
      page.on('console', (m) => consoleLines.push(`[long ${backend} ${m.type()}] ${m.text()}`));
      const t0 = Date.now();
      await page.goto(`${base}${made.json.url}?backend=${backend}`);
      await page.waitForFunction(() => document.getElementById('view').dataset.replayDrawnMs, null, { timeout: 180000 });
      const wallMs = Date.now() - t0;
      const t = await page.evaluate(() => {
        const d = document.getElementById('view').dataset;
        return { fetched: d.replayFetchedMs, tracked: d.replayTrackedMs, drawn: d.replayDrawnMs, samples: d.replaySamples, points: d.replayPoints };
      });
      const s = await status(page);
      const perSampleUs = (1000 * (Number(t.tracked) - Number(t.fetched))) / Number(t.samples);
      console.log(`  ${backend}, ${label}: ${minutes} min (${(bytes.length / 1e6).toFixed(1)} MB, ${t.samples} samples, ${t.points} path points): `
        + `fully drawn ${t.drawn} ms after navigation (fetched at ${t.fetched} ms, tracked at ${t.tracked} ms: `
        + `${perSampleUs.toFixed(1)} µs per sample); ${wallMs} ms wall clock from goto`);
      assert(Number(t.samples) === minutes * 60000, `samples ${t.samples}`);
      assert(Math.abs(Number(s.duration) - minutes * 60) < 1, `duration ${s.duration}`);
      assert(/^replay · Long Session · peg transfer · t = /.test(s.text), `status: ${s.text}`);
      if (devices.length) {
        const card = await page.evaluate(() => ({ ...document.querySelector('#instrument-list .instrument').dataset }));
        assert(card.mode === 'instrument' && card.calibration === 'calibrated', `card at the end: ${JSON.stringify(card)}`);
      }
      await page.screenshot({ path: join(SCREENSHOT_DIR, `replay-long-${label.replace(' ', '-')}-${backend}.png`), timeout: 90000 });
      await context.close();
      context = undefined;
    }
  };

  await check(`time from opening the share link of a ${LONG_MINUTES}-minute session to its fully drawn path`, async () => {
    await longReplay({ label: 'free mode', minutes: LONG_MINUTES, devices: [], backends: ['webgl2', 'webgpu'] });
  });

  await check(`the same for a ${INSTRUMENT_MINUTES}-minute session in instrument mode`, async () => {
    await longReplay({
      label: 'instrument mode',
      minutes: INSTRUMENT_MINUTES,
      devices: [{ device_id: 0, mode: 'instrument', geometry: { shaft_axis: 'x', sensor_to_tip_m: 0.4 } }],
      backends: ['webgl2'],
    });
  });
} finally {
  if (counts.failed) console.log(consoleLines.slice(-40).join('\n'));
  if (context) await context.close();
  await stopBridge(bridge.child);
  rmSync(dataDir, { recursive: true, force: true });
}
console.log(`\nbrowser tests: ${counts.passed} passed, ${counts.failed} failed`);
process.exit(counts.failed ? 1 : 0);
