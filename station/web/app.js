/*
 * relicscan station page: plain JavaScript, no framework, nothing downloaded. It speaks only the
 * HTTP API of docs/api.md (under /api/v1).
 *
 * Stable element ids (tests/web/page_test.cpp uses them):
 *   token:       #token-panel, #token-input, #token-save, #token-msg (shown on 401), #token-change
 *   station:     #state (data-state = the station's state), #progress (<progress>, value = percent),
 *                #progress-label ("capturing, view 3 of 24, 12 %"), #scan-start, #scan-cancel,
 *                #scan-views, #action-msg, #last-error, #conn (data-live = "true" while /events is open)
 *   calibration: #calibration, #calib-start, #calib-guide, #calib-steps, #calib-instruction,
 *                #calib-continue, #calib-figures, #calib-msg
 *   scans:       #scan-list; each <li class="scan"> has data-scan-id and data-status, an
 *                <a class="open"> to the scan's page, a <button class="delete"> (asks to confirm:
 *                <button class="confirm-delete">), an <a class="archive"> (the .tar), and with
 *                [archive] on a <span class="archive-state"> (data-archive-state = queued | sending |
 *                archived | failed; its title the failure's reason)
 *   scan page:   #scan-view (data-scan-id), #tab-unfolded, #tab-relief, #tab-sections, #tab-distortion,
 *                a sherd's scan (metadata.json's sherd.fragment) also #tab-interior (the interior's
 *                development, preview face=interior), #tab-thickness and #tab-profile (the stored
 *                thickness.png and profile.png; profile.svg is a download: #sherd-svg), and
 *                #sherd-figures (data-rim-mm, data-rim-sd-mm, data-arc-deg): #sherd-rim
 *                ("rim diameter 160.2 ± 0.4 mm"), #sherd-arc ("arc 60.1°"), #sherd-more,
 *                #preview-img (data-state = "loading" | "ready" | "error", data-source = "stored" |
 *                "preview", data-params = the query the shown image was rendered with, data-seq),
 *                #mm-per-px, #scale-bar, #scale-bar-label, #rows, #cols, #filter-lo, #filter-hi,
 *                #dial (drag it round: pointer events, mouse, pen or touch; arrow keys),
 *                #rotate-deg, #method, #save-render, #save-msg, #render-files, #file-list
 *
 *   the find's record (record.js): #record-panel, #record-<field> (site, trench, context, find,
 *                material, operator, notes), #record-read-label, #record-msg; the list's filter
 *                #filter-find, #filter-context, #filter-apply, #filter-clear; each card's
 *                <div class="record">; on the scan page #scan-record-<field>, #scan-record-by,
 *                #scan-record-save, #scan-record-msg, #scan-record-log (one <li> an edit)
 *
 * Routes (location.hash): "#/" the station and its scans, "#/scan/<id>" one scan.
 */
'use strict';

const API = '/api/v1';
const TOKEN_KEY = 'relicscan.token';
const DEBOUNCE_MS = 150;
const SCAN_ID = /^\d{8}-\d{6}-\d{2}$/;

const $ = (id) => document.getElementById(id);
const el = (tag, props = {}, ...children) => {
	const e = document.createElement(tag);
	for (const [k, v] of Object.entries(props)) {
		if (k === 'class') e.className = v;
		else if (k === 'dataset') Object.assign(e.dataset, v);
		else if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
		else if (v !== undefined && v !== null && v !== false) e.setAttribute(k, v === true ? '' : v);
	}
	for (const c of children) if (c !== null && c !== undefined) e.append(c);
	return e;
};

/* ---------- token and requests ---------- */

let token = localStorage.getItem(TOKEN_KEY) || '';

class ApiError extends Error {
	constructor(status, error, detail) {
		super(detail || error || ('HTTP ' + status));
		this.status = status;
		this.error = error;
		this.detail = detail;
	}
}

/* Downloads: the token rides in a fetch's Authorization header, never in a URL (where history,
 * logs and Referer headers would keep it); the file is handed to the browser as a blob. The link's
 * href is the plain path (no token: opened by hand it gets 401). */
function downloadLink(path, name, text, props = {}) {
	return el('a', Object.assign({ href: path, download: name, dataset: { download: path },
		onclick: (ev) => { ev.preventDefault(); download(path, name, ev.currentTarget); } }, props), text);
}
async function download(path, name, link) {
	link.dataset.state = 'loading';
	try {
		const blob = await (await api(path, { raw: true, cache: 'default' })).blob();
		const url = URL.createObjectURL(blob);
		const a = el('a', { href: url, download: name, hidden: true });
		document.body.append(a);
		a.click();
		a.remove();
		setTimeout(() => URL.revokeObjectURL(url), 60000);
		link.dataset.state = 'done';
	} catch (e) {
		link.dataset.state = 'error';
		link.title = errorWords(e);
	}
}

/* cache: stored files never change (the daemon sends them immutable, with their sha256 as ETag):
 * 'default' for those; everything else is asked afresh. */
async function api(path, { method = 'GET', body, signal, raw = false, cache = 'no-store' } = {}) {
	const headers = { Authorization: 'Bearer ' + token };
	if (body !== undefined) headers['Content-Type'] = 'application/json';
	let res;
	try {
		res = await fetch(path.startsWith('/') ? path : API + '/' + path, {
			method, headers, signal, cache,
			body: body === undefined ? undefined : JSON.stringify(body),
		});
	} catch (e) {
		if (e.name === 'AbortError') throw e;
		throw new ApiError(0, 'network', 'The station does not answer (' + e.message + ').');
	}
	if (!res.ok) {
		let j = {};
		try { j = await res.json(); } catch (_) { /* not JSON */ }
		if (res.status === 401) askToken('The station refused the token (401 unauthorized). ' +
			'Type the token that relicscan token prints on the station.');
		throw new ApiError(res.status, j.error, j.detail);
	}
	if (raw) return res;
	const text = await res.text();
	if (!(res.headers.get('Content-Type') || '').includes('json') || !text) return text;
	try { return JSON.parse(text); } catch (_) { return text; }
}

function errorWords(e) {
	if (!(e instanceof ApiError)) return String(e && e.message || e);
	const what = {
		400: 'The station refused the request',
		401: 'The token is wrong',
		404: 'Not found',
		409: 'The station is busy',
		413: 'The request is too large',
		503: 'The station is not calibrated',
		507: 'The station\'s disk is too full',
	}[e.status] || (e.status ? 'Error ' + e.status : 'No connection');
	return what + (e.detail ? ': ' + e.detail : e.error ? ' (' + e.error + ')' : '') +
		(/[.!?]$/.test(e.detail || '') ? '' : '.');
}

/* A transient message (a job "started") goes when the job ends. */
function showMsg(node, text, kind = 'info', transient = false) {
	node.textContent = text || '';
	node.dataset.kind = kind;
	node.dataset.transient = transient ? 'true' : 'false';
	node.hidden = !text;
}

function askToken(message) {
	const panel = $('token-panel');
	panel.hidden = false;
	$('app').hidden = !token;  // nothing works without a token
	$('token-cancel').hidden = !token;
	$('token-input').value = '';
	showMsg($('token-msg'), message || '', message ? 'error' : 'info');
	if (message) stopEvents();
	$('token-input').focus();
}

$('token-form').addEventListener('submit', async (ev) => {
	ev.preventDefault();
	const t = $('token-input').value.trim();
	if (!t) return;
	showMsg($('token-msg'), 'Checking the token...', 'info');
	try {
		const res = await fetch(API + '/status', { headers: { Authorization: 'Bearer ' + t }, cache: 'no-store' });
		if (res.status === 401) {
			showMsg($('token-msg'), 'The station refused this token (401 unauthorized). Check it: relicscan token on the station prints it.', 'error');
			return;
		}
		if (!res.ok) throw new Error('HTTP ' + res.status);
		token = t;
		localStorage.setItem(TOKEN_KEY, t);
		showMsg($('token-msg'), '');
		$('token-panel').hidden = true;
		start();
	} catch (e) {
		showMsg($('token-msg'), 'The station does not answer (' + e.message + ').', 'error');
	}
});
$('token-change').addEventListener('click', () => askToken(''));
$('token-cancel').addEventListener('click', () => { $('token-panel').hidden = true; $('app').hidden = false; });

/* ---------- the station: state, progress, events ---------- */

const WORKING = new Set(['homing', 'capturing', 'reconstructing', 'merging', 'unfolding', 'saving', 'calibrating']);
let station = null;  // the last /status document
let events = null;
let eventsRetry = null;

function stageWords(job) {
	if (!job) return '';
	let s = job.stage === 'calibrating' ? '' : (job.stage || job.kind);
	if (job.stage === 'capturing' && job.views) s += ', view ' + job.view + ' of ' + job.views;
	if (job.kind === 'calibration' && job.placements) s += (s ? ', ' : '') + 'placement ' + job.placement + ' of ' + job.placements;
	if (typeof job.percent === 'number') s += (s ? ', ' : '') + Math.round(job.percent) + ' %';
	return s;
}

function applyStatus(st) {
	station = st;
	const state = st.state || 'unknown';
	const job = st.job || null;
	const busy = !!job || WORKING.has(state);
	const stateNode = $('state');
	stateNode.dataset.state = state;
	stateNode.textContent = state;
	$('scan-start').disabled = busy;
	$('calib-start').disabled = busy;
	$('scan-cancel').disabled = !busy;
	if ($('app').dataset.busy === 'true' && !busy) {
		for (const id of ['action-msg', 'calib-msg']) if ($(id).dataset.transient === 'true') showMsg($(id), '');
	}
	$('app').dataset.busy = busy ? 'true' : 'false';
	applyProgress(job, state);
	applyError(st.last_error, state);
	applyCalibration(st);
	const dev = st.devices || {};
	$('station-info').textContent = [
		st.version ? 'relicscan ' + st.version : '',
		typeof st.free_mb === 'number' ? (st.free_mb / 1024).toFixed(1) + ' GB free' : '',
		['turntable', 'camera', 'projector'].filter((k) => dev[k]).map((k) => k + ': ' + dev[k]).join(', '),
	].filter(Boolean).join(' · ');
}

function applyProgress(job, state) {
	const bar = $('progress');
	const label = $('progress-label');
	if (job) {
		bar.value = Math.max(0, Math.min(100, job.percent || 0));
		bar.dataset.stage = job.stage || '';
		label.textContent = (job.kind === 'calibration' ? 'calibration: ' : 'scan ' + (job.id || '') + ': ') + stageWords(job);
	} else {
		bar.value = state === 'done' ? 100 : 0;
		bar.dataset.stage = '';
		label.textContent = {
			idle: 'idle: put the relic on the turntable and press Scan',
			done: 'done: the last job finished; ready for the next',
			failed: 'failed: see the error below; ready for the next',
			cancelled: 'cancelled; ready for the next',
		}[state] || state;
	}
}

/* last_error.error: the part that failed (the daemon's names), else the job's kind. */
const DEVICE_WORDS = {
	camera: 'The camera failed', turntable: 'The turntable failed', projector: 'The projector failed',
	button: 'The button failed', 'status LED': 'The status LED failed', storage: 'Storing the scan failed',
	scan: 'The scan failed', calibration: 'The calibration failed',
};
function applyError(err, state) {
	const box = $('last-error');
	if (!err) { box.hidden = true; return; }
	box.hidden = false;
	box.dataset.current = state === 'failed' ? 'true' : 'false';
	$('last-error-title').textContent = (DEVICE_WORDS[err.error] || ('Last error: ' + (err.error || 'unknown'))) + ': ';
	$('last-error-detail').textContent = err.detail || '';
	$('last-error-at').textContent = err.at ? ' (' + formatTime(err.at) + ')' : '';
}

function stopEvents() {
	if (events) events.abort();
	events = null;
	clearTimeout(eventsRetry);
	$('conn').dataset.live = 'false';
}

/* The server-sent events read through fetch (the token in the Authorization header, not in the
 * URL as EventSource would need): the stream's text split into events at blank lines. */
function startEvents() {
	stopEvents();
	const ctl = new AbortController();
	events = ctl;
	const handlers = {
		state: applyStatus,
		progress: (p) => {
			if (!station) return;
			station.job = Object.assign({}, station.job || {}, p);
			if (p.stage) station.state = p.stage;
			applyStatus(station);
		},
		scan_done: (d) => {
			showMsg($('action-msg'), 'Scan ' + d.id + ' done: ' + formatPoints(d.points) + ' points.', 'ok');
			loadScans();
		},
		calibration_done: (c) => {
			if (station) { station.calibration = c; applyCalibration(station); }
			showMsg($('calib-msg'), 'Calibration stored.', 'ok');
			$('calibration').open = true;
		},
		// A job's failure: an "error" event with JSON data.
		error: (e) => applyError(Object.assign({ at: new Date().toISOString() }, e), 'failed'),
	};
	const dispatch = (block) => {
		let name = 'message', data = '';
		for (const line of block.split('\n')) {
			if (line.startsWith('event:')) name = line.slice(6).trim();
			else if (line.startsWith('data:')) data += (data ? '\n' : '') + line.slice(5).replace(/^ /, '');
		}
		if (!data || !handlers[name]) return;
		let parsed = null;
		try { parsed = JSON.parse(data); } catch (_) { return; }
		handlers[name](parsed);
	};
	(async () => {
		const res = await api('events', { raw: true, signal: ctl.signal });
		$('conn').dataset.live = 'true';
		$('conn').title = 'live';
		const reader = res.body.getReader();
		const decoder = new TextDecoder();
		let buf = '';
		for (;;) {
			const { value, done } = await reader.read();
			if (done) break;
			buf += decoder.decode(value, { stream: true }).replace(/\r\n?/g, '\n');
			for (let end; (end = buf.indexOf('\n\n')) >= 0;) {
				dispatch(buf.slice(0, end));
				buf = buf.slice(end + 2);
			}
		}
	})().catch((e) => {
		if (e && e.name === 'AbortError') return;
	}).finally(() => {
		if (events !== ctl) return; // stopped or replaced
		events = null;
		$('conn').dataset.live = 'false';
		$('conn').title = 'reconnecting';
		// The server refused the stream (401?) or went away: ask /status why, then retry.
		refreshStatus().then((ok) => {
			if (ok) eventsRetry = setTimeout(startEvents, 2000);
		});
	});
}

async function refreshStatus() {
	try {
		applyStatus(await api('status'));
		return true;
	} catch (e) {
		if (e.status === 401) return false;
		$('state').textContent = 'no connection';
		$('state').dataset.state = 'unknown';
		eventsRetry = setTimeout(() => refreshStatus().then((ok) => ok && startEvents()), 5000);
		return false;
	}
}

async function post(path, body, msgNode) {
	try {
		const r = await api(path, { method: 'POST', body });
		return r;
	} catch (e) {
		showMsg(msgNode, errorWords(e), 'error');
		return null;
	}
}

$('scan-start').addEventListener('click', async () => {
	const views = parseInt($('scan-views').value, 10);
	const body = Object.assign(Number.isFinite(views) ? { views } : {}, recordForScan());
	showMsg($('action-msg'), '');
	$('scan-start').disabled = true;
	const r = await post('scans', body, $('action-msg'));
	if (r) { showMsg($('action-msg'), 'Scan ' + r.id + ' started.', 'ok', true); recordScanStarted(); }
	else if (station) applyStatus(station);
});
$('scan-cancel').addEventListener('click', async () => {
	const r = await post('scans/current/cancel', undefined, $('action-msg'));
	if (r) showMsg($('action-msg'), 'Cancelling ' + r.id + '...', 'info', true);
});

/* ---------- calibration ---------- */

function applyCalibration(st) {
	const job = st.job;
	const calibrating = job && job.kind === 'calibration';
	$('calib-guide').hidden = !calibrating;
	if (calibrating) {
		$('calibration').open = true;
		const n = job.placements || 0;
		const k = job.placement || 0;
		const steps = $('calib-steps');
		if (steps.children.length !== n) {
			steps.replaceChildren(...Array.from({ length: n }, (_, i) => el('li', {}, 'placement ' + (i + 1))));
		}
		Array.from(steps.children).forEach((li, i) => {
			li.dataset.step = i + 1 < k ? 'done' : i + 1 === k ? 'current' : 'todo';
		});
		const text = job.instruction || 'wait...';
		const prefix = n && k >= 1 && !/^placement \d/i.test(text) ? 'Placement ' + k + ' of ' + n + ': ' : '';
		$('calib-instruction').textContent = prefix + text.charAt(0).toUpperCase() + text.slice(1);
	}
	const c = st.calibration;
	const fig = $('calib-figures');
	fig.hidden = !!calibrating;  // the new figures show at the end
	if (!c || !c.present) {
		$('calib-summary').textContent = 'none';
		fig.replaceChildren(el('dt', {}, 'calibration'), el('dd', {}, 'none: a scan on real hardware needs one'));
		return;
	}
	$('calib-summary').textContent = c.created ? formatTime(c.created) : '';
	const rows = [
		['file', c.file],
		['created', c.created && formatTime(c.created)],
		['camera rms', fmtNum(c.rms_camera, 3, ' px')],
		['projector rms', fmtNum(c.rms_projector, 3, ' px')],
		['stereo rms', fmtNum(c.rms_stereo, 3, ' px')],
		['turntable axis rms', fmtNum(c.axis_rms_mm, 3, ' mm')],
	].filter(([, v]) => v);
	fig.replaceChildren(...rows.flatMap(([k, v]) => [el('dt', {}, k), el('dd', {}, v)]));
}

$('calib-start').addEventListener('click', async () => {
	showMsg($('calib-msg'), '');
	const r = await post('calibration', undefined, $('calib-msg'));
	if (r) showMsg($('calib-msg'), 'Calibration started: follow the placements below.', 'ok', true);
});
$('calib-continue').addEventListener('click', async () => {
	try {
		await api('calibration/continue', { method: 'POST' });
		showMsg($('calib-msg'), 'Capturing this placement...', 'info', true);
	} catch (e) {
		showMsg($('calib-msg'), e.status === 409
			? 'The station is not waiting for the board now' + (e.detail ? ' (' + e.detail + ')' : '') + '.'
			: errorWords(e), 'error', true);
	}
});

/* ---------- the list of scans ---------- */

const thumbs = new Map();  // scan id -> blob URL
let thumbQueue = [];
let thumbActive = 0;
const thumbObserver = 'IntersectionObserver' in window ? new IntersectionObserver((entries) => {
	for (const e of entries) {
		if (e.isIntersecting) {
			thumbObserver.unobserve(e.target);
			queueThumb(e.target);
		}
	}
}, { rootMargin: '200px' }) : null;

function queueThumb(img) {
	thumbQueue.push(img);
	pumpThumbs();
}
function pumpThumbs() {
	while (thumbActive < 2 && thumbQueue.length) {
		const img = thumbQueue.shift();
		const id = img.dataset.scanId;
		if (thumbs.has(id)) { img.src = thumbs.get(id); continue; }
		thumbActive++;
		api(img.dataset.url, { raw: true, cache: 'default' })
			.then((r) => r.blob())
			.then((b) => {
				const url = URL.createObjectURL(b);
				thumbs.set(id, url);
				img.src = url;
			})
			.catch(() => { img.alt = 'no image'; img.classList.add('missing'); })
			.finally(() => { thumbActive--; pumpThumbs(); });
	}
}

function formatTime(iso) {
	const d = new Date(iso);
	if (isNaN(d)) return iso || '';
	return d.toLocaleString(undefined, { year: 'numeric', month: 'short', day: 'numeric', hour: '2-digit', minute: '2-digit' });
}
function formatPoints(n) {
	return typeof n === 'number' ? n.toLocaleString('en-US') : '?';
}
function fmtNum(v, digits, unit = '') {
	return typeof v === 'number' ? v.toFixed(digits) + unit : '';
}
function formatBytes(n) {
	if (typeof n !== 'number') return '';
	if (n < 1024) return n + ' B';
	if (n < 1024 * 1024) return (n / 1024).toFixed(1) + ' KiB';
	return (n / 1024 / 1024).toFixed(1) + ' MiB';
}
function scanPath(id) { return API + '/scans/' + encodeURIComponent(id); }

let scansLoading = null;
async function loadScans() {
	if (scansLoading) return scansLoading;
	scansLoading = (async () => {
		try {
			const { scans } = await api('scans' + scanFilterQuery());
			renderScans(scans || []);
		} catch (e) {
			showMsg($('scans-msg'), errorWords(e), 'error');
		} finally {
			scansLoading = null;
		}
	})();
	return scansLoading;
}

function renderScans(scans) {
	const list = $('scan-list');
	const ids = new Set(scans.map((s) => s.id));
	for (const [id, url] of thumbs) if (!ids.has(id)) { URL.revokeObjectURL(url); thumbs.delete(id); }
	showMsg($('scans-msg'), scans.length ? '' : scanFilterQuery() ? 'No scan has that find number and context.'
		: 'No scans yet: put a relic on the turntable and press Scan.', 'info');
	thumbQueue = [];
	list.replaceChildren(...scans.map(scanCard));
	showArchiveStates(scans);
}

function scanCard(s) {
	const img = el('img', { class: 'thumb', alt: 'unfolded image of ' + s.id, dataset: { scanId: s.id } });
	if (s.thumbnail) {
		img.dataset.url = s.thumbnail;
		if (thumbs.has(s.id)) img.src = thumbs.get(s.id);
		else if (thumbObserver) thumbObserver.observe(img);
		else queueThumb(img);
	} else {
		img.classList.add('missing');
		img.alt = 'no image';
	}
	const href = '#/scan/' + encodeURIComponent(s.id);
	const confirmRow = el('div', { class: 'confirm', hidden: true },
		el('span', {}, 'Delete scan ' + s.id + ' for good?'),
		el('button', { type: 'button', class: 'danger confirm-delete', onclick: () => deleteScan(s.id, card) }, 'Delete'),
		el('button', { type: 'button', class: 'quiet', onclick: () => { confirmRow.hidden = true; } }, 'Keep'));
	const files = el('details', { class: 'card-files', ontoggle: (ev) => { if (ev.target.open) fillFiles(s.id, fileList); } },
		el('summary', {}, 'files'));
	const fileList = el('ul', { class: 'files' });
	files.append(fileList);
	const card = el('li', { class: 'scan', dataset: { scanId: s.id, status: s.status || '' } },
		el('a', { class: 'open thumb-link', href }, img),
		el('div', { class: 'card-body' },
			el('a', { class: 'open title', href }, formatTime(s.started) || s.id),
			el('div', { class: 'muted small' }, s.id),
			recordLine(s),
			el('div', {}, el('span', { class: 'points' }, formatPoints(s.points) + ' points'), ' ',
				el('span', { class: 'badge', dataset: { status: s.status || '' } }, s.status || '?')),
			el('div', { class: 'row small-gap' },
				downloadLink(scanPath(s.id) + '/archive', s.id + '.tar', '.tar', { class: 'button archive' }),
				el('button', { type: 'button', class: 'quiet delete', onclick: () => { confirmRow.hidden = false; } }, 'delete')),
			confirmRow,
			files));
	return card;
}

async function fillFiles(id, list) {
	try {
		const m = await api(scanPath(id));
		list.replaceChildren(...fileItems(id, m.files || {}));
	} catch (e) {
		list.replaceChildren(el('li', { class: 'msg', dataset: { kind: 'error' } }, errorWords(e)));
	}
}

function fileItems(id, files) {
	const items = Object.keys(files).sort().map((name) => el('li', {},
		downloadLink(scanPath(id) + '/files/' + encodeURIComponent(name), name, name),
		' ', el('span', { class: 'muted small' }, formatBytes(files[name].size))));
	items.push(el('li', {}, downloadLink(scanPath(id) + '/archive', id + '.tar', id + '.tar', { class: 'archive' }),
		' ', el('span', { class: 'muted small' }, 'everything, one file')));
	return items;
}

async function deleteScan(id, card) {
	try {
		await api(scanPath(id), { method: 'DELETE' });
		card.remove();
		const url = thumbs.get(id);
		if (url) { URL.revokeObjectURL(url); thumbs.delete(id); }
		showMsg($('action-msg'), 'Scan ' + id + ' deleted.', 'ok');
		if (!$('scan-list').children.length) loadScans();
	} catch (e) {
		showMsg($('action-msg'), errorWords(e), 'error');
	}
}
$('scans-refresh').addEventListener('click', loadScans);

/* ---------- one scan: the image and the paper's controls ---------- */

const view = {
	id: null,
	manifest: null,
	image: 'unfolded',
	seq: 0,          // the last change's number
	shown: 0,        // the number of the change the shown image answers
	inFlight: null,  // {seq, controller}
	pending: false,  // a change came while a request was in flight
	timer: null,
	blobUrl: null,
	mmPerPx: null,
	defaults: { rows: 20, cols: 36 },
};

function controlValues() {
	let lo = parseFloat($('filter-lo').value);
	let hi = parseFloat($('filter-hi').value);
	if (lo > hi) [lo, hi] = [hi, lo];
	return {
		rows: parseInt($('rows').value, 10),
		cols: parseInt($('cols').value, 10),
		rotate_deg: normDeg(parseFloat($('rotate-deg').value) || 0),
		filter: [lo, hi],
		method: $('method').value,
	};
}

function previewQuery(v, tab, width) {
	const t = tabOf(tab);
	const q = new URLSearchParams({
		image: t.image,
		rows: v.rows,
		cols: v.cols,
		rotate_deg: +v.rotate_deg.toFixed(2),
		filter: v.filter[0].toFixed(2) + ':' + v.filter[1].toFixed(2),
		method: v.method,
		width,
	});
	if (t.face) q.set('face', t.face);
	return q.toString();
}

function previewWidth() {
	const fig = $('figure');
	const css = fig.clientWidth || 800;
	const px = Math.round(css * Math.min(window.devicePixelRatio || 1, 2) / 64) * 64;
	return Math.max(64, Math.min(4096, px || 1024));
}

/* Every change of a control: debounced, then one request at a time; the latest wins. */
function changed() {
	view.seq++;
	updateOutputs();
	clearTimeout(view.timer);
	view.timer = setTimeout(requestPreview, DEBOUNCE_MS);
}

function requestPreview() {
	if (!view.id) return;
	if (!tabOf(view.image).image) { view.timer = null; return; } // a stored image only (thickness, profile)
	if (view.inFlight) { view.pending = true; return; }
	const seq = view.seq;
	const id = view.id;
	const image = view.image;
	const query = previewQuery(controlValues(), image, previewWidth());
	const controller = new AbortController();
	view.inFlight = { seq, controller };
	view.pending = false;
	setBusy(true);
	api(scanPath(id) + '/preview?' + query, { raw: true, signal: controller.signal })
		.then(async (res) => {
			const blob = await res.blob();
			// Stale: another scan or tab by now, or an answer older than the one shown.
			if (id !== view.id || image !== view.image || seq <= view.shown) return;
			const mm = parseFloat(res.headers.get('X-Mm-Per-Px'));
			const wmm = parseFloat(res.headers.get('X-Image-Width-Mm'));
			const hmm = parseFloat(res.headers.get('X-Image-Height-Mm'));
			await showImage(blob, { source: 'preview', params: query, seq, mmPerPx: mm, widthMm: wmm, heightMm: hmm });
			showMsg($('preview-msg'), '');
		})
		.catch((e) => {
			if (e.name === 'AbortError') return;
			if (id !== view.id) return;
			$('preview-img').dataset.state = 'error';
			showMsg($('preview-msg'), errorWords(e), 'error');
		})
		.finally(() => {
			if (view.inFlight && view.inFlight.seq === seq) view.inFlight = null;
			if (view.pending || (view.id === id && view.seq > seq && !view.timer)) {
				view.pending = false;
				requestPreview();
			} else {
				setBusy(false);
			}
		});
	view.timer = null;
}

async function showImage(blob, info) {
	const img = $('preview-img');
	const url = URL.createObjectURL(blob);
	const probe = new Image();
	probe.src = url;
	try { await probe.decode(); } catch (_) {
		URL.revokeObjectURL(url);
		throw new ApiError(0, 'image', 'The station sent an image this browser cannot show.');
	}
	// Stale by now: a newer preview is shown (a stored image only stands in until the first one).
	if (info.source === 'stored' ? view.shown > 0 : info.seq <= view.shown) { URL.revokeObjectURL(url); return; }
	img.src = url;
	try { await img.decode(); } catch (_) { /* shown anyway */ }
	if (view.blobUrl) URL.revokeObjectURL(view.blobUrl);
	view.blobUrl = url;
	if (info.seq !== undefined) view.shown = info.seq;
	view.mmPerPx = Number.isFinite(info.mmPerPx) && info.mmPerPx > 0 ? info.mmPerPx : null;
	img.dataset.source = info.source;
	img.dataset.params = info.params || '';
	img.dataset.seq = String(view.shown);
	img.dataset.state = info.source === 'stored' ? 'loading' : 'ready'; // 'file': a stored-only tab
	img.alt = view.image + ' image of scan ' + view.id;
	$('mm-per-px').textContent = view.mmPerPx ? view.mmPerPx.toFixed(4) + ' mm per pixel' : '';
	$('image-size-mm').textContent = Number.isFinite(info.widthMm) && Number.isFinite(info.heightMm)
		? '· ' + info.widthMm.toFixed(1) + ' × ' + info.heightMm.toFixed(1) + ' mm'
		: '';
	drawScaleBar();
}

function setBusy(b) {
	$('figure').dataset.busy = b ? 'true' : 'false';
	if (b && $('preview-img').dataset.state !== 'ready') $('preview-img').dataset.state = 'loading';
}

/* What each tab shows: the preview's image and face (none: the stored file only, the controls do
 * not change it) and the stored file shown at once. */
const TABS = {
	unfolded: { image: 'unfolded', stored: 'unfolded.png' },
	relief: { image: 'relief', stored: 'relief.png' },
	sections: { image: 'sections', stored: 'sections.png' },
	distortion: { image: 'distortion', stored: 'distortion.png' },
	interior: { image: 'unfolded', face: 'interior', stored: 'interior_unfolded.png' },
	thickness: { stored: 'thickness.png' },
	profile: { stored: 'profile.png' },
};
const tabOf = (name) => TABS[name] || TABS.unfolded;

/* The images that carry a legend of their own (a colour bar and a scale bar in a strip under the
 * image, core/unfold raster.cpp): the page's bar would cover it. One legend per image. */
const OWN_LEGEND = new Set(['relief', 'distortion', 'thickness', 'profile']);

/* A bar of a round length (1, 2 or 5 times a power of ten, in mm) about a fifth of the shown width. */
function drawScaleBar() {
	const img = $('preview-img');
	const bar = $('scale-bar');
	if (!view.mmPerPx || !img.naturalWidth || !img.clientWidth || OWN_LEGEND.has(view.image)) { bar.hidden = true; return; }
	const cssPerPx = img.clientWidth / img.naturalWidth;
	const target = img.naturalWidth * view.mmPerPx / 5;
	const p = Math.pow(10, Math.floor(Math.log10(target)));
	const mm = [5, 2, 1].map((k) => k * p).find((m) => m <= target) || p;
	const lengthCss = mm / view.mmPerPx * cssPerPx;
	bar.hidden = false;
	$('scale-bar-line').style.width = lengthCss.toFixed(1) + 'px';
	$('scale-bar-label').textContent = (mm >= 10 ? mm.toFixed(0) : +mm.toPrecision(2)) + ' mm';
	bar.dataset.mm = String(mm);
}
window.addEventListener('resize', drawScaleBar);

function updateOutputs() {
	const v = controlValues();
	$('rows-out').textContent = v.rows;
	$('cols-out').textContent = v.cols;
	$('filter-out').textContent = v.filter[0].toFixed(2) + ' – ' + v.filter[1].toFixed(2);
	const fill = $('filter-fill');
	fill.style.left = (v.filter[0] * 100) + '%';
	fill.style.right = ((1 - v.filter[1]) * 100) + '%';
	setDial(v.rotate_deg);
}

/* The filter's two handles: neither passes the other. */
for (const [id, other, isLo] of [['filter-lo', 'filter-hi', true], ['filter-hi', 'filter-lo', false]]) {
	$(id).addEventListener('input', () => {
		const a = parseFloat($(id).value);
		const b = parseFloat($(other).value);
		if (isLo ? a > b : a < b) $(id).value = b;
		// The lower handle on top when both sit at the right end, so it can be dragged back.
		$('filter-lo').style.zIndex = parseFloat($('filter-lo').value) > 0.5 ? 3 : 1;
		changed();
	});
}
for (const id of ['rows', 'cols', 'method']) $(id).addEventListener('input', changed);
$('rotate-deg').addEventListener('input', () => {
	if ($('rotate-deg').value === '' || !Number.isFinite(parseFloat($('rotate-deg').value))) return;
	changed();
});
$('rotate-deg').addEventListener('change', () => {
	$('rotate-deg').value = fmtDeg(normDeg(parseFloat($('rotate-deg').value) || 0));
	changed();
});
for (const b of document.querySelectorAll('[data-nudge]')) {
	b.addEventListener('click', () => setRotation(dialDeg + parseFloat(b.dataset.nudge)));
}

/* ---------- the jog dial ---------- */

let dialDeg = 0;
function normDeg(d) { return ((d % 360) + 360) % 360; }
function fmtDeg(d) { return String(+d.toFixed(1)); }

function setDial(deg) {
	dialDeg = deg;
	// The angle is counter-clockwise seen from +Z, from +X (the paper's dial): screen y points down.
	$('dial-knob').setAttribute('transform', 'rotate(' + (-deg).toFixed(2) + ')');
	$('dial').setAttribute('aria-valuenow', fmtDeg(deg));
	$('dial').setAttribute('aria-valuetext', fmtDeg(deg) + ' degrees');
}

function setRotation(deg) {
	deg = normDeg(deg);
	$('rotate-deg').value = fmtDeg(deg);
	changed();
}

(function makeTicks() {
	const g = $('dial-ticks');
	for (let i = 0; i < 72; i++) {
		const a = i * 5 * Math.PI / 180;
		const r0 = i % 18 === 0 ? 80 : i % 6 === 0 ? 86 : 90;
		const line = document.createElementNS('http://www.w3.org/2000/svg', 'line');
		line.setAttribute('x1', (r0 * Math.cos(a)).toFixed(2));
		line.setAttribute('y1', (-r0 * Math.sin(a)).toFixed(2));
		line.setAttribute('x2', (95 * Math.cos(a)).toFixed(2));
		line.setAttribute('y2', (-95 * Math.sin(a)).toFixed(2));
		if (i % 18 === 0) line.setAttribute('class', 'major');
		g.append(line);
	}
})();

/* Drag round: the dial turns by the angle the pointer turns about its centre (a jog dial: grab
 * it anywhere). Pointer events cover mouse, pen and touch; touch-action: none in the CSS. */
(function dialDrag() {
	const dial = $('dial');
	let drag = null;
	const angleOf = (ev) => {
		const r = dial.getBoundingClientRect();
		const x = ev.clientX - (r.left + r.width / 2);
		const y = (r.top + r.height / 2) - ev.clientY;
		return Math.atan2(y, x) * 180 / Math.PI;
	};
	dial.addEventListener('pointerdown', (ev) => {
		if (ev.button !== undefined && ev.button > 0) return;
		ev.preventDefault();
		dial.setPointerCapture(ev.pointerId);
		drag = { id: ev.pointerId, last: angleOf(ev) };
		dial.classList.add('dragging');
		dial.focus({ preventScroll: true });
	});
	dial.addEventListener('pointermove', (ev) => {
		if (!drag || ev.pointerId !== drag.id) return;
		const a = angleOf(ev);
		let d = a - drag.last;
		if (d > 180) d -= 360;
		if (d < -180) d += 360;
		drag.last = a;
		if (d !== 0) setRotation(dialDeg + d);
	});
	const end = (ev) => {
		if (!drag || ev.pointerId !== drag.id) return;
		drag = null;
		dial.classList.remove('dragging');
	};
	dial.addEventListener('pointerup', end);
	dial.addEventListener('pointercancel', end);
	dial.addEventListener('keydown', (ev) => {
		const step = ev.shiftKey ? 15 : 1;
		const d = { ArrowLeft: step, ArrowUp: step, ArrowRight: -step, ArrowDown: -step, PageUp: 15, PageDown: -15 }[ev.key];
		if (d === undefined) return;
		ev.preventDefault();
		setRotation(dialDeg + d);
	});
	dial.addEventListener('wheel', (ev) => {
		ev.preventDefault();
		setRotation(dialDeg + (ev.deltaY < 0 ? 1 : -1) * (ev.shiftKey ? 15 : 1));
	}, { passive: false });
})();

/* ---------- tabs, save, open ---------- */

for (const tab of document.querySelectorAll('#tabs [role=tab]')) {
	tab.addEventListener('click', () => selectTab(tab.dataset.image));
}
function selectTab(image) {
	view.image = image;
	for (const t of document.querySelectorAll('#tabs [role=tab]')) t.setAttribute('aria-selected', t.dataset.image === image ? 'true' : 'false');
	if (view.inFlight) view.inFlight.controller.abort();
	view.inFlight = null;
	view.shown = 0;
	view.seq++;
	$('preview-img').dataset.state = 'loading';
	showStored(image);
	changed();
}

/* The stored image of the tab at once (when the scan has it), the preview with the controls after. */
async function showStored(image) {
	const id = view.id;
	const t = tabOf(image);
	const name = t.stored;
	if (!view.manifest || !view.manifest.files || !view.manifest.files[name]) {
		if (!t.image) {
			$('preview-img').dataset.state = 'error';
			showMsg($('preview-msg'), 'This scan has no ' + name + '.', 'error');
		}
		return;
	}
	try {
		const res = await api(scanPath(id) + '/files/' + name, { raw: true, cache: 'default' });
		const blob = await res.blob();
		if (id !== view.id || image !== view.image || view.shown > 0) return;
		const u = view.manifest.unfold || {};
		const own = image === 'unfolded' || image === 'thickness'; // at the exterior's pixel size
		await showImage(blob, { source: t.image ? 'stored' : 'file', params: '', mmPerPx: own ? u.mm_per_px : NaN });
	} catch (e) {
		/* the preview will tell; a stored-only image says so itself */
		if (!t.image && id === view.id && image === view.image) {
			$('preview-img').dataset.state = 'error';
			showMsg($('preview-msg'), errorWords(e), 'error');
		}
	}
}

$('save-render').addEventListener('click', async () => {
	if (!view.id) return;
	const v = controlValues();
	showMsg($('save-msg'), 'Saving the render...', 'info');
	$('save-render').disabled = true;
	try {
		const face = tabOf(view.image).face;
		const r = await api(scanPath(view.id) + '/unfold', { method: 'POST', body: face ? { ...v, face } : v });
		showMsg($('save-msg'), 'Saved as ' + r.id + ' (rotation ' + fmtDeg(v.rotate_deg) + '°, ' + v.rows + ' × ' + v.cols + ', ' + v.method + ').', 'ok');
		const files = r.files || {};
		$('render-files').replaceChildren(...Object.keys(files).sort().map((name) =>
			el('li', {}, downloadLink(files[name], r.id + '-' + name, r.id + '/' + name))));
	} catch (e) {
		showMsg($('save-msg'), errorWords(e), 'error');
	} finally {
		$('save-render').disabled = false;
	}
});

function resetControls() {
	const u = (view.manifest && view.manifest.unfold) || {};
	const cfg = (view.manifest && view.manifest.config && view.manifest.config.unfold) || {};
	const rows = u.rows || cfg.rows || view.defaults.rows;
	const cols = u.cols || cfg.cols || view.defaults.cols;
	$('rows').max = Math.max(200, rows);
	$('cols').max = Math.max(360, cols);
	$('rows').value = rows;
	$('cols').value = cols;
	$('filter-lo').value = 0;
	$('filter-hi').value = 1;
	$('rotate-deg').value = 0;
	$('method').value = 'paper';
	updateOutputs();
}
$('reset-controls').addEventListener('click', () => { resetControls(); changed(); });

async function openScan(id) {
	$('app').dataset.page = 'scan';
	$('scans-view').hidden = true;
	window.scrollTo(0, 0);
	$('scan-view').hidden = false;
	$('scan-view').dataset.scanId = id;
	$('scan-title').textContent = id;
	if (view.inFlight) view.inFlight.controller.abort();
	Object.assign(view, { id, manifest: null, seq: view.seq + 1, shown: 0, inFlight: null, pending: false, mmPerPx: null });
	const img = $('preview-img');
	img.removeAttribute('src');
	img.dataset.state = 'loading';
	img.dataset.source = '';
	img.dataset.params = '';
	$('scale-bar').hidden = true;
	$('mm-per-px').textContent = '';
	$('image-size-mm').textContent = '';
	showMsg($('save-msg'), '');
	showMsg($('preview-msg'), '');
	$('render-files').replaceChildren();
	$('file-list').replaceChildren();
	showSherd(id, null);
	showScanRecord(id);
	try {
		const m = await api(scanPath(id));
		if (view.id !== id) return;
		view.manifest = m;
		$('scan-title').textContent = (m.started ? formatTime(m.started) + ' · ' : '') + id;
		$('file-list').replaceChildren(...fileItems(id, m.files || {}));
		const meta = [
			['status', m.status], ['started', m.started && formatTime(m.started)], ['finished', m.finished && formatTime(m.finished)],
			['points', formatPoints(m.points)], ['views', Array.isArray(m.views) ? m.views.length : m.views],
			['mm per pixel', m.unfold && fmtNum(m.unfold.mm_per_px, 4)],
			['calibration', m.calibration && m.calibration.file],
			['software', m.software && (m.software.name + ' ' + m.software.version)],
		].filter(([, v]) => v !== undefined && v !== null && v !== '');
		$('scan-meta').replaceChildren(...meta.flatMap(([k, v]) => [el('dt', {}, k), el('dd', {}, String(v))]));
		await showSherd(id, m);
		if (view.id !== id) return;
	} catch (e) {
		showMsg($('preview-msg'), errorWords(e), 'error');
		if (e.status === 404) { img.dataset.state = 'error'; return; }
	}
	resetControls();
	selectTab('unfolded');
}

/* A sherd's scan (metadata.json's sherd, fragment true): its faces' tabs, and the rim's diameter
 * +- its sd and the arc. Anything else: the whole vessel's tabs only. */
async function showSherd(id, manifest) {
	let sherd = null;
	const files = (manifest && manifest.files) || {};
	if (files['metadata.json']) {
		try {
			const res = await api(scanPath(id) + '/files/metadata.json', { raw: true, cache: 'default' });
			const meta = JSON.parse(await res.text());
			if (meta && meta.sherd && meta.sherd.fragment) sherd = meta.sherd;
		} catch (_) { /* a whole vessel's page */ }
	}
	if (view.id !== id) return;
	const has = (name) => !!(sherd && files[name]);
	$('tab-interior').hidden = !has('interior_unfolded.png');
	$('tab-thickness').hidden = !has('thickness.png');
	$('tab-profile').hidden = !has('profile.png');
	$('tab-unfolded').textContent = sherd ? 'exterior' : 'unfolded';
	const box = $('sherd-figures');
	box.hidden = !sherd;
	for (const k of ['rimMm', 'rimSdMm', 'arcDeg']) delete box.dataset[k];
	$('sherd-rim').textContent = '';
	$('sherd-arc').textContent = '';
	$('sherd-more').textContent = '';
	$('sherd-svg').replaceChildren();
	if (!sherd) return;
	if (Number.isFinite(sherd.rim_diameter_mm)) {
		box.dataset.rimMm = String(sherd.rim_diameter_mm);
		box.dataset.rimSdMm = String(sherd.rim_diameter_sd_mm);
		$('sherd-rim').textContent = 'rim diameter ' + sherd.rim_diameter_mm.toFixed(1) + ' ± ' +
			(sherd.rim_diameter_sd_mm || 0).toFixed(1) + ' mm' +
			(Number.isFinite(sherd.rim_eve) ? ' (EVE ' + sherd.rim_eve.toFixed(2) + ')' : '') + ' ·';
	} else {
		$('sherd-rim').textContent = 'no rim ·';
	}
	if (Number.isFinite(sherd.arc_deg)) {
		box.dataset.arcDeg = String(sherd.arc_deg);
		$('sherd-arc').textContent = 'arc ' + sherd.arc_deg.toFixed(1) + '°';
	}
	const more = [];
	if (Number.isFinite(sherd.height_mm)) more.push('height ' + sherd.height_mm.toFixed(1) + ' mm');
	if (sherd.thickness_mm && Number.isFinite(sherd.thickness_mm.median))
		more.push('wall ' + sherd.thickness_mm.median.toFixed(1) + ' mm');
	$('sherd-more').textContent = more.length ? '· ' + more.join(' · ') : '';
	/* The drawing for publication: a download only (the store sends SVG as a file, never a page). */
	if (files['profile.svg'])
		$('sherd-svg').replaceChildren('· ', downloadLink(scanPath(id) + '/files/profile.svg', id + '-profile.svg', 'profile.svg'));
}

function closeScan() {
	if (view.inFlight) view.inFlight.controller.abort();
	clearTimeout(view.timer);
	Object.assign(view, { id: null, inFlight: null, pending: false, timer: null });
	$('scan-view').hidden = true;
	$('scans-view').hidden = false;
	$('app').dataset.page = 'list';
}

function route() {
	if (!token) return;
	const m = location.hash.match(/^#\/scan\/([^/]+)$/);
	const id = m ? decodeURIComponent(m[1]) : null;
	if (id && SCAN_ID.test(id)) {
		if (view.id !== id) openScan(id);
	} else {
		closeScan();
		loadScans();
	}
}
window.addEventListener('hashchange', route);

/* ---------- the archive: each scan's place in the queue to the project's storage ---------- */

let archiveTimer = null;

function archiveWords(a) {
	if (a.state === 'sending' && a.progress && a.progress.total_bytes > 0)
		return 'archive: sending ' + Math.floor(100 * a.progress.bytes / a.progress.total_bytes) + ' % (' +
			a.progress.phase + ')';
	if (a.state === 'sending' && a.progress) return 'archive: sending (' + a.progress.phase + ')';
	if (a.state === 'failed')
		return 'archive: failed' + (a.retry_in_s > 0 ? ', again in ' + a.retry_in_s + ' s' : ', trying again');
	return 'archive: ' + a.state;
}

/* Badges on the cards already shown; while any scan is queued, sending or failed, they follow. */
function showArchiveStates(scans) {
	let pending = false;
	for (const s of scans) {
		if (!s.archive) continue;
		const card = document.querySelector('#scan-list li.scan[data-scan-id="' + s.id + '"]');
		if (!card) continue;
		let badge = card.querySelector('.archive-state');
		if (!badge) {
			badge = el('span', { class: 'badge archive-state' });
			const body = card.querySelector('.card-body');
			(body || card).append(badge);
		}
		badge.dataset.archiveState = s.archive.state;
		badge.textContent = archiveWords(s.archive);
		badge.title = s.archive.reason || (s.archive.archived_at ? 'archived ' + s.archive.archived_at : '');
		pending = pending || s.archive.state !== 'archived';
	}
	clearTimeout(archiveTimer);
	archiveTimer = null;
	if (pending && !$('scans-view').hidden)
		archiveTimer = setTimeout(async () => {
			try {
				const { scans: now } = await api('scans');
				showArchiveStates(now || []);
			} catch (e) { /* the next list refresh shows it */ }
		}, 3000);
}

/* ---------- start ---------- */

async function start() {
	$('app').hidden = false;
	const ok = await refreshStatus();
	if (!ok && !token) return;
	if (ok) startEvents();
	loadLastRecord();
	route();
}

updateOutputs();
if (token) start();
else askToken('');
