// lidar-focusd web page: the operator's view of the instrument in a browser.
//
// It talks to the daemon over one WebSocket at /api with the JSON-RPC 2.0 API of
// proto/API.md (one JSON object per text message), subscribes to every notification and
// keeps the page current from them. Nothing polls: status.get is re-read at most once per
// second, and only after something changed (a notification) or while an operation runs or
// an axis moves. The connection comes back by itself when it drops (backoff 0.5 s doubling
// to 5 s); on reconnect the page re-authenticates with the token entered in this tab (if
// any), re-subscribes and re-reads everything.
//
// Operator controls exist in the DOM only while the session holds the operator role
// (after session.authenticate succeeded on the current connection), and every action asks
// for confirmation in a modal <dialog> first.
//
// The page runs under the daemon's Content-Security-Policy (default-src 'self'): no inline
// script or style, no eval. Element styles set from script (CSSOM), as uPlot does, are
// allowed. uPlot (/uPlot.min.js, loaded before this file) draws every plot.
//
// For tests, window.lidarPage exposes call(method, params), the uPlot instances (plots),
// the last results received (last) and whether the WebSocket is open (connected).

'use strict';

(() => {
  // ---------------------------------------------------------------------------------------
  // Constants

  /** Shortest time between two reads of one method driven by notifications (ms): 1 Hz. */
  const MIN_READ_INTERVAL_MS = 1000;
  /** Reconnect backoff: first delay, doubled after each failed attempt up to the maximum. */
  const RECONNECT_FIRST_MS = 500;
  const RECONNECT_MAX_MS = 5000;
  /** A call that gets no reply within this time is rejected (the daemon replies at once to
      everything the page sends; long operations reply with their id and end later). */
  const CALL_TIMEOUT_MS = 30000;
  /** Error code of the rejections made by this page itself (no connection, timeout). It is
      in the range JSON-RPC leaves to implementations and unused by the daemon. */
  const CLIENT_ERROR_CODE = -32099;
  /** Code the daemon answers for a control method on a read-only session or a wrong token. */
  const NOT_PERMITTED = -32002;
  /** Lines kept in the event log. */
  const LOG_MAX = 200;
  /** Calibrations read for the s0 history plot. */
  const HISTORY_LIMIT = 50;
  /** Ranges of the capture-efficiency curve: 200 log-spaced values from 10 m to 20 km. */
  const EFFICIENCY_Z_M = Array.from({ length: 200 }, (_, i) => 10 * Math.pow(2000, i / 199));
  /** Where the operator token lives while the tab is open (never in localStorage). */
  const TOKEN_KEY = 'lidar-focusd.operator-token';
  /** Series colours, distinct on the dark background. */
  const COLOURS = ['#4fc3f7', '#ffb74d', '#81c784', '#e57373', '#ba68c8',
    '#fff176', '#4db6ac', '#f06292', '#a1887f', '#90a4ae'];
  /** Plot heights (CSS pixels); widths follow the containers. */
  const PLOT_HEIGHT = 230;

  // ---------------------------------------------------------------------------------------
  // Small helpers

  const $ = (id) => document.getElementById(id);

  /** Creates an element with attributes (class, id, data-*, ...) and children (nodes or
      text). Text goes in as text nodes, never as HTML. */
  function el(tag, attrs = {}, ...children) {
    const node = document.createElement(tag);
    for (const [name, value] of Object.entries(attrs)) {
      if (value === undefined || value === null || value === false) continue;
      if (name === 'text') node.textContent = String(value);
      else node.setAttribute(name, value === true ? '' : String(value));
    }
    for (const child of children) {
      if (child === null || child === undefined) continue;
      node.append(child instanceof Node ? child : document.createTextNode(String(child)));
    }
    return node;
  }

  function setText(id, text) {
    const node = $(id);
    if (node && node.textContent !== text) node.textContent = text;
  }

  const isNum = (v) => typeof v === 'number' && Number.isFinite(v);

  /** A number with a fixed number of decimals and an optional unit; '—' when unknown. */
  function fmt(v, decimals, unit = '') {
    if (!isNum(v)) return '—';
    return v.toFixed(decimals) + (unit ? ' ' + unit : '');
  }
  const fmtUm = (v) => fmt(v, 1, 'um');
  const fmtHz = (v) => (isNum(v) ? fmt(v, v >= 100 ? 0 : 2, 'Hz') : '—');
  const fmtInt = (v) => (isNum(v) ? Math.round(v).toLocaleString('en-US') : '—');
  const yesNo = (v) => (v === true ? 'yes' : v === false ? 'no' : '—');

  /** Seconds as "12 s", "3 min 05 s", "1 h 02 min". */
  function fmtDuration(s) {
    if (!isNum(s)) return '—';
    const t = Math.max(0, Math.round(s));
    if (t < 60) return `${t} s`;
    if (t < 3600) return `${Math.floor(t / 60)} min ${String(t % 60).padStart(2, '0')} s`;
    return `${Math.floor(t / 3600)} h ${String(Math.floor((t % 3600) / 60)).padStart(2, '0')} min`;
  }

  /** An ISO-8601 UTC timestamp shown as "2024-05-01 12:00:00Z" (the daemon's times are UTC). */
  function fmtTime(iso) {
    if (typeof iso !== 'string' || iso === '') return '—';
    return iso.replace('T', ' ').replace(/\.\d+Z$/, 'Z');
  }

  /** "12:00:00Z" of a Date (UTC). */
  function clockOf(date) {
    return date.toISOString().slice(11, 19) + 'Z';
  }

  /** Seconds since the epoch of an ISO timestamp (uPlot's time scale unit); null if bad. */
  function epochS(iso) {
    const ms = Date.parse(iso);
    return Number.isFinite(ms) ? ms / 1000 : null;
  }

  /** Values for a log axis: non-positive and non-finite values become null (gaps). */
  const positiveOrNull = (v) => (isNum(v) && v > 0 ? v : null);

  /** Text of a JSON-RPC error object: "message (code C)". A device error's data (the
      driver's error object) adds its category. */
  function errorText(err) {
    if (!err || typeof err !== 'object') return String(err);
    let text = `${err.message ?? 'error'} (code ${err.code})`;
    if (err.data && typeof err.data === 'object' && typeof err.data.category === 'string') {
      text += ` [${err.data.category} ${err.data.code}]`;
    }
    return text;
  }

  // ---------------------------------------------------------------------------------------
  // JSON-RPC over WebSocket, with automatic reconnection

  class RpcConnection {
    /**
     * @param {string} url the WebSocket URL
     * @param {object} handlers onOpen(), onClose(), onNotification(method, params),
     *   onStateChange({state, delayMs}) with state 'connecting' | 'connected' | 'reconnecting'
     */
    constructor(url, handlers) {
      this.url = url;
      this.handlers = handlers;
      this.ws = null;
      this.nextId = 1;
      this.pending = new Map(); // id -> {resolve, reject, timer}
      this.delayMs = RECONNECT_FIRST_MS;
      this.reconnectTimer = null;
      this.reconnectAt = 0;
      this.connected = false;
    }

    start() {
      this.open();
    }

    open() {
      this.reconnectTimer = null;
      this.handlers.onStateChange({ state: 'connecting' });
      let ws;
      try {
        ws = new WebSocket(this.url);
      } catch (e) {
        // A malformed URL (a page not served by the daemon): retry later like a drop.
        this.scheduleReconnect();
        return;
      }
      this.ws = ws;
      ws.addEventListener('open', () => {
        if (ws !== this.ws) return;
        this.connected = true;
        this.delayMs = RECONNECT_FIRST_MS; // a good connection resets the backoff
        this.handlers.onStateChange({ state: 'connected' });
        this.handlers.onOpen();
      });
      ws.addEventListener('message', (event) => {
        if (ws === this.ws) this.receive(event.data);
      });
      // 'error' is always followed by 'close', where the work is done.
      ws.addEventListener('close', () => {
        if (ws !== this.ws) return;
        const wasConnected = this.connected;
        this.ws = null;
        this.connected = false;
        this.failPending('connection closed');
        if (wasConnected) this.handlers.onClose();
        this.scheduleReconnect();
      });
    }

    scheduleReconnect() {
      const delay = this.delayMs;
      this.delayMs = Math.min(this.delayMs * 2, RECONNECT_MAX_MS);
      this.reconnectAt = performance.now() + delay;
      this.handlers.onStateChange({ state: 'reconnecting', delayMs: delay });
      this.reconnectTimer = setTimeout(() => this.open(), delay);
    }

    /** Milliseconds left before the next connection attempt (0 when none is planned). */
    reconnectInMs() {
      return this.reconnectTimer === null ? 0 : Math.max(0, this.reconnectAt - performance.now());
    }

    /** Rejects every call waiting for a reply (the connection is gone). */
    failPending(message) {
      for (const [id, call] of this.pending) {
        clearTimeout(call.timer);
        call.reject({ code: CLIENT_ERROR_CODE, message });
        this.pending.delete(id);
      }
    }

    /**
     * Sends a request; resolves with its result, rejects with the JSON-RPC error object
     * ({code, message, data?}).
     */
    call(method, params) {
      return new Promise((resolve, reject) => {
        if (!this.connected || this.ws === null) {
          reject({ code: CLIENT_ERROR_CODE, message: 'not connected to the daemon' });
          return;
        }
        const id = this.nextId++;
        const request = { jsonrpc: '2.0', id, method };
        if (params !== undefined && params !== null) request.params = params;
        const timer = setTimeout(() => {
          this.pending.delete(id);
          reject({ code: CLIENT_ERROR_CODE, message: `no reply to ${method} within ${CALL_TIMEOUT_MS / 1000} s` });
        }, CALL_TIMEOUT_MS);
        this.pending.set(id, { resolve, reject, timer });
        this.ws.send(JSON.stringify(request));
      });
    }

    receive(text) {
      let msg;
      try {
        msg = JSON.parse(text);
      } catch (e) {
        console.warn('lidar-focusd: a message that is not JSON', text.slice(0, 200));
        return;
      }
      if (msg === null || typeof msg !== 'object' || msg.jsonrpc !== '2.0') return;
      if ('id' in msg && ('result' in msg || 'error' in msg)) {
        const call = this.pending.get(msg.id);
        if (!call) return; // a reply to a call that timed out
        this.pending.delete(msg.id);
        clearTimeout(call.timer);
        if ('error' in msg) call.reject(msg.error);
        else call.resolve(msg.result);
      } else if (typeof msg.method === 'string' && !('id' in msg)) {
        this.handlers.onNotification(msg.method, msg.params ?? {});
      }
    }
  }

  /**
   * Runs an async read on request, never more often than once per interval: requests that
   * come meanwhile (or while the read is in flight) are coalesced into one read made as
   * soon as the interval allows. Reads are made only while `enabled()` says so.
   */
  class ThrottledRead {
    constructor(read, enabled, intervalMs = MIN_READ_INTERVAL_MS) {
      this.read = read;
      this.enabled = enabled;
      this.intervalMs = intervalMs;
      this.lastStart = -Infinity;
      this.inFlight = false;
      this.wanted = false;
      this.timer = null;
    }

    request() {
      this.wanted = true;
      this.pump();
    }

    /** Forgets a wanted read (the connection dropped; the reconnect asks again). */
    cancel() {
      this.wanted = false;
      if (this.timer !== null) clearTimeout(this.timer);
      this.timer = null;
    }

    pump() {
      if (!this.wanted || this.inFlight || this.timer !== null) return;
      if (!this.enabled()) {
        this.wanted = false;
        return;
      }
      const wait = this.lastStart + this.intervalMs - performance.now();
      if (wait > 0) {
        this.timer = setTimeout(() => {
          this.timer = null;
          this.pump();
        }, wait);
        return;
      }
      this.wanted = false;
      this.inFlight = true;
      this.lastStart = performance.now();
      Promise.resolve()
        .then(this.read)
        .catch((err) => {
          if (err instanceof Error) console.error('lidar-focusd: a page bug while rendering', err); // not a reply
          else if (err && err.code !== CLIENT_ERROR_CODE) console.warn('lidar-focusd: read failed', err);
        })
        .finally(() => {
          this.inFlight = false;
          this.pump();
        });
    }
  }

  // ---------------------------------------------------------------------------------------
  // Page state

  const last = {
    status: null, // status.get
    profile: null, // profile.latest
    scan: null, // focus.last_scan
    history: null, // focus.history
    monitor: null, // monitor.get (its history extended by monitor.cycle)
    efficiency: null, // model.efficiency
    version: null, // version.get
  };

  /** Operator token entered in this tab (kept for reconnects), or null. */
  let operatorToken = null;
  try {
    operatorToken = sessionStorage.getItem(TOKEN_KEY);
  } catch (e) {
    operatorToken = null; // storage disabled: the variable alone keeps it
  }
  /** The current connection holds the operator role. */
  let isOperator = false;
  /** Operations started from this page: id -> what was asked, to report their end. */
  const myOperations = new Map();

  const wsUrl = (location.protocol === 'https:' ? 'wss://' : 'ws://') + location.host + '/api';

  const rpc = new RpcConnection(wsUrl, {
    onOpen: onConnected,
    onClose: onDisconnected,
    onNotification: onNotification,
    onStateChange: renderConnection,
  });

  const connectedNow = () => rpc.connected;

  // Reads driven by notifications, each at most once per second.
  const statusRead = new ThrottledRead(readStatus, connectedNow);
  const profileRead = new ThrottledRead(readProfile, connectedNow);
  const calibrationRead = new ThrottledRead(readCalibration, connectedNow);
  const efficiencyRead = new ThrottledRead(readEfficiency, connectedNow);
  const monitorRead = new ThrottledRead(readMonitor, connectedNow);
  const allReads = [statusRead, profileRead, calibrationRead, efficiencyRead, monitorRead];

  async function readStatus() {
    const status = await rpc.call('status.get');
    last.status = status;
    renderStatus(status);
    // From now on the daemon pushes it (status.data) whenever it changes.
  }

  async function readProfile() {
    const profile = await rpc.call('profile.latest');
    last.profile = profile;
    renderProfile(profile);
  }

  async function readCalibration() {
    const [history, scan] = await Promise.all([
      rpc.call('focus.history', { limit: HISTORY_LIMIT }),
      rpc.call('focus.last_scan'),
    ]);
    last.history = history;
    last.scan = scan;
    renderCalibrationSummary();
    renderHistory(history);
    renderScan(scan);
  }

  /** A calibration record pushed by operation.done, newest first in the history. */
  function addCalibration(record) {
    const before = last.history?.calibrations ?? [];
    last.history = { calibrations: [record, ...before].slice(0, HISTORY_LIMIT) };
    renderCalibrationSummary();
    renderHistory(last.history);
  }

  async function readEfficiency() {
    const eff = await rpc.call('model.efficiency', { z_m: EFFICIENCY_Z_M });
    last.efficiency = eff;
    renderEfficiency(eff);
  }

  async function readMonitor() {
    const mon = await rpc.call('monitor.get');
    last.monitor = mon;
    renderMonitor();
    addMonitorEvents(mon.events);
  }

  // ---------------------------------------------------------------------------------------
  // Connection life cycle

  async function onConnected() {
    document.body.classList.remove('stale');
    // Re-authenticate first when the operator unlocked this tab before.
    if (operatorToken !== null) await authenticate(operatorToken, false);
    try {
      // Every notification (the daemon's list, as it answers), and profile.data by name: the
      // daemon pushes each new profile's data at most once a second, serialised once for
      // every page, to the sessions that name it (docs/WEB.md).
      // operation.progress and profile.acquired are left out: status.data carries the
      // progress, and profile.data the profile, at most once a second, where those come
      // with every step (twenty pages cost the daemon less that way: docs/BENCHMARKS.md).
      const all = await rpc.call('events.subscribe');
      const events = all.subscribed.filter((n) => n !== 'operation.progress' && n !== 'profile.acquired');
      await rpc.call('events.subscribe', { events: [...events, 'status.data', 'profile.data', 'focus.scan'] });
    } catch (err) {
      if (err.code !== CLIENT_ERROR_CODE) setMessage(`events.subscribe failed: ${errorText(err)}`, 'error');
    }
    rpc.call('version.get').then((v) => {
      last.version = v;
      // The commit names the exact build (version.get; absent from older daemons).
      setText('version', `v${v.version}${v.commit ? ` (${v.commit})` : ''} · API ${v.api}`);
    }, () => {});
    for (const read of allReads) read.request();
  }

  function onDisconnected() {
    for (const read of allReads) read.cancel();
    isOperator = false;
    renderRole();
    removeControls();
    document.body.classList.add('stale');
    addLog(new Date(), 'connection', 'lost the connection to the daemon');
  }

  let connTicker = null;

  function renderConnection({ state }) {
    const node = $('conn');
    node.dataset.state = state;
    if (connTicker !== null) clearInterval(connTicker);
    connTicker = null;
    if (state === 'connected') {
      node.textContent = 'connected';
    } else if (state === 'connecting') {
      node.textContent = 'connecting…';
    } else {
      // Count down to the next attempt.
      const show = () => {
        const s = rpc.reconnectInMs() / 1000;
        node.textContent = `disconnected · reconnecting in ${s.toFixed(1)} s`;
      };
      show();
      connTicker = setInterval(show, 100);
    }
  }

  // ---------------------------------------------------------------------------------------
  // Notifications

  function onNotification(method, params) {
    logNotification(method, params);
    switch (method) {
      case 'state.changed':
        showState(params.state);
        break;
      // (Whatever changes the status is followed by status.data.)
      case 'fault':
        showFault(params);
        break;
      case 'operation.progress':
        renderOperation(params);
        break;
      case 'operation.done':
        operationEnded(params);
        if (params.kind === 'calibrate' && params.ok && params.result) {
          // The record itself came with the notification (and its scan as focus.scan):
          // nothing to read again but the efficiency at the new offset.
          addCalibration(params.result);
          efficiencyRead.request();
        } else if (params.kind === 'calibrate' || params.kind === 'align') {
          // An alignment records a calibration per round: read the history again.
          calibrationRead.request();
          efficiencyRead.request();
        } else if (params.kind === 'set_target') {
          efficiencyRead.request(); // the offset q of the stage position changed
        }
        break;
      case 'stage.move_done':
        operationEnded(params);
        efficiencyRead.request();
        break;
      case 'profile.acquired':
        break; // its data follow as profile.data
      case 'status.data':
        last.status = params;
        renderStatus(params);
        break;
      case 'profile.data':
        last.profile = params;
        renderProfile(params);
        break;
      case 'focus.scan':
        last.scan = params;
        renderScan(params);
        renderCalibrationSummary();
        break;
      case 'monitor.cycle':
        appendMonitorCycle(params);
        break;
      case 'monitor.alarm':
        monitorRead.request();
        break;
      default:
        break;
    }
  }

  /** An operation started from this page ended: report it in the message area. */
  function operationEnded(params) {
    const asked = myOperations.get(params.operation);
    if (asked === undefined) return;
    myOperations.delete(params.operation);
    if (params.ok) {
      let text = `${asked}: operation ${params.operation} finished`;
      const r = params.result;
      if (r && isNum(r.s0_um)) text += `, s0 = ${fmtUm(r.s0_um)} ± ${fmtUm(r.sigma_um)}, verdict ${r.verdict}`;
      if (r && typeof r.file === 'string') text += `, file ${r.file}`;
      if (isNum(params.position_um)) text += ` at ${fmtUm(params.position_um)}`;
      setMessage(text, 'ok');
    } else {
      setMessage(`${asked}: operation ${params.operation} failed: ${errorText(params.error)}`, 'error');
    }
  }

  // ---------------------------------------------------------------------------------------
  // Event log (newest first)

  /** Entries, newest first: {time: Date, name, text, key?, node}. */
  const logEntries = [];
  /** Monitor events already in the log (monitor.get returns them again at every read). */
  const seenMonitorEvents = new Set();

  function logNotification(method, p) {
    // Data, not events: the events they follow have been logged (a profile is logged as it
    // comes, from its data).
    if (method === 'status.data' || method === 'focus.scan') return;
    if (method === 'profile.data') {
      if (!p.available) return;
      method = 'profile';
      p = { kind: p.kind, shots: p.shots, position_um: p.position_um, dark: p.dark };
      addLog(new Date(), method, `${p.kind ?? 'profile'}: ${fmtInt(p.shots)} shots at ${fmtUm(p.position_um)}${p.dark ? ' (dark)' : ''}`);
      return;
    }
    let text;
    switch (method) {
      case 'state.changed':
        text = `${p.previous} → ${p.state}${p.reason ? ` (${p.reason})` : ''}`;
        break;
      case 'stage.move_done':
        text = `${p.kind} ${p.axis} #${p.operation} ${p.ok ? 'done' : 'failed: ' + (p.error?.message ?? '')}` +
          `, at ${fmtUm(p.position_um)}${p.null_move ? ' (already there)' : ''}`;
        break;
      case 'operation.progress': {
        text = `#${p.operation} ${p.kind} ${fmt(100 * p.fraction, 0, '%')} ${p.step ?? ''}`;
        // Coalesce the progress of one step into one line, updated in place.
        const top = logEntries[0];
        if (top && top.name === method && top.op === p.operation && top.step === p.step) {
          top.time = new Date();
          top.text = text;
          fillLogLine(top);
          return;
        }
        addLog(new Date(), method, text, { op: p.operation, step: p.step });
        return;
      }
      case 'operation.done':
        text = `#${p.operation} ${p.kind} ${p.ok ? 'done' : 'failed: ' + errorText(p.error)}`;
        if (p.ok && p.result && isNum(p.result.s0_um)) {
          text += `: s0 ${fmtUm(p.result.s0_um)} ± ${fmtUm(p.result.sigma_um)}, ${p.result.verdict}`;
        }
        break;
      case 'laser.inhibit':
        text = p.inhibited ? 'laser inhibit asserted' : 'laser inhibit released';
        break;
      case 'monitor.alarm':
        text = `${p.kind} ${p.raised ? 'raised' : 'cleared'}: ${p.message ?? ''}`;
        break;
      case 'monitor.cycle':
        text = `s0 ${fmtUm(p.s0_um)} ± ${fmtUm(p.sigma_um)}, drift ${fmtUm(p.drift_um)}, ${p.verdict ?? ''}`;
        break;
      case 'fault':
        text = p.message ?? JSON.stringify(p);
        break;
      case 'storage.error':
        text = `${p.what}: ${p.error} (${p.unsaved_writes} unsaved)`;
        break;
      case 'storage.written':
        text = `${p.what}: written`;
        break;
      case 'profile.acquired':
        text = `${p.kind ?? 'profile'}: ${fmtInt(p.shots)} shots at ${fmtUm(p.position_um)}${p.dark ? ' (dark)' : ''}`;
        break;
      default:
        text = JSON.stringify(p).slice(0, 160);
    }
    addLog(new Date(), method, text);
  }

  /** Monitor events (oldest first, from monitor.get) go into the log at their own time. */
  function addMonitorEvents(events) {
    if (!Array.isArray(events)) return;
    for (const ev of events) {
      const key = `${ev.time}|${ev.kind}`;
      if (seenMonitorEvents.has(key)) continue;
      seenMonitorEvents.add(key);
      const t = Date.parse(ev.time);
      addLog(Number.isFinite(t) ? new Date(t) : new Date(), ev.kind ?? 'monitor',
        ev.message ?? `statistic ${fmt(ev.statistic, 2)} / threshold ${fmt(ev.threshold, 2)}`);
    }
  }

  function addLog(time, name, text, extra = {}) {
    const entry = { time, name, text, ...extra };
    entry.node = el('li', {}, el('time', { datetime: time.toISOString() }),
      el('span', { class: 'name' }), el('span', { class: 'text' }));
    fillLogLine(entry);
    // Keep the list ordered by time, newest first (notifications come in order; monitor
    // events from monitor.get may be older than what is shown).
    let i = 0;
    while (i < logEntries.length && logEntries[i].time > time) i++;
    logEntries.splice(i, 0, entry);
    const list = $('events');
    const before = logEntries[i + 1]?.node ?? null;
    list.insertBefore(entry.node, before);
    while (logEntries.length > LOG_MAX) logEntries.pop().node.remove();
  }

  function fillLogLine(entry) {
    const [time, name, text] = entry.node.children;
    time.textContent = clockOf(entry.time);
    time.setAttribute('datetime', entry.time.toISOString());
    name.textContent = entry.name;
    text.textContent = entry.text;
    entry.node.dataset.name = entry.name;
  }

  // ---------------------------------------------------------------------------------------
  // Status

  function showFault(fault) {
    const banner = $('fault-banner');
    if (fault && typeof fault === 'object') {
      setText('fault', fault.message ?? JSON.stringify(fault));
      banner.hidden = false;
    } else {
      setText('fault', '');
      banner.hidden = true;
    }
  }

  function showState(state) {
    const stateNode = $('state');
    stateNode.textContent = state ?? '—';
    stateNode.dataset.state = state ?? '';
  }

  function renderStatus(s) {
    showState(s.state);
    showFault(s.fault);

    const sim = $('simulated');
    sim.hidden = !s.simulated;
    sim.textContent = s.simulated ? `simulated${isNum(s.time_scale) ? ` ×${s.time_scale}` : ''}` : '';

    // Monitor and storage
    const mon = s.monitor ?? {};
    const monNode = $('monitor-alarm');
    monNode.textContent = mon.enabled === false ? 'disabled' : mon.alarm ? 'ALARM' : 'no alarm';
    monNode.classList.toggle('alarm', mon.alarm === true);
    const storageNode = $('storage');
    const unsaved = s.unsaved_writes ?? 0;
    storageNode.textContent = s.storage_error
      ? `${unsaved} unsaved write(s): ${s.storage_error}`
      : `ok${isNum(s.pending_writes) && s.pending_writes > 0 ? `, ${s.pending_writes} pending` : ''}`;
    storageNode.classList.toggle('alarm', Boolean(s.storage_error));
    setText('uptime', fmtDuration(s.uptime_s));

    // Stage axes
    const axes = s.stage?.axes ?? [];
    const body = $('axes-body');
    body.replaceChildren(...axes.map((a) => {
      const lateralMirror = a.axis === 'tip' || a.axis === 'tilt';
      const unit = lateralMirror ? 'urad' : 'um';
      const motion = a.homing ? 'homing' : a.moving ? 'moving' : 'stopped';
      const driver = a.fault ? `${a.state}: ${a.fault}` : a.state;
      return el('tr', { 'data-axis': a.axis, class: a.fault ? 'bad' : null },
        el('td', { text: a.axis }),
        el('td', { class: 'num', text: fmt(a.position_um, 1, unit) }),
        el('td', { class: a.trusted ? 'ok' : 'warn', text: a.trusted ? 'trusted' : `untrusted: ${a.untrusted_reason || '?'}` }),
        el('td', { class: motion === 'stopped' ? null : 'busy', text: motion }),
        el('td', { class: a.fault ? 'bad' : null, text: driver ?? '—' }));
    }));

    // Laser
    const laser = s.laser ?? {};
    setText('laser-armed', yesNo(laser.armed));
    setText('laser-firing', yesNo(laser.firing));
    setText('laser-rate', fmtHz(laser.rate_hz));
    setText('laser-pulses', fmtInt(laser.pulses));
    setText('laser-inhibited', laser.inhibited ? 'ASSERTED' : laser.inhibited === false ? 'released' : '—');
    $('laser-armed').classList.toggle('hot', laser.armed === true);
    $('laser-firing').classList.toggle('hot', laser.firing === true);
    $('laser-inhibited').classList.toggle('alarm', laser.inhibited === true);

    // Digitizer
    const dig = s.digitizer ?? {};
    setText('dig-state', dig.state ?? '—');
    setText('dig-acquiring', yesNo(dig.acquiring));
    setText('dig-profiles', fmtInt(dig.profiles));

    // Running operation (moves and homing show in the axes)
    renderOperation(s.operation);

    // Calibration in use
    const c = s.calibration;
    setText('status-calibration', c
      ? `s0 ${fmtUm(c.s0_um)} ± ${fmtUm(c.sigma_um)}, ${c.verdict}` +
        (c.ok ? `; target ${c.target ?? '—'} at ${fmtUm(c.target_position_um)}` : ' (not accepted)') +
        `; ${fmtTime(c.time)}`
      : 'none');

    if (isOperator) updateControlsForStatus(s);
  }

  /** The running operation, from operation.progress or status.get `operation` (null: none). */
  let shownOperation = null;

  function renderOperation(op) {
    const box = $('operation');
    if (!op) {
      if (shownOperation !== null) {
        setText('op-last', `last: #${shownOperation.id} ${shownOperation.kind} ended`);
      }
      shownOperation = null;
      box.hidden = true;
      box.dataset.kind = '';
      return;
    }
    const id = op.operation ?? op.id; // the notification names it `operation`, status `id`
    shownOperation = { id, kind: op.kind };
    box.hidden = false;
    box.dataset.kind = op.kind ?? '';
    setText('op-kind', `#${id} ${op.kind} · ${fmt(100 * (op.fraction ?? 0), 0, '%')}`);
    $('op-bar').value = isNum(op.fraction) ? Math.min(1, Math.max(0, op.fraction)) : 0;
    setText('op-step', op.step ?? '');
    const left = op.remaining_s;
    setText('op-remaining', !isNum(left) ? 'time left unknown'
      : left < 10 ? `${Math.max(0, left).toFixed(1)} s left` : `${fmtDuration(left)} left`);
    setText('op-last', '');
  }

  // ---------------------------------------------------------------------------------------
  // Plots (uPlot)

  /** One plot slot per container: the uPlot instance, and a signature of its series so that
      new data with the same series updates the instance instead of rebuilding it. */
  const slots = {
    profile: { container: 'plot-profile' },
    rangeCorrected: { container: 'plot-range-corrected' },
    scan: { container: 'plot-scan' },
    history: { container: 'plot-history' },
    efficiency: { container: 'plot-efficiency' },
    monitor: { container: 'plot-monitor' },
    monitorDrift: { container: 'plot-monitor-drift' },
  };
  for (const slot of Object.values(slots)) {
    slot.plot = null;
    slot.signature = null;
  }

  function plotWidth(container) {
    return Math.max(200, Math.floor(container.clientWidth));
  }

  /**
   * Shows `data` in the slot's plot: setData when the series are the same (`signature`),
   * otherwise a new uPlot built from `makeOptions()`.
   */
  function showPlot(key, signature, makeOptions, data) {
    const slot = slots[key];
    const container = $(slot.container);
    if (slot.plot !== null && slot.signature === signature) {
      slot.plot.setData(data);
      return;
    }
    if (slot.plot !== null) slot.plot.destroy();
    container.replaceChildren();
    const opts = makeOptions();
    opts.width = plotWidth(container);
    opts.height = opts.height ?? PLOT_HEIGHT;
    slot.plot = new uPlot(opts, data, container);
    slot.signature = signature;
  }

  /** Removes a slot's plot and shows a line of text in its place. */
  function showPlotNote(key, text) {
    const slot = slots[key];
    if (slot.plot !== null) slot.plot.destroy();
    slot.plot = null;
    slot.signature = null;
    $(slot.container).replaceChildren(el('p', { class: 'plot-note', text }));
  }

  function resizePlots() {
    for (const slot of Object.values(slots)) {
      if (slot.plot === null) continue;
      const width = plotWidth($(slot.container));
      if (width !== slot.plot.width) slot.plot.setSize({ width, height: slot.plot.height });
    }
  }

  let resizeTimer = null;
  window.addEventListener('resize', () => {
    clearTimeout(resizeTimer);
    resizeTimer = setTimeout(resizePlots, 100);
  });

  /** Axis styling for the dark theme. */
  function axis(extra = {}) {
    return {
      stroke: '#b8c2cc',
      grid: { stroke: 'rgba(255,255,255,0.09)', width: 1 },
      ticks: { stroke: 'rgba(255,255,255,0.2)', width: 1 },
      font: '11px system-ui, sans-serif',
      labelFont: '12px system-ui, sans-serif',
      ...extra,
    };
  }

  /** Tick labels of a log axis: plain numbers in the middle, powers of ten at the ends. */
  function logTicks(u, splits) {
    return splits.map((v) => {
      if (v === null || v === undefined) return '';
      const a = Math.abs(v);
      if (a !== 0 && (a >= 1e5 || a < 1e-2)) {
        const e = Math.round(Math.log10(a));
        if (Math.abs(a - Math.pow(10, e)) < 1e-9 * a) return `1e${e}`;
        return v.toExponential(0).replace('+', '');
      }
      return String(Number(v.toPrecision(3)));
    });
  }

  /** Range of a log scale: whole decades around the data; a default when there is none. */
  function logRange(u, min, max) {
    if (!(min > 0) || !(max > 0) || !isNum(min) || !isNum(max)) return [1, 10];
    return uPlot.rangeLog(min, max, 10, true);
  }

  /** Legend value of a number: 4 significant digits, '—' for a gap. */
  function legendValue(unit = '') {
    return (u, v) => (v === null || v === undefined ? '—' : `${Number(v.toPrecision(4))}${unit ? ' ' + unit : ''}`);
  }

  /** Points shown only when a series has many gaps (isolated values would not show as a
      line). The decision is made per series when the data is set. */
  function gappySeries(values) {
    let gaps = 0;
    for (const v of values) if (v === null) gaps++;
    return values.length > 0 && gaps > 0.2 * values.length;
  }

  const timeOpts = {
    // The daemon's times are UTC: show them so on the time axes too.
    tzDate: (ts) => uPlot.tzDate(new Date(ts * 1e3), 'Etc/UTC'),
  };

  /** Tick labels of a time axis, UTC, 24-hour: seconds when the span is short, the date
      when it is long. */
  function timeTicks(u, splits) {
    const span = (u.scales.x.max ?? 0) - (u.scales.x.min ?? 0);
    return splits.map((v) => {
      if (!isNum(v)) return '';
      const iso = new Date(v * 1000).toISOString(); // 2024-05-01T12:00:00.000Z
      if (span < 900) return iso.slice(11, 19);
      if (span < 2 * 86400) return iso.slice(11, 16);
      return `${iso.slice(5, 10)} ${iso.slice(11, 16)}`;
    });
  }

  /** The x axis and the x series (legend) of a plot against time. */
  const timeAxis = () => axis({ values: timeTicks, label: 'time (UTC)' });
  const timeSeries = () => ({ label: 'time', value: (u, v) => (isNum(v) ? fmtTime(new Date(v * 1000).toISOString()) : '—') });

  /** Range of a time axis (s): the data with 5 % on each side; an hour around one point.
      (The times are read from the data: for a single point uPlot proposes a span of its own.) */
  function timeRange(u) {
    const xs = u.data[0] ?? [];
    const min = xs.length ? xs[0] : null;
    const max = xs.length ? xs[xs.length - 1] : null;
    if (!isNum(min) || !isNum(max)) {
      const now = Date.now() / 1000;
      return [now - 3600, now];
    }
    if (max - min < 60) return [min - 1800, max + 1800];
    const pad = 0.05 * (max - min);
    return [min - pad, max + pad];
  }

  // --- Latest profile -----------------------------------------------------------------

  function renderProfile(p) {
    if (!p || !p.available) {
      setText('profile-meta', '');
      setText('profile-background', '');
      showPlotNote('profile', 'No acquisition since the daemon started.');
      showPlotNote('rangeCorrected', 'No acquisition since the daemon started.');
      return;
    }
    setText('profile-meta', `${fmtTime(p.time)}${p.kind ? ` (${p.kind})` : ''} · ${fmtInt(p.shots)} shots${p.dark ? ' (dark)' : ''} · ` +
      `z ${fmtUm(p.position_um)} · ${fmtInt(p.bins)} bins of ${fmt(p.bin_width_m, 2, 'm')}` +
      (p.decimation > 1 ? ` · ${p.decimation} bins per point` : ''));

    const channels = Array.isArray(p.channels) ? p.channels : [];
    const range = p.range_m ?? [];
    const units = [...new Set(channels.map((c) => c.unit))];
    const signature = channels.map((c) => `${c.name}/${c.unit}`).join(',');

    // Raw values and each channel's background, on one log scale per unit.
    const raw = [range];
    const rawPoints = [];
    for (const c of channels) {
      const values = (c.values ?? []).map(positiveOrNull);
      raw.push(values);
      rawPoints.push(gappySeries(values));
    }
    for (const c of channels) {
      const bg = positiveOrNull(c.background);
      raw.push(range.map(() => bg));
    }
    // Range-corrected: (value - background) * r^2, non-positive as gaps.
    const corrected = [range];
    const correctedPoints = [];
    for (const c of channels) {
      const bg = isNum(c.background) ? c.background : 0;
      const values = (c.values ?? []).map((v, i) => (isNum(v) ? positiveOrNull((v - bg) * range[i] * range[i]) : null));
      corrected.push(values);
      correctedPoints.push(gappySeries(values));
    }

    showPlot('profile', signature, () => profileOptions(channels, units, rawPoints, false), raw);
    slots.profile.points = rawPoints;
    showPlot('rangeCorrected', signature, () => profileOptions(channels, units, correctedPoints, true), corrected);
    slots.rangeCorrected.points = correctedPoints;

    setText('profile-background', 'Background: ' + (channels.length
      ? channels.map((c) => `${c.name} ${fmtNumber(c.background)} ± ${fmtNumber(c.background_sigma)} ${c.unit}`).join('; ')
      : 'no channel'));
  }

  /** A value of any magnitude with 4 significant digits. */
  function fmtNumber(v) {
    if (!isNum(v)) return '—';
    const a = Math.abs(v);
    if (a !== 0 && (a >= 1e6 || a < 1e-3)) return v.toExponential(3);
    return String(Number(v.toPrecision(4)));
  }

  function profileOptions(channels, units, pointsFlags, rangeCorrected) {
    const slotKey = rangeCorrected ? 'rangeCorrected' : 'profile';
    const scaleOf = (unit) => (rangeCorrected ? `rc ${unit}` : unit);
    const unitLabel = (unit) => (rangeCorrected ? `${unit}·m²` : unit);
    const scales = { x: { time: false } };
    for (const unit of units) scales[scaleOf(unit)] = { distr: 3, log: 10, range: logRange };
    const series = [{ label: 'range', value: (u, v) => (v === null ? '—' : `${v.toFixed(1)} m`) }];
    channels.forEach((c, i) => {
      series.push({
        label: rangeCorrected ? `${c.name} (${unitLabel(c.unit)})` : c.name,
        scale: scaleOf(c.unit),
        stroke: COLOURS[i % COLOURS.length],
        width: 1,
        value: legendValue(unitLabel(c.unit)),
        points: {
          show: (u, si) => Boolean(slots[slotKey].points?.[si - 1]),
          size: 3,
          fill: COLOURS[i % COLOURS.length],
        },
      });
    });
    if (!rangeCorrected) {
      channels.forEach((c, i) => {
        series.push({
          label: `${c.name} background`,
          scale: c.unit,
          stroke: COLOURS[i % COLOURS.length],
          width: 1,
          dash: [6, 4],
          value: legendValue(c.unit),
          points: { show: false },
        });
      });
    }
    const axes = [axis({ label: 'range (m)' })];
    units.forEach((unit, i) => {
      axes.push(axis({
        scale: scaleOf(unit),
        label: unitLabel(unit),
        side: i === 0 ? 3 : 1,
        size: 60,
        values: logTicks,
        grid: i === 0 ? axis().grid : { show: false },
      }));
    });
    return { scales, series, axes, legend: { live: true } };
  }

  // --- Last calibration scan ----------------------------------------------------------

  function renderScan(scan) {
    if (!scan || !scan.available) {
      setText('scan-meta', '');
      showPlotNote('scan', 'No focus scan since the daemon started.');
      return;
    }
    setText('scan-meta', `· ${scan.operation ?? ''} ${fmtTime(scan.time)} · ${scan.channel} (${scan.unit}) · ` +
      `s0 ${fmtUm(scan.s0_um)} ± ${fmtUm(scan.sigma_um)}`);
    const range = scan.range_m ?? [];
    const positions = Array.isArray(scan.positions) ? scan.positions : [];
    const data = [range];
    for (const pos of positions) data.push((pos.measured ?? []).map(positiveOrNull));
    for (const pos of positions) data.push((pos.model ?? []).map(positiveOrNull));
    const signature = `${scan.unit}|` + positions.map((p) => p.position_um).join(',');
    showPlot('scan', signature, () => scanOptions(scan.unit, positions), data);
  }

  function scanOptions(unit, positions) {
    const series = [{ label: 'range', value: (u, v) => (v === null ? '—' : `${v.toFixed(1)} m`) }];
    positions.forEach((p, i) => {
      const colour = COLOURS[i % COLOURS.length];
      series.push({
        label: `z ${fmt(p.position_um, 0)} um`,
        stroke: colour,
        width: 0.5,
        value: legendValue(unit),
        points: { show: true, size: 3, fill: colour, stroke: colour },
      });
    });
    positions.forEach((p, i) => {
      const colour = COLOURS[i % COLOURS.length];
      series.push({
        label: `model q ${fmt(p.q_um, 0)} um`,
        stroke: colour,
        width: 2,
        value: legendValue(unit),
        points: { show: false },
      });
    });
    return {
      scales: { x: { time: false }, y: { distr: 3, log: 10, range: logRange } },
      series,
      axes: [axis({ label: 'range (m)' }), axis({ label: unit, size: 60, values: logTicks })],
      legend: { live: false },
    };
  }

  // --- Calibration summary and history ------------------------------------------------

  function renderCalibrationSummary() {
    const newest = last.history?.calibrations?.[0] ?? null;
    if (!newest) {
      for (const id of ['calib-s0', 'calib-sigma', 'calib-verdict', 'calib-time', 'calib-target']) setText(id, '—');
      setText('calib-reason', '');
      return;
    }
    setText('calib-s0', fmtUm(newest.s0_um));
    setText('calib-sigma', fmtUm(newest.sigma_um));
    const verdict = $('calib-verdict');
    verdict.textContent = `${newest.verdict}${newest.ok ? ' (accepted)' : ' (rejected)'}`;
    verdict.classList.toggle('ok', newest.ok === true);
    verdict.classList.toggle('warn', newest.ok !== true);
    // The reason, from the record or from the scan of that same calibration.
    let reason = newest.reason ?? '';
    if (!reason && last.scan?.available && last.scan.time === newest.time) reason = last.scan.reason ?? '';
    setText('calib-reason', reason ? `— ${reason}` : '');
    setText('calib-time', `${fmtTime(newest.time)} (${newest.operation ?? 'calibrate'}` +
      `${isNum(newest.chi2_per_dof) ? `, chi²/dof ${newest.chi2_per_dof.toFixed(2)}` : ''})`);
    setText('calib-target', newest.ok
      ? `${newest.target} q ${fmtUm(newest.target_q_um)} → z ${fmtUm(newest.target_position_um)}`
      : '—');
  }

  /** Error bars (s0 ± sigma) of the history plot, drawn after the series. */
  let historySigma = [];

  function renderHistory(history) {
    const list = Array.isArray(history?.calibrations) ? history.calibrations.slice() : [];
    if (list.length === 0) {
      showPlotNote('history', 'No calibration recorded yet.');
      return;
    }
    // Oldest first for the time axis.
    const rows = list
      .map((c) => ({ t: epochS(c.time), s0: c.s0_um, sigma: c.sigma_um, ok: c.ok === true }))
      .filter((r) => r.t !== null && isNum(r.s0))
      .sort((a, b) => a.t - b.t);
    const x = rows.map((r) => r.t);
    const accepted = rows.map((r) => (r.ok ? r.s0 : null));
    const rejected = rows.map((r) => (r.ok ? null : r.s0));
    historySigma = rows.map((r) => (isNum(r.sigma) ? r.sigma : 0));
    showPlot('history', 'history', historyOptions, [x, accepted, rejected]);
  }

  function historyOptions() {
    const noLine = () => null;
    return {
      ...timeOpts,
      scales: {
        x: { time: true, range: timeRange },
        y: {
          // Make room for the error bars.
          range: (u) => {
            let lo = Infinity;
            let hi = -Infinity;
            for (let s = 1; s <= 2; s++) {
              (u.data[s] ?? []).forEach((v, i) => {
                if (v === null) return;
                lo = Math.min(lo, v - historySigma[i]);
                hi = Math.max(hi, v + historySigma[i]);
              });
            }
            if (!Number.isFinite(lo)) return [0, 1];
            const pad = Math.max(1, 0.1 * (hi - lo));
            return [lo - pad, hi + pad];
          },
        },
      },
      series: [
        timeSeries(),
        { label: 's0 accepted', stroke: COLOURS[0], paths: noLine, value: legendValue('um'), points: { show: true, size: 7, fill: COLOURS[0] } },
        { label: 's0 rejected', stroke: COLOURS[1], paths: noLine, value: legendValue('um'), points: { show: true, size: 7, width: 2, fill: '#161b22' } },
      ],
      axes: [timeAxis(), axis({ label: 's0 (um)', size: 60 })],
      hooks: {
        draw: [(u) => drawErrorBars(u, [1, 2], historySigma)],
      },
    };
  }

  /** Vertical bars value ± sigma[i] for the given series, in their colours. */
  function drawErrorBars(u, seriesIdxs, sigma) {
    const ctx = u.ctx;
    ctx.save();
    ctx.lineWidth = Math.max(1, uPlot.pxRatio);
    for (const si of seriesIdxs) {
      const s = u.series[si];
      if (!s.show) continue;
      ctx.strokeStyle = typeof s.stroke === 'function' ? s.stroke(u, si) : s.stroke;
      const ys = u.data[si];
      u.data[0].forEach((xv, i) => {
        const v = ys[i];
        if (v === null || v === undefined || !isNum(sigma[i]) || sigma[i] <= 0) return;
        const px = u.valToPos(xv, 'x', true);
        const top = u.valToPos(v + sigma[i], s.scale, true);
        const bottom = u.valToPos(v - sigma[i], s.scale, true);
        const cap = 4 * uPlot.pxRatio;
        ctx.beginPath();
        ctx.moveTo(px, top);
        ctx.lineTo(px, bottom);
        ctx.moveTo(px - cap, top);
        ctx.lineTo(px + cap, top);
        ctx.moveTo(px - cap, bottom);
        ctx.lineTo(px + cap, bottom);
        ctx.stroke();
      });
    }
    ctx.restore();
  }

  // --- Capture efficiency -------------------------------------------------------------

  function renderEfficiency(eff) {
    if (!eff || !Array.isArray(eff.z_m) || !Array.isArray(eff.eta)) {
      showPlotNote('efficiency', 'No efficiency curve.');
      return;
    }
    setText('eff-q', `· q = ${fmtUm(eff.q_um)} (the fiber offset of the current stage position)`);
    showPlot('efficiency', 'efficiency', () => ({
      scales: { x: { time: false, distr: 3, log: 10, range: (u, min, max) => [min, max] }, y: { range: [0, 1.05] } },
      series: [
        { label: 'range', value: (u, v) => (v === null ? '—' : `${Number(v.toPrecision(4))} m`) },
        { label: 'eta', stroke: COLOURS[2], width: 2, value: (u, v) => (v === null ? '—' : v.toFixed(3)), points: { show: false } },
      ],
      axes: [axis({ label: 'range (m)', values: logTicks }), axis({ label: 'capture efficiency', size: 50 })],
    }), [eff.z_m, eff.eta.map((v) => (isNum(v) ? v : null))]);
  }

  // --- Misalignment monitor -----------------------------------------------------------

  /** A monitor.cycle notification: one more history entry (and the thresholds). */
  function appendMonitorCycle(cycle) {
    if (last.monitor === null) return; // the pending monitor.get brings it
    const mon = last.monitor;
    if (!Array.isArray(mon.history)) mon.history = [];
    mon.history.push(cycle);
    if (mon.history.length > 500) mon.history.splice(0, mon.history.length - 500);
    if (cycle.thresholds) mon.thresholds = cycle.thresholds;
    mon.statistics = { drift_up: cycle.drift_up, drift_down: cycle.drift_down, lateral: cycle.lateral };
    if (isNum(cycle.s0_um)) mon.last_s0_um = cycle.s0_um;
    renderMonitor();
  }

  /** Drift sigmas of the monitor drift plot (error bars). */
  let monitorSigma = [];

  function renderMonitor() {
    const mon = last.monitor;
    if (!mon) return;
    const th = mon.thresholds ?? {};
    const st = mon.statistics ?? mon.cusum ?? {};
    setText('monitor-meta', `· ${mon.enabled === false ? 'disabled' : 'enabled'}` +
      `${mon.alarm ? ' · ALARM' : ''} · thresholds drift ${fmt(th.drift, 2)}, lateral ${fmt(th.lateral, 2)}` +
      ` · now up ${fmt(st.drift_up, 2)}, down ${fmt(st.drift_down, 2)}, lateral ${fmt(st.lateral, 2)}` +
      `${isNum(mon.calibrated_s0_um) ? ` · calibrated s0 ${fmtUm(mon.calibrated_s0_um)}` : ''}`);
    const history = (Array.isArray(mon.history) ? mon.history : [])
      .map((h) => ({ ...h, t: epochS(h.time) }))
      .filter((h) => h.t !== null);
    if (history.length === 0) {
      showPlotNote('monitor', 'No monitor cycle yet.');
      showPlotNote('monitorDrift', 'No monitor cycle yet.');
      return;
    }
    const x = history.map((h) => h.t);
    const num = (v) => (isNum(v) ? v : null);
    // Thresholds as recorded with each cycle when given, else the current ones.
    const thDrift = history.map((h) => num(h.thresholds?.drift ?? th.drift));
    const thLateral = history.map((h) => num(h.thresholds?.lateral ?? th.lateral));
    showPlot('monitor', 'monitor', () => ({
      ...timeOpts,
      scales: { x: { time: true, range: timeRange }, y: { range: (u, min, max) => [Math.min(0, min ?? 0), Math.max(1, (max ?? 1) * 1.1)] } },
      series: [
        timeSeries(),
        { label: 'drift up', stroke: COLOURS[0], width: 1.5, value: legendValue() },
        { label: 'drift down', stroke: COLOURS[1], width: 1.5, value: legendValue() },
        { label: 'lateral', stroke: COLOURS[2], width: 1.5, value: legendValue() },
        { label: 'drift threshold', stroke: COLOURS[3], width: 1, dash: [6, 4], value: legendValue(), points: { show: false } },
        { label: 'lateral threshold', stroke: COLOURS[4], width: 1, dash: [6, 4], value: legendValue(), points: { show: false } },
      ],
      axes: [timeAxis(), axis({ label: 'statistic', size: 50 })],
    }), [x, history.map((h) => num(h.drift_up)), history.map((h) => num(h.drift_down)),
      history.map((h) => num(h.lateral)), thDrift, thLateral]);

    monitorSigma = history.map((h) => (isNum(h.sigma_um) ? h.sigma_um : 0));
    showPlot('monitorDrift', 'monitorDrift', () => ({
      ...timeOpts,
      scales: {
        x: { time: true, range: timeRange },
        y: {
          range: (u) => {
            let lo = 0;
            let hi = 0;
            (u.data[1] ?? []).forEach((v, i) => {
              if (v === null) return;
              lo = Math.min(lo, v - monitorSigma[i]);
              hi = Math.max(hi, v + monitorSigma[i]);
            });
            const pad = Math.max(1, 0.1 * (hi - lo));
            return [lo - pad, hi + pad];
          },
        },
      },
      series: [
        timeSeries(),
        { label: 's0 drift', stroke: COLOURS[0], width: 1.5, value: legendValue('um'), points: { show: true, size: 5, fill: COLOURS[0] } },
      ],
      axes: [timeAxis(), axis({ label: 'drift (um)', size: 55 })],
      hooks: { draw: [(u) => drawErrorBars(u, [1], monitorSigma)] },
    }), [x, history.map((h) => num(h.drift_um))]);
  }

  // ---------------------------------------------------------------------------------------
  // Messages

  function setMessage(text, kind = 'info') {
    const node = $('message');
    node.textContent = `${clockOf(new Date())} ${text}`;
    node.dataset.kind = kind;
  }

  // ---------------------------------------------------------------------------------------
  // Session role and unlocking

  function renderRole() {
    const role = $('role');
    role.dataset.role = isOperator ? 'operator' : 'read-only';
    role.textContent = isOperator ? 'operator' : 'read-only';
    $('auth').hidden = isOperator;
    $('controls-note').hidden = isOperator;
  }

  /**
   * Sends session.authenticate. On success the session is the operator's and the controls
   * are built; a refused token is forgotten (unless the address is locked out, which says
   * nothing about the token).
   * @param {boolean} fromUser the operator just typed it (report everything), or a
   *   reconnect re-authenticates with the token of this tab
   */
  async function authenticate(token, fromUser) {
    const button = $('unlock');
    button.disabled = true;
    if (fromUser) setMessage('checking the token…');
    try {
      await rpc.call('session.authenticate', { token });
      operatorToken = token;
      try {
        sessionStorage.setItem(TOKEN_KEY, token);
      } catch (e) {
        // storage disabled: the variable keeps it for this page's life
      }
      isOperator = true;
      renderRole();
      buildControls();
      $('token').value = '';
      setMessage(fromUser ? 'controls unlocked (operator session)' : 'reconnected as operator', 'ok');
    } catch (err) {
      isOperator = false;
      renderRole();
      removeControls();
      if (err.code === CLIENT_ERROR_CODE) {
        setMessage(`session.authenticate: ${err.message}`, 'error');
      } else {
        if (!/locked/i.test(err.message ?? '')) {
          operatorToken = null;
          try {
            sessionStorage.removeItem(TOKEN_KEY);
          } catch (e) {
            // nothing stored
          }
        }
        setMessage(`token refused: ${errorText(err)}`, 'error');
      }
    } finally {
      button.disabled = false;
    }
  }

  $('auth').addEventListener('submit', (event) => {
    event.preventDefault();
    const token = $('token').value.trim();
    if (token === '') {
      setMessage('enter the operator token first', 'error');
      return;
    }
    if (!rpc.connected) {
      setMessage('not connected to the daemon', 'error');
      return;
    }
    authenticate(token, true);
  });

  // ---------------------------------------------------------------------------------------
  // Operator controls (built only for an operator session)

  /** Reads an optional number field: undefined when empty, NaN when not a number. */
  function optionalNumber(id) {
    const text = $(id)?.value.trim() ?? '';
    return text === '' ? undefined : Number(text);
  }

  /**
   * Each action: what to send and the question to confirm. `prepare(button)` returns
   * {method, params, question} or throws an Error with a message for the operator.
   */
  const ACTIONS = {
    home: (b) => ({
      method: 'stage.home',
      params: { axis: b.dataset.axis },
      question: `Home axis ${b.dataset.axis}? It drives to its home switch.`,
    }),
    move: () => {
      const axisName = $('move-axis').value;
      const pos = optionalNumber('move-position');
      if (pos === undefined || !Number.isFinite(pos)) throw new Error('enter the target position in um');
      return {
        method: 'stage.move',
        params: { axis: axisName, position_um: pos },
        question: `Move axis ${axisName} to ${fmtUm(pos)}?`,
      };
    },
    arm: () => ({ method: 'laser.arm', question: 'Arm the laser trigger?' }),
    disarm: () => ({ method: 'laser.disarm', question: 'Stop any pulse train and disarm the laser trigger?' }),
    'laser-start': () => {
      const rate = optionalNumber('laser-rate-input');
      if (rate !== undefined && !(rate > 0)) throw new Error('the rate must be a positive number of Hz (or empty)');
      return {
        method: 'laser.start',
        params: rate === undefined ? undefined : { rate_hz: rate },
        question: `Start the laser pulse train at ${rate === undefined ? 'the configured rate' : fmtHz(rate)}?`,
      };
    },
    'laser-stop': () => ({ method: 'laser.stop', question: 'Stop the laser pulse train (it stays armed)?' }),
    acquire: () => {
      const shots = optionalNumber('acquire-shots');
      if (shots !== undefined && !(Number.isInteger(shots) && shots >= 1)) throw new Error('shots must be an integer >= 1 (or empty)');
      return {
        method: 'acquire.profile',
        params: shots === undefined ? undefined : { shots },
        question: `Fire the laser and acquire one profile (${shots === undefined ? 'configured number of' : fmtInt(shots)} shots)?`,
      };
    },
    calibrate: () => ({
      method: 'focus.calibrate',
      question: 'Run a focus calibration with the configured defaults? The stage scans and the laser fires.',
    }),
    align: () => ({
      method: 'focus.align',
      question: 'Run a lateral alignment with the configured defaults? The stages move and the laser fires.',
    }),
    cancel: () => ({ method: 'focus.cancel', question: 'Cancel the running operation?' }),
    'fault-clear': () => ({ method: 'fault.clear', question: 'Clear the latched fault (recover the devices)? Axes come back untrusted.' }),
  };

  function button(action, label, extra = {}) {
    return el('button', { type: 'button', id: `ctl-${action}${extra.axis ? '-' + extra.axis : ''}`, 'data-action': action, 'data-axis': extra.axis, class: extra.class }, label);
  }

  function buildControls() {
    const box = $('controls');
    box.replaceChildren(
      el('div', { class: 'ctl-group' },
        el('h3', { text: 'Stage' }),
        el('div', { class: 'row', id: 'ctl-home-row' }),
        el('div', { class: 'row' },
          el('label', { for: 'move-axis', text: 'Move' }),
          el('select', { id: 'move-axis' }),
          el('input', { id: 'move-position', type: 'number', step: 'any', placeholder: 'position (um)', class: 'num-input' }),
          button('move', 'Move'))),
      el('div', { class: 'ctl-group' },
        el('h3', { text: 'Laser' }),
        el('div', { class: 'row' }, button('arm', 'Arm'), button('disarm', 'Disarm', { class: 'safe' })),
        el('div', { class: 'row' },
          el('input', { id: 'laser-rate-input', type: 'number', step: 'any', min: '0', placeholder: 'rate (Hz, optional)', class: 'num-input' }),
          button('laser-start', 'Start laser'), button('laser-stop', 'Stop laser', { class: 'safe' }))),
      el('div', { class: 'ctl-group' },
        el('h3', { text: 'Operations' }),
        el('div', { class: 'row' },
          el('input', { id: 'acquire-shots', type: 'number', step: '1', min: '1', placeholder: 'shots (optional)', class: 'num-input' }),
          button('acquire', 'Acquire')),
        el('div', { class: 'row' },
          button('calibrate', 'Calibrate'), button('align', 'Align'),
          button('cancel', 'Cancel operation', { class: 'safe' }), button('fault-clear', 'Clear fault'))),
    );
    if (last.status) updateControlsForStatus(last.status);
    else updateAxisControls(['z']);
  }

  function removeControls() {
    $('controls').replaceChildren();
    const dialog = $('confirm-dialog');
    if (dialog.open) dialog.close('cancel');
  }

  let controlAxes = '';

  /** Home buttons and the move axis list follow the axes of status.get. */
  function updateControlsForStatus(status) {
    const names = (status.stage?.axes ?? []).map((a) => a.axis);
    updateAxisControls(names.length ? names : ['z']);
  }

  function updateAxisControls(names) {
    const row = $('ctl-home-row');
    const select = $('move-axis');
    if (!row || !select) return;
    const key = names.join(',');
    if (key === controlAxes && row.childElementCount > 0) return;
    controlAxes = key;
    row.replaceChildren(...names.map((n) => button('home', `Home ${n}`, { axis: n })));
    const chosen = select.value;
    select.replaceChildren(...names.map((n) => el('option', { value: n, text: n })));
    if (names.includes(chosen)) select.value = chosen;
  }

  /** Asks the question in the modal dialog; resolves true for Confirm. */
  function confirmAction(question) {
    const dialog = $('confirm-dialog');
    setText('confirm-text', question);
    dialog.returnValue = '';
    return new Promise((resolve) => {
      dialog.addEventListener('close', () => resolve(dialog.returnValue === 'ok'), { once: true });
      dialog.showModal();
      $('confirm-cancel').focus(); // the safe default for Enter
    });
  }

  let actionBusy = false;

  $('controls').addEventListener('click', async (event) => {
    const b = event.target.closest('button[data-action]');
    if (!b || actionBusy) return;
    const prepare = ACTIONS[b.dataset.action];
    if (!prepare) return;
    let request;
    try {
      request = prepare(b);
    } catch (e) {
      setMessage(e.message, 'error');
      return;
    }
    actionBusy = true;
    try {
      if (!(await confirmAction(request.question))) {
        setMessage(`${request.method}: not sent (cancelled)`);
        return;
      }
      if (!isOperator) {
        setMessage(`${request.method}: not sent, the session is read-only now`, 'error');
        return;
      }
      setMessage(`${request.method}: sent…`);
      const result = await rpc.call(request.method, request.params);
      setMessage(`${request.method}: ${describeResult(result)}`, 'ok');
      if (result && isNum(result.operation)) myOperations.set(result.operation, request.method);
      statusRead.request();
    } catch (err) {
      setMessage(`${request.method} failed: ${errorText(err)}`, 'error');
    } finally {
      actionBusy = false;
    }
  });

  /** A reply in words. */
  function describeResult(r) {
    if (r === null || typeof r !== 'object') return String(r);
    if (isNum(r.operation)) return `started, operation ${r.operation}`;
    if ('armed' in r && 'firing' in r) {
      return `laser ${r.armed ? 'armed' : 'disarmed'}, ${r.firing ? 'firing' : 'not firing'}, ${fmtHz(r.rate_hz)}, ${fmtInt(r.pulses)} pulses`;
    }
    if ('cancelled' in r) return r.cancelled ? 'cancelled' : 'nothing was running';
    if ('state' in r) return `state ${r.state}`;
    const text = JSON.stringify(r);
    return text === '{}' ? 'ok' : text.slice(0, 200);
  }

  // ---------------------------------------------------------------------------------------
  // Test hook and start

  window.lidarPage = {
    /** A JSON-RPC call on the page's connection: resolves with the result, rejects with
        the error object. */
    call: (method, params) => rpc.call(method, params),
    plots: {
      get profile() { return slots.profile.plot; },
      get rangeCorrected() { return slots.rangeCorrected.plot; },
      get scan() { return slots.scan.plot; },
      get history() { return slots.history.plot; },
      get efficiency() { return slots.efficiency.plot; },
      get monitor() { return slots.monitor.plot; },
      get monitorDrift() { return slots.monitorDrift.plot; },
    },
    last,
    get connected() { return rpc.connected; },
    get operator() { return isOperator; },
  };

  renderRole();
  for (const key of Object.keys(slots)) showPlotNote(key, 'Waiting for the daemon…');
  rpc.start();
})();
