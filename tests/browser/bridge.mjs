// Starting the real `laptrace serve` on a free port and reading the URL it prints.
import { execFileSync, spawn } from 'node:child_process';
import { existsSync } from 'node:fs';
import { dirname, join, resolve } from 'node:path';

/// `args` go after `serve --listen <listen>` (e.g. `['--simulate', '--data-dir', dir]`).
export function startBridge(args, listen = '127.0.0.1:0') {
  const bin = process.env.LAPTRACE_BIN;
  if (!bin) throw new Error('LAPTRACE_BIN is not set (cargo xtask test sets it)');
  const child = spawn(bin, ['serve', '--listen', listen, ...args], {
    stdio: ['ignore', 'pipe', 'inherit'],
  });
  const url = new Promise((resolve, reject) => {
    let out = '';
    const timer = setTimeout(() => reject(new Error(`no URL from laptrace serve; it printed: ${out}`)), 15000);
    child.stdout.on('data', (chunk) => {
      out += chunk;
      const m = out.match(/http:\/\/[^\s]+/);
      if (m) { clearTimeout(timer); resolve(m[0].replace(/\/$/, '')); }
    });
    child.on('exit', (code) => reject(new Error(`laptrace serve exited (${code}) before printing its URL: ${out}`)));
  });
  return { child, url };
}

/// Stops a bridge started by `startBridge` and waits until it has exited.
export function stopBridge(child, signal = 'SIGTERM') {
  if (child.exitCode !== null || child.signalCode !== null) return Promise.resolve();
  return new Promise((resolve) => {
    child.once('exit', () => resolve());
    child.kill(signal);
  });
}

/// `method path` on the bridge at `base`, with `body` as JSON: the status, the answer parsed
/// as JSON (or its text when it is not JSON, `null` when empty) and the headers.
export async function api(base, method, path, body) {
  const res = await fetch(`${base}${path}`, {
    method,
    headers: body ? { 'content-type': 'application/json' } : {},
    body: body ? JSON.stringify(body) : undefined,
  });
  const text = await res.text();
  let json = null;
  try { json = text ? JSON.parse(text) : null; } catch { json = text; }
  return { status: res.status, json, headers: res.headers };
}

/// The built example `name` of package `pkg` (next to LAPTRACE_BIN, or `$envVar`), built
/// now if it is not there: the tests' generators of recordings and sessions.
export function exampleBin(pkg, name, envVar) {
  const bin = process.env[envVar]
    || join(dirname(resolve(process.env.LAPTRACE_BIN)), 'examples', name);
  if (!existsSync(bin)) {
    execFileSync('cargo', ['build', '--quiet', '-p', pkg, '--example', name],
      { cwd: resolve('../..'), stdio: 'inherit' });
  }
  return bin;
}
