// Real-browser test of the lidar-focusd web page (web/src), served by the daemon's web
// listener and driven in Debian's Chromium through playwright-core.
//
//   node tests/web/page_test.mjs --bin-dir DIR --work-dir DIR [--screenshots DIR]
//
// --bin-dir holds lidar-focusd and lidarctl; --work-dir receives the daemon's state, its
// log and the token file (its previous content there is replaced); --screenshots, when
// given, receives web-calibration.png (taken while a calibration runs) and
// web-after-calibration.png (full page, 1366 px wide).
//
// The test starts a simulated daemon with its web listener on a free loopback port, opens
// the page, and checks, against an independent client (lidarctl over the Unix socket):
//   1. the daemon serves web/src (and uPlot) as they are in the tree, and the page loads
//      with no console error, page error or failed request;
//   2. a read-only page has no control and the daemon refuses it a control method (-32002);
//   3. the latest-profile plot holds exactly the photon counts of the Licel file that an
//      acquisition wrote (parsed here, from docs/HARDWARE.md "Licel raw data files");
//   4. a calibration's progress shows while it runs, and its s0 (focus history) shows after;
//   5. a wrong token is refused; the right one brings the controls, and Disarm asks for
//      confirmation (Cancel sends nothing, Confirm disarms the laser);
//   6. the page reconnects by itself to a restarted daemon, re-reads the status and gets
//      its controls back;
//   7. the page never re-reads a method more often than once per second.
//
// Exit status: 0 pass, 1 fail (what failed and why is printed), 77 skip (no Chromium or no
// web/node_modules/playwright-core: `npm ci --prefix web`). Only node builtins and
// playwright-core are used. Every process started here is stopped at the end, on a failure
// and on the whole-test timeout.

import { execFile, spawn } from 'node:child_process';
import { randomBytes } from 'node:crypto';
import fs from 'node:fs';
import http from 'node:http';
import { createRequire } from 'node:module';
import net from 'node:net';
import os from 'node:os';
import path from 'node:path';
import { setTimeout as sleep } from 'node:timers/promises';
import { fileURLToPath } from 'node:url';

const EXIT_PASS = 0;
const EXIT_FAIL = 1;
const EXIT_SKIP = 77;
const WHOLE_TEST_TIMEOUT_MS = 240_000;
const CHROMIUM = '/usr/bin/chromium';
const VIEWPORT = { width: 1366, height: 768 };

const repo = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..', '..');
const playwrightDir = path.join(repo, 'web', 'node_modules', 'playwright-core');

// -----------------------------------------------------------------------------------------
// Arguments

function parseArgs(argv) {
  const opts = { binDir: null, workDir: null, screenshots: null };
  const names = { '--bin-dir': 'binDir', '--work-dir': 'workDir', '--screenshots': 'screenshots' };
  for (let i = 0; i < argv.length; i++) {
    let [flag, value] = argv[i].split(/=(.*)/s, 2);
    if (!(flag in names)) usage(`unknown argument '${argv[i]}'`);
    if (value === undefined) {
      value = argv[++i];
      if (value === undefined) usage(`${flag} needs a value`);
    }
    opts[names[flag]] = path.resolve(value);
  }
  if (!opts.binDir || !opts.workDir) usage('--bin-dir and --work-dir are required');
  return opts;
}

function usage(why) {
  console.error(`page_test: ${why}`);
  console.error('usage: node tests/web/page_test.mjs --bin-dir DIR --work-dir DIR [--screenshots DIR]');
  process.exit(EXIT_FAIL);
}

// -----------------------------------------------------------------------------------------
// Reporting

class CheckFailure extends Error {}

const passed = [];
let currentCheck = 'setup';

/** Runs one check: prints PASS with its summary, or lets the failure end the test. */
async function check(name, body) {
  currentCheck = name;
  const started = Date.now();
  const summary = await body();
  const seconds = ((Date.now() - started) / 1000).toFixed(1);
  passed.push(name);
  console.log(`PASS ${name} (${seconds} s): ${summary}`);
}

function fail(message) {
  throw new CheckFailure(message);
}

function info(message) {
  console.log(`     ${message}`);
}

/**
 * Calls `probe` until it returns a truthy value (returned), every `intervalMs`; fails with
 * `what` (and the last value or error seen) after `timeoutMs`.
 */
async function waitFor(what, probe, { timeoutMs = 10_000, intervalMs = 100 } = {}) {
  const deadline = Date.now() + timeoutMs;
  let lastSeen;
  for (;;) {
    try {
      const value = await probe();
      if (value) return value;
      lastSeen = value;
    } catch (err) {
      if (err instanceof CheckFailure) throw err; // a definite failure, not a "not yet"
      lastSeen = err instanceof Error ? err.message : err;
    }
    if (Date.now() > deadline) {
      fail(`timed out after ${timeoutMs / 1000} s waiting for ${what}` +
        (lastSeen !== undefined ? ` (last seen: ${JSON.stringify(lastSeen)})` : ''));
    }
    await sleep(intervalMs);
  }
}

// -----------------------------------------------------------------------------------------
// Processes: the daemon and lidarctl

/** Children still running, stopped by cleanup whatever happens. */
const children = new Set();

function track(child) {
  children.add(child);
  child.once('exit', () => children.delete(child));
  return child;
}

class Daemon {
  constructor(binDir, args, logPath) {
    this.exe = path.join(binDir, 'lidar-focusd');
    this.args = args;
    this.logPath = logPath;
    this.lines = [];
    this.child = null;
    this.exit = null; // {code, signal} once it ended
  }

  start() {
    const log = fs.createWriteStream(this.logPath, { flags: 'a' });
    this.exit = null;
    const child = track(spawn(this.exe, this.args, { stdio: ['ignore', 'pipe', 'pipe'] }));
    this.child = child;
    let pendingText = '';
    const onData = (chunk) => {
      log.write(chunk);
      pendingText += chunk.toString('utf8');
      const parts = pendingText.split('\n');
      pendingText = parts.pop();
      this.lines.push(...parts);
    };
    child.stdout.on('data', onData);
    child.stderr.on('data', onData);
    this.exited = new Promise((resolve) => {
      child.once('exit', (code, signal) => {
        this.exit = { code, signal };
        log.end();
        resolve(this.exit);
      });
    });
    child.once('error', (err) => {
      this.lines.push(`spawn error: ${err.message}`);
    });
  }

  running() {
    return this.child !== null && this.exit === null;
  }

  tail(n = 15) {
    return this.lines.slice(-n).map((l) => `       | ${l}`).join('\n');
  }

  /** SIGTERM, then SIGKILL if it has not ended within `graceMs`. */
  async stop(graceMs = 10_000) {
    if (!this.running()) return this.exit;
    this.child.kill('SIGTERM');
    const ended = await Promise.race([this.exited, sleep(graceMs).then(() => null)]);
    if (ended === null) {
      this.child.kill('SIGKILL');
      await this.exited;
      fail(`lidar-focusd did not end within ${graceMs / 1000} s of SIGTERM (killed)`);
    }
    return this.exit;
  }
}

/** Runs lidarctl; resolves {code, stdout, stderr} (never rejects for a non-zero exit). */
function runCtl(ctx, args, timeoutMs = 120_000) {
  return new Promise((resolve) => {
    const child = execFile(ctx.lidarctl, ['--socket', ctx.socket, ...args],
      { timeout: timeoutMs, maxBuffer: 64 * 1024 * 1024 },
      (err, stdout, stderr) => {
        const code = err ? (typeof err.code === 'number' ? err.code : -1) : 0;
        resolve({ code, stdout, stderr, killed: Boolean(err && err.killed) });
      });
    track(child);
  });
}

/**
 * lidarctl --json ARGS: the parsed result. An operation refused as busy (a monitor cycle
 * of the daemon runs) is tried again, for up to a minute.
 */
async function ctlJson(ctx, args, { timeoutMs = 120_000 } = {}) {
  const deadline = Date.now() + 60_000;
  for (;;) {
    const r = await runCtl(ctx, ['--json', ...args], timeoutMs);
    if (r.code === 0) {
      try {
        return JSON.parse(r.stdout);
      } catch (err) {
        fail(`lidarctl ${args.join(' ')}: output is not JSON: ${r.stdout.slice(0, 300)}`);
      }
    }
    if (/-32001|busy/.test(r.stderr) && Date.now() < deadline) {
      await sleep(500);
      continue;
    }
    fail(`lidarctl ${args.join(' ')} failed (exit ${r.code}${r.killed ? ', timed out' : ''}): ${r.stderr.trim()}`);
  }
}

async function freePort() {
  return new Promise((resolve, reject) => {
    const server = net.createServer();
    server.once('error', reject);
    server.listen(0, '127.0.0.1', () => {
      const { port } = server.address();
      server.close(() => resolve(port));
    });
  });
}

/** GET url: resolves {status, headers, body (a Buffer)} or rejects (connection refused, ...). */
function httpGet(url, timeoutMs = 2000) {
  return new Promise((resolve, reject) => {
    const req = http.get(url, { timeout: timeoutMs }, (res) => {
      const chunks = [];
      res.on('data', (chunk) => chunks.push(chunk));
      res.on('end', () => resolve({ status: res.statusCode, headers: res.headers, body: Buffer.concat(chunks) }));
    });
    req.on('timeout', () => req.destroy(new Error('timeout')));
    req.on('error', reject);
  });
}

/** Starts the daemon and waits until its web listener serves the page. */
async function startDaemon(ctx) {
  ctx.daemon.start();
  const started = Date.now();
  await waitFor(`the web listener on ${ctx.url}`, async () => {
    if (!ctx.daemon.running()) {
      fail(`lidar-focusd ended (${JSON.stringify(ctx.daemon.exit)}) before its web listener served:\n${ctx.daemon.tail()}`);
    }
    const res = await httpGet(ctx.url);
    return res.status === 200 ? res : null;
  }, { timeoutMs: 20_000, intervalMs: 100 });
  const logged = ctx.daemon.lines.find((l) => l.includes(`web: listening on http://127.0.0.1:${ctx.port}`));
  if (!logged) info(`note: the log has no "web: listening on http://127.0.0.1:${ctx.port}" line (yet)`);
  return Date.now() - started;
}

// -----------------------------------------------------------------------------------------
// Licel raw data file (docs/HARDWARE.md, "Licel raw data files")

/**
 * Parses a Licel raw data file: three header lines (file name; site and times; laser
 * shots and rates with the dataset count), one description line per dataset, a blank
 * line, then each dataset as little-endian 32-bit words (unsigned) followed by CR LF.
 * Every line ends with CR LF.
 */
function parseLicel(buf) {
  let pos = 0;
  const line = (what) => {
    const end = buf.indexOf('\r\n', pos, 'latin1');
    if (end < 0) throw new Error(`Licel file: no CR LF ending the ${what}`);
    const text = buf.toString('latin1', pos, end);
    pos = end + 2;
    return text;
  };
  const name = line('file name line').trim();
  const site = line('site line');
  const lasers = line('laser line').trim().split(/\s+/);
  if (lasers.length < 5) throw new Error(`Licel file: laser line has ${lasers.length} fields`);
  const shots = parseInt(lasers[0], 10);
  const count = parseInt(lasers[4], 10);
  if (!(count >= 1)) throw new Error(`Licel file: dataset count '${lasers[4]}'`);
  const datasets = [];
  for (let i = 0; i < count; i++) {
    const f = line(`dataset line ${i + 1}`).trim().split(/\s+/);
    if (f.length < 16) throw new Error(`Licel file: dataset line ${i + 1} has ${f.length} fields`);
    datasets.push({
      active: Number(f[0]),
      type: Number(f[1]), // 0 analog, 1 photon counting
      bins: parseInt(f[3], 10),
      binWidthM: Number(f[6]),
      wavelength: f[7],
      adcBits: parseInt(f[12], 10),
      shots: parseInt(f[13], 10),
      id: f[15],
    });
  }
  if (line('blank line after the dataset lines') !== '') throw new Error('Licel file: no blank line after the dataset lines');
  for (const d of datasets) {
    const end = pos + 4 * d.bins;
    if (end + 2 > buf.length) throw new Error(`Licel file: dataset ${d.id} truncated`);
    d.words = new Array(d.bins);
    for (let i = 0; i < d.bins; i++) d.words[i] = buf.readUInt32LE(pos + 4 * i);
    pos = end;
    if (buf[pos] !== 0x0d || buf[pos + 1] !== 0x0a) throw new Error(`Licel file: no CR LF after dataset ${d.id}`);
    pos += 2;
  }
  const position = /stage_position_um=([-+0-9.eE]+)/.exec(site);
  return { name, site, shots, positionUm: position ? Number(position[1]) : null, datasets };
}

/** The page's values expected from raw words averaged in groups of `decimation` bins. */
function decimate(words, decimation, points) {
  const out = [];
  for (let j = 0; j < points; j++) {
    const from = j * decimation;
    const to = Math.min(words.length, from + decimation);
    let sum = 0;
    for (let i = from; i < to; i++) sum += words[i];
    out.push(to > from ? sum / (to - from) : NaN);
  }
  return out;
}

// -----------------------------------------------------------------------------------------
// The page

/** Browser-side messages: console errors, page errors and failed requests. */
function watchPage(page, ctx) {
  page.on('console', (msg) => {
    if (msg.type() === 'error') {
      const loc = msg.location();
      ctx.browserErrors.push({ at: Date.now(), kind: 'console error', text: `${msg.text()}${loc?.url ? ` (${loc.url}:${loc.lineNumber})` : ''}` });
    }
  });
  page.on('pageerror', (err) => ctx.browserErrors.push({ at: Date.now(), kind: 'page error', text: err.message }));
  page.on('requestfailed', (req) => ctx.browserErrors.push({ at: Date.now(), kind: 'failed request', text: `${req.url()}: ${req.failure()?.errorText}` }));
}

/**
 * Records, in the page, the time and method of every JSON-RPC request it sends on a
 * WebSocket (window.__pageTestSent), for the rate check: timed by the browser's clock when
 * sent, not when the test process hears of it. Injected by the browser before the page's
 * own scripts (the page's CSP does not apply to it); it only watches.
 */
function recordSentRequests() {
  const sent = [];
  Object.defineProperty(window, '__pageTestSent', { value: sent });
  const send = WebSocket.prototype.send;
  WebSocket.prototype.send = function recordedSend(data) {
    try {
      const msg = JSON.parse(data);
      sent.push({ at: performance.timeOrigin + performance.now(), method: msg.method });
    } catch (err) {
      sent.push({ at: performance.timeOrigin + performance.now(), method: '(not JSON)' });
    }
    return send.call(this, data);
  };
}

/** Browser errors outside the windows where the daemon was deliberately down (when only
    the browser's own "WebSocket connection ... failed" lines are expected). */
function unexpectedErrors(ctx) {
  return ctx.browserErrors.filter((e) => {
    const inDowntime = ctx.downtimes.some(([from, to]) => e.at >= from && e.at <= (to ?? Infinity));
    return !(inDowntime && /WebSocket/i.test(e.text));
  });
}

function assertNoBrowserErrors(ctx, when) {
  const errors = unexpectedErrors(ctx);
  if (errors.length > 0) {
    fail(`${errors.length} browser error(s) ${when}:\n` + errors.map((e) => `       ${e.kind}: ${e.text}`).join('\n'));
  }
}

const text = (page, selector) => page.locator(selector).first().textContent({ timeout: 2000 });

async function controlCount(page) {
  return page.evaluate(() => {
    const box = document.getElementById('controls');
    return box ? box.querySelectorAll('button, input, select').length : 0;
  });
}

/** A number shown as text ("1198.1 um") with its number of decimals. */
function shownNumber(s) {
  const m = /(-?\d+(?:\.(\d+))?)/.exec(s ?? '');
  return m ? { value: Number(m[1]), decimals: m[2] ? m[2].length : 0 } : null;
}

// -----------------------------------------------------------------------------------------
// The checks

/** The files the daemon serves, and where they come from in the tree. */
const SERVED = [
  ['/', 'web/src/index.html'],
  ['/app.js', 'web/src/app.js'],
  ['/style.css', 'web/src/style.css'],
  ['/uPlot.min.js', 'web/node_modules/uplot/dist/uPlot.iife.min.js'],
  ['/uPlot.min.css', 'web/node_modules/uplot/dist/uPlot.min.css'],
  ['/favicon.svg', 'web/src/favicon.svg'],
];

async function checkServedFiles(ctx) {
  const lines = [];
  for (const [url, file] of SERVED) {
    const res = await httpGet(new URL(url, ctx.url).href);
    if (res.status !== 200) fail(`GET ${url} answered ${res.status}`);
    const source = path.join(repo, file);
    if (!fs.existsSync(source)) fail(`${source} is absent`);
    // The daemon compiles the page in: a difference means it was built from other files.
    if (!res.body.equals(fs.readFileSync(source))) {
      fail(`GET ${url} differs from ${file} (${res.body.length} bytes served, ${fs.statSync(source).size} in the tree): lidar-focusd was built from other web files; rebuild it`);
    }
    lines.push(`${url} (${res.headers['content-type']})`);
  }
  return `the daemon serves the tree's ${lines.join(', ')}`;
}

async function checkLoad(ctx) {
  const { page } = ctx;
  const response = await page.goto(ctx.url, { waitUntil: 'load' });
  if (!response || response.status() !== 200) fail(`GET / answered ${response?.status()}`);
  const csp = response.headers()['content-security-policy'] ?? '';
  if (!/default-src 'self'/.test(csp)) info(`note: the page came without the expected Content-Security-Policy (got '${csp}')`);
  await waitFor('the page to connect (window.lidarPage.connected)', () => page.evaluate(() => window.lidarPage?.connected === true));
  await waitFor('the status to show (#state)', async () => {
    const s = (await text(page, '#state'))?.trim();
    return s && s !== '—' ? s : null;
  });
  // Let the initial reads land (each reply renders something) and any late error appear.
  await waitFor('the first reads to be rendered', () => page.evaluate(() => {
    const l = window.lidarPage.last;
    return l.status && l.profile && l.history && l.scan && l.monitor && l.efficiency;
  }));
  await sleep(1000);
  assertNoBrowserErrors(ctx, 'while loading the page');
  const conn = (await text(page, '#conn')).trim();
  if (conn !== 'connected') fail(`#conn shows '${conn}', expected 'connected'`);
  // The build the page talks to: version.get's version and commit, as --version prints them.
  const version = (await text(page, '#version')).trim();
  const { version: v, commit } = await page.evaluate(() => window.lidarPage.last.version);
  if (!commit || version !== `v${v} (${commit}) · API 1`) {
    fail(`#version shows '${version}', expected 'v${v} (${commit}) · API 1'`);
  }
  return `HTTP 200${csp ? ' with CSP' : ''}, connected, state '${(await text(page, '#state')).trim()}', ${version}, no console error`;
}

async function checkReadOnly(ctx) {
  const { page } = ctx;
  const n = await controlCount(page);
  if (n !== 0) fail(`a read-only page has ${n} control element(s) in #controls`);
  const visibleUnlock = await page.locator('#token').isVisible() && await page.locator('#unlock').isVisible();
  if (!visibleUnlock) fail('the read-only page shows no #token field and #unlock button');
  const refusal = await page.evaluate(() => window.lidarPage.call('laser.disarm').then(
    (result) => ({ ok: true, result }), (error) => ({ ok: false, error })));
  if (refusal.ok) fail(`laser.disarm on the read-only page succeeded: ${JSON.stringify(refusal.result)}`);
  if (refusal.error?.code !== -32002) fail(`laser.disarm on the read-only page: expected code -32002, got ${JSON.stringify(refusal.error)}`);
  return `no control in #controls; laser.disarm refused with -32002 ("${refusal.error.message}")`;
}

async function checkProfile(ctx) {
  const { page } = ctx;
  await ctlJson(ctx, ['stage', 'home']);
  await ctlJson(ctx, ['laser', 'arm']);
  const acq = await ctlJson(ctx, ['acquire', '--shots', '200']);
  if (typeof acq.file !== 'string') fail(`lidarctl acquire wrote no file: ${JSON.stringify(acq)}`);
  const licel = parseLicel(fs.readFileSync(acq.file));
  const pc = licel.datasets.filter((d) => d.type === 1);
  if (pc.length === 0) fail(`${acq.file} has no photon-counting dataset`);
  const dataset = pc[0];
  if (dataset.shots !== 200 || licel.shots !== 200) fail(`${acq.file}: ${dataset.shots} shots in the dataset, ${licel.shots} in the header, expected 200`);

  // The daemon pushes the profile (profile.data) after profile.acquired; wait until its plot holds
  // the file's counts (a mismatch is reported from the last comparison).
  let lastMismatch = 'no profile plot yet';
  const compare = async () => {
    const seen = await page.evaluate(() => {
      const p = window.lidarPage.last.profile;
      const plot = window.lidarPage.plots.profile;
      if (!p || !p.available || !plot) return null;
      const index = p.channels.findIndex((c) => c.kind === 'photon_counting');
      if (index < 0) return { noChannel: p.channels.map((c) => c.kind) };
      return {
        index,
        name: p.channels[index].name,
        shots: p.shots,
        bins: p.bins,
        decimation: p.decimation,
        received: p.channels[index].values,
        plotted: plot.data[index + 1],
        label: plot.series[index + 1]?.label,
        x: plot.data[0],
        range: p.range_m,
      };
    });
    if (!seen) return false;
    if (seen.noChannel) {
      lastMismatch = `profile.latest has no photon_counting channel (kinds ${seen.noChannel})`;
      return false;
    }
    const expected = decimate(dataset.words, seen.decimation, seen.range.length);
    const problems = [];
    if (seen.shots !== 200) problems.push(`shots ${seen.shots}`);
    if (seen.bins !== dataset.bins) problems.push(`bins ${seen.bins} vs the file's ${dataset.bins}`);
    if (seen.decimation * seen.range.length < dataset.bins || (seen.decimation - 1) * seen.range.length > dataset.bins) {
      problems.push(`${seen.range.length} points of ${seen.decimation} bins for ${dataset.bins} bins`);
    }
    if (seen.label !== seen.name) problems.push(`plot series label '${seen.label}' vs channel '${seen.name}'`);
    if (seen.plotted?.length !== expected.length || seen.received?.length !== expected.length) {
      problems.push(`lengths: plotted ${seen.plotted?.length}, received ${seen.received?.length}, expected ${expected.length}`);
    } else {
      const tolerance = (e) => (seen.decimation === 1 ? 0 : 1e-9 * Math.max(1, Math.abs(e)));
      for (let j = 0; j < expected.length && problems.length < 3; j++) {
        const e = expected[j];
        // On the log plot a count of zero is a gap (null); any other count is plotted as is.
        const plottedOk = e > 0 ? Math.abs(seen.plotted[j] - e) <= tolerance(e) : seen.plotted[j] === null;
        const receivedOk = Math.abs(seen.received[j] - e) <= tolerance(e);
        if (!plottedOk || !receivedOk) problems.push(`point ${j}: file ${e}, received ${seen.received[j]}, plotted ${seen.plotted[j]}`);
      }
      for (let j = 0; j < expected.length; j++) {
        if (seen.x[j] !== seen.range[j]) {
          problems.push(`x of point ${j}: ${seen.x[j]} vs range_m ${seen.range[j]}`);
          break;
        }
      }
    }
    if (problems.length) {
      lastMismatch = problems.join('; ');
      return false;
    }
    return seen;
  };
  let seen;
  try {
    seen = await waitFor('the profile plot to hold the acquired file', compare, { timeoutMs: 15_000, intervalMs: 250 });
  } catch (err) {
    fail(`the profile plot does not hold ${acq.file} (dataset ${dataset.id}): ${lastMismatch}`);
  }
  const rc = await page.evaluate(() => {
    const plot = window.lidarPage.plots.rangeCorrected;
    return plot ? plot.data.slice(1).map((s) => s.filter((v) => v !== null).length) : null;
  });
  if (!rc || !rc.some((n) => n > 0)) fail(`the range-corrected plot holds no positive value (${JSON.stringify(rc)})`);
  const total = dataset.words.reduce((a, b) => a + b, 0);
  return `${path.basename(acq.file)} dataset ${dataset.id}: ${dataset.bins} bins, ${total} counts = channel '${seen.name}' ` +
    `(decimation ${seen.decimation}, ${seen.range.length} points) exactly; range-corrected plot has ${rc.join('/')} positive points`;
}

async function checkCalibration(ctx) {
  const { page } = ctx;
  const calibrating = runCtl(ctx, ['--json', 'focus', 'calibrate'], 180_000);
  // While it runs: the progress shows (and the screenshot is taken then).
  let progressSeen = null;
  try {
    await page.waitForSelector('#operation[data-kind="calibrate"]:not([hidden])', { timeout: 60_000, state: 'visible' });
    const snapshot = async () => {
      progressSeen = { step: (await text(page, '#op-step')).trim(), bar: await page.locator('#op-bar').evaluate((b) => b.value) };
      if (ctx.screenshots) {
        await page.screenshot({ path: path.join(ctx.screenshots, 'web-calibration.png'), fullPage: true });
      }
    };
    await snapshot();
    // A picture further into the scan, when the calibration lasts long enough for one.
    const further = await page.waitForFunction(() => {
      const box = document.getElementById('operation');
      return !box.hidden && box.dataset.kind === 'calibrate' && document.getElementById('op-bar').value >= 0.3;
    }, null, { timeout: 30_000, polling: 50 }).then(() => true, () => false);
    if (further) await snapshot();
  } catch (err) {
    const r = await calibrating;
    fail(`no calibration progress showed (#operation with data-kind="calibrate") while it ran: ${err.message.split('\n')[0]}; lidarctl exit ${r.code}: ${r.stderr.trim().slice(-300)}`);
  }
  const r = await calibrating;
  if (r.code !== 0) fail(`lidarctl focus calibrate failed (exit ${r.code}): ${r.stderr.trim().slice(-300)}`);
  const history = await ctlJson(ctx, ['focus', 'history', '--limit', '1']);
  const newest = history.calibrations?.[0];
  if (!newest || typeof newest.s0_um !== 'number') fail(`focus history has no s0: ${JSON.stringify(history).slice(0, 300)}`);

  let shown = null;
  await waitFor(`#calib-s0 to show s0 = ${newest.s0_um} um`, async () => {
    shown = shownNumber(await text(page, '#calib-s0'));
    if (!shown) return false;
    return Math.abs(shown.value - newest.s0_um) <= 0.5 * 10 ** -shown.decimals + 1e-9;
  }, { timeoutMs: 10_000 }).catch(() => fail(`#calib-s0 shows ${JSON.stringify(shown)}, lidarctl focus history says s0 ${newest.s0_um} um`));

  // The scan plot (one measured and one model series per position) and the history plot.
  const plots = await waitFor('the scan and history plots', () => page.evaluate(() => {
    const { scan, history } = window.lidarPage.plots;
    const last = window.lidarPage.last;
    if (!scan || !history || !last.scan?.available) return null;
    return {
      scanSeries: scan.series.length - 1,
      positions: last.scan.positions.length,
      scanS0: last.scan.s0_um,
      historyPoints: history.data[0].length,
      operationHidden: document.getElementById('operation').hidden,
    };
  }));
  if (plots.scanSeries !== 2 * plots.positions) fail(`the scan plot has ${plots.scanSeries} series for ${plots.positions} positions`);
  if (Math.abs(plots.scanS0 - newest.s0_um) > 1e-6) info(`note: focus.last_scan s0 ${plots.scanS0} differs from focus.history s0 ${newest.s0_um}`);
  await waitFor('the operation box to close after the calibration', () => page.evaluate(() => document.getElementById('operation').hidden
    || document.getElementById('operation').dataset.kind !== 'calibrate'), { timeoutMs: 10_000 });
  if (ctx.screenshots) {
    await page.screenshot({ path: path.join(ctx.screenshots, 'web-after-calibration.png'), fullPage: true });
  }
  return `progress showed ("${progressSeen.step}", bar ${Number(progressSeen.bar).toFixed(2)}); #calib-s0 '${(await text(page, '#calib-s0')).trim()}' ` +
    `= history s0 ${newest.s0_um.toFixed(3)} um (${newest.verdict}); scan plot ${plots.positions} positions, history ${plots.historyPoints} point(s)` +
    (ctx.screenshots ? '; screenshots taken' : '');
}

async function checkUnlock(ctx) {
  const { page } = ctx;
  // A wrong token: refused (after about a second), still no control.
  await page.fill('#token', 'not-the-operator-token');
  await page.click('#unlock');
  const refused = await waitFor('the wrong token to be refused in #message', async () => {
    const kind = await page.locator('#message').getAttribute('data-kind');
    const t = await text(page, '#message');
    return kind === 'error' && /token refused.*-32002/.test(t) ? t.trim() : null;
  }, { timeoutMs: 10_000 });
  if ((await controlCount(page)) !== 0) fail('controls appeared after a wrong token');

  // The right token: the controls appear.
  await page.fill('#token', ctx.token);
  await page.click('#unlock');
  await page.waitForSelector('#controls button[data-action="disarm"]', { timeout: 10_000 })
    .catch(() => fail('no Disarm control after unlocking with the right token'));
  const role = (await text(page, '#role')).trim();

  const armed = async () => (await ctlJson(ctx, ['status'])).laser?.armed;
  if ((await armed()) !== true) await ctlJson(ctx, ['laser', 'arm']);

  // Disarm, then Cancel in the dialog: nothing is sent.
  await page.click('#controls button[data-action="disarm"]');
  await page.waitForSelector('#confirm-dialog[open]', { timeout: 5000 }).catch(() => fail('Disarm opened no confirmation dialog'));
  await page.click('#confirm-cancel');
  await waitFor('the dialog to close', () => page.evaluate(() => !document.getElementById('confirm-dialog').open), { timeoutMs: 3000 });
  await sleep(500);
  if ((await armed()) !== true) fail('the laser was disarmed although the dialog was cancelled');

  // Disarm, then Confirm: the laser is disarmed.
  await page.click('#controls button[data-action="disarm"]');
  await page.waitForSelector('#confirm-dialog[open]', { timeout: 5000 });
  await page.click('#confirm-ok');
  await waitFor('lidarctl status to show laser.armed false', async () => (await armed()) === false, { timeoutMs: 10_000, intervalMs: 250 });
  const reply = await waitFor('the reply in #message', async () => {
    const t = await text(page, '#message');
    return /laser\.disarm: laser disarmed/.test(t) ? t.trim() : null;
  }, { timeoutMs: 5000 });
  return `wrong token refused ("${refused}"); role '${role}' with ${await controlCount(page)} control elements; ` +
    `Cancel sent nothing; Confirm disarmed the laser ("${reply}")`;
}

async function checkReconnect(ctx) {
  const { page } = ctx;
  const before = await page.evaluate(() => window.lidarPage.last.status?.uptime_s);
  const downFrom = Date.now();
  ctx.downtimes.push([downFrom, null]);
  const exit = await ctx.daemon.stop();
  if (exit.code !== 0) info(`note: lidar-focusd exited with ${JSON.stringify(exit)} on SIGTERM`);

  // Disconnected: the page says so and drops its controls.
  const conn = await waitFor('#conn to show the page is reconnecting', async () => {
    const state = await page.locator('#conn').getAttribute('data-state');
    const t = (await text(page, '#conn')).trim();
    return state !== 'connected' && /reconnecting/.test(t) ? t : null;
  }, { timeoutMs: 10_000 });
  if (await page.evaluate(() => window.lidarPage.connected)) fail('window.lidarPage.connected is still true with the daemon stopped');
  if ((await controlCount(page)) !== 0) fail('the controls stayed after the connection dropped');

  // Let it try (and fail) at least once more, then start the daemon again.
  await sleep(1500);
  const startMs = await startDaemon(ctx);
  const reconnected = Date.now();
  await waitFor('the page to reconnect by itself', () => page.evaluate(() => window.lidarPage.connected
    && document.getElementById('conn').dataset.state === 'connected'), { timeoutMs: 15_000, intervalMs: 100 });
  const reconnectMs = Date.now() - reconnected;
  ctx.downtimes[ctx.downtimes.length - 1][1] = Date.now() + 500;

  // Current status again: the new daemon's (a small uptime), the state lidarctl sees.
  const status = await ctlJson(ctx, ['status']);
  await waitFor(`the page to show the restarted daemon's status (state '${status.state}')`, async () => {
    const s = await page.evaluate(() => ({
      uptime: window.lidarPage.last.status?.uptime_s,
      state: document.getElementById('state').textContent.trim(),
      axes: document.querySelectorAll('#axes-body tr').length,
    }));
    return s.uptime < before && s.state === status.state && s.axes === status.stage.axes.length ? s : null;
  }, { timeoutMs: 10_000 });
  // The token of this tab unlocks the new session.
  await page.waitForSelector('#controls button[data-action="disarm"]', { timeout: 10_000 })
    .catch(() => fail('the controls did not come back after the reconnect (the token of the tab was not used)'));
  const role = (await text(page, '#role')).trim();
  if (role !== 'operator') fail(`#role shows '${role}' after the reconnect`);
  await sleep(500);
  return `stopped: #conn '${conn}', no control; restarted in ${(startMs / 1000).toFixed(1)} s, the page reconnected ` +
    `${(reconnectMs / 1000).toFixed(1)} s later, state '${status.state}', controls back as operator`;
}

async function checkRates(ctx) {
  const sent = await ctx.page.evaluate(() => window.__pageTestSent);
  const watched = ['status.get', 'profile.latest', 'focus.history', 'focus.last_scan', 'model.efficiency', 'monitor.get'];
  const lines = [];
  for (const method of watched) {
    const times = sent.filter((s) => s.method === method).map((s) => s.at);
    let shortest = Infinity;
    for (let i = 1; i < times.length; i++) shortest = Math.min(shortest, times[i] - times[i - 1]);
    // 1 s in the page, by the same clock (a millisecond of rounding allowed).
    if (shortest < 999) fail(`${method} was sent twice within ${shortest.toFixed(1)} ms (the page must not read faster than 1 Hz)`);
    lines.push(`${method} ×${times.length}${Number.isFinite(shortest) ? ` (≥ ${(shortest / 1000).toFixed(2)} s apart)` : ''}`);
  }
  return lines.join(', ');
}

// -----------------------------------------------------------------------------------------
// Main

async function main() {
  const opts = parseArgs(process.argv.slice(2));
  if (!fs.existsSync(CHROMIUM)) {
    console.log(`SKIP: ${CHROMIUM} is absent (apt-get install chromium)`);
    return EXIT_SKIP;
  }
  if (!fs.existsSync(path.join(playwrightDir, 'package.json'))) {
    console.log(`SKIP: ${playwrightDir} is absent (npm ci --prefix ${path.join(repo, 'web')})`);
    return EXIT_SKIP;
  }
  const require = createRequire(path.join(repo, 'web', 'package.json'));
  const { chromium } = require('playwright-core');

  for (const exe of ['lidar-focusd', 'lidarctl']) {
    if (!fs.existsSync(path.join(opts.binDir, exe))) fail(`${path.join(opts.binDir, exe)} is absent`);
  }

  // A fresh work directory: state, token, log. A Unix socket path must fit in 108 bytes.
  fs.mkdirSync(opts.workDir, { recursive: true });
  const stateDir = path.join(opts.workDir, 'state');
  fs.rmSync(stateDir, { recursive: true, force: true });
  let socket = path.join(opts.workDir, 'api.sock');
  if (Buffer.byteLength(socket) > 100) {
    const short = fs.mkdtempSync(path.join(os.tmpdir(), 'lidar-web-'));
    socket = path.join(short, 'api.sock');
    cleanups.push(() => fs.rmSync(short, { recursive: true, force: true }));
  }
  fs.rmSync(socket, { force: true });
  const token = randomBytes(16).toString('hex');
  const tokenFile = path.join(opts.workDir, 'token');
  fs.writeFileSync(tokenFile, `${token}\n`, { mode: 0o600 });
  fs.chmodSync(tokenFile, 0o600);
  const logPath = path.join(opts.workDir, 'lidar-focusd.log');
  fs.writeFileSync(logPath, '');
  if (opts.screenshots) fs.mkdirSync(opts.screenshots, { recursive: true });

  const port = await freePort();
  const args = ['--simulate', '--socket', socket, '--state-dir', stateDir,
    '--set', 'sim.time_scale=20', '--set', 'calibration.budget_shots=40000',
    '--set', 'web.enabled=true', '--set', `web.port=${port}`,
    '--set', `api.operator_token_file=${tokenFile}`];
  const ctx = {
    port,
    url: `http://127.0.0.1:${port}/`,
    socket,
    token,
    lidarctl: path.join(opts.binDir, 'lidarctl'),
    screenshots: opts.screenshots,
    daemon: new Daemon(opts.binDir, args, logPath),
    browserErrors: [],
    downtimes: [],
    page: null,
  };
  cleanups.push(async () => {
    if (ctx.daemon.running()) await ctx.daemon.stop().catch(() => {});
  });
  console.log(`page_test: lidar-focusd from ${opts.binDir}, web on ${ctx.url}, work in ${opts.workDir}`);

  await check('daemon', async () => {
    const ms = await startDaemon(ctx);
    return `lidar-focusd serves ${ctx.url} (after ${(ms / 1000).toFixed(1)} s); log ${logPath}`;
  });

  await check('browser', async () => {
    const browser = await chromium.launch({ executablePath: CHROMIUM, args: ['--no-sandbox'], headless: true });
    cleanups.unshift(() => browser.close().catch(() => {}));
    const browserContext = await browser.newContext({ viewport: VIEWPORT });
    await browserContext.addInitScript(recordSentRequests);
    ctx.page = await browserContext.newPage();
    watchPage(ctx.page, ctx);
    return `${CHROMIUM} ${browser.version()} headless, ${VIEWPORT.width}x${VIEWPORT.height}`;
  });

  await check('served files', () => checkServedFiles(ctx));
  await check('page load', () => checkLoad(ctx));
  await check('read-only', () => checkReadOnly(ctx));
  await check('latest profile', () => checkProfile(ctx));
  await check('calibration', () => checkCalibration(ctx));
  await check('unlock and confirm', () => checkUnlock(ctx));
  await check('reconnect', () => checkReconnect(ctx));
  await check('no fast polling', () => checkRates(ctx));
  await check('no browser error', async () => {
    assertNoBrowserErrors(ctx, 'during the test');
    const tolerated = ctx.browserErrors.length;
    return tolerated ? `${tolerated} WebSocket connection error(s), all while the daemon was stopped` : 'none';
  });
  return EXIT_PASS;
}

/** Cleanup steps, run once, in order (the browser first, then the daemon). */
const cleanups = [];
let cleanedUp = false;

async function cleanup() {
  if (cleanedUp) return;
  cleanedUp = true;
  for (const step of cleanups) {
    try {
      await step();
    } catch (err) {
      console.error(`page_test: cleanup: ${err.message}`);
    }
  }
  // Anything still running (a lidarctl that was waiting): stop it.
  for (const child of children) child.kill('SIGKILL');
}

async function finish(code, why) {
  if (why) console.log(why); // on stdout, in order with the PASS lines
  await cleanup();
  if (code === EXIT_PASS) console.log(`page_test: ${passed.length} passed, 0 failed`);
  else if (code === EXIT_FAIL) console.log(`page_test: ${passed.length} passed, 1 failed`);
  process.exit(code);
}

// Whatever happens, the daemon and the browser do not outlive the test.
process.on('exit', () => {
  for (const child of children) {
    try {
      child.kill('SIGKILL');
    } catch (err) {
      // already gone
    }
  }
});
for (const signal of ['SIGINT', 'SIGTERM']) {
  process.on(signal, () => finish(EXIT_FAIL, `FAIL ${currentCheck}: interrupted by ${signal}`));
}
const wholeTestTimer = setTimeout(() => {
  finish(EXIT_FAIL, `FAIL ${currentCheck}: the whole test took longer than ${WHOLE_TEST_TIMEOUT_MS / 1000} s`);
}, WHOLE_TEST_TIMEOUT_MS);

main().then(
  (code) => {
    clearTimeout(wholeTestTimer);
    return finish(code);
  },
  (err) => {
    clearTimeout(wholeTestTimer);
    const detail = err instanceof CheckFailure ? err.message : (err?.stack ?? String(err));
    return finish(EXIT_FAIL, `FAIL ${currentCheck}: ${detail}`);
  },
);
