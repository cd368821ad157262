/*
 * relicscan station page: the find's record (docs/api.md, "The find's record"). Loaded before
 * app.js, whose helpers ($, el, api, showMsg, errorWords, scanPath, loadScans) it calls once the
 * page runs; app.js calls recordForScan, recordScanStarted, scanFilterQuery, recordLine,
 * showScanRecord and loadLastRecord.
 */
'use strict';

const RECORD_FIELDS = ['site', 'trench', 'context', 'find', 'material', 'operator', 'notes'];

/* The next scan's record as typed (every field, "" included: what is shown is what is stored). */
function recordForScan() {
	const r = {};
	for (const f of RECORD_FIELDS) r[f] = document.getElementById('record-' + f).value.trim();
	return r;
}

/* After a scan started: the find's own fields go, site, trench, context and operator stay. */
function recordScanStarted() {
	for (const f of ['find', 'material', 'notes']) document.getElementById('record-' + f).value = '';
	recordSummary();
}

/* The folded panel's line: what the next scan will carry. */
function recordSummary() {
	const r = recordForScan();
	const parts = [[r.site, r.trench].filter(Boolean).join(' '), r.context && 'context ' + r.context,
		r.find ? 'find ' + r.find : 'no find number'].filter(Boolean);
	document.getElementById('record-summary').textContent = parts.join(' \u00b7 ');
}
document.getElementById('record-form').addEventListener('input', recordSummary);

/* Open or folded as the user left it (this browser). */
const RECORD_OPEN_KEY = 'relicscan.recordOpen';
document.getElementById('record-panel').open = localStorage.getItem(RECORD_OPEN_KEY) === 'true';
document.getElementById('record-panel').addEventListener('toggle', (ev) =>
	localStorage.setItem(RECORD_OPEN_KEY, ev.target.open ? 'true' : 'false'));

function fillRecord(prefix, record, only) {
	for (const f of only || RECORD_FIELDS)
		if (record && typeof record[f] === 'string') document.getElementById(prefix + f).value = record[f];
}

/* The station's last site, trench and operator, where nothing is typed yet. */
async function loadLastRecord() {
	try {
		const { record } = await api('record/last');
		for (const f of ['site', 'trench', 'operator']) {
			const input = document.getElementById('record-' + f);
			if (!input.value && record && record[f]) input.value = record[f];
		}
		recordSummary();
	} catch (_) { /* shown elsewhere (the token, the connection) */ }
}

document.getElementById('record-read-label').addEventListener('click', async () => {
	const msg = document.getElementById('record-msg');
	const button = document.getElementById('record-read-label');
	button.disabled = true;
	showMsg(msg, 'Reading the label...', 'info');
	try {
		const r = await api('label/read', { method: 'POST' });
		fillRecord('record-', r.record, ['site', 'trench', 'context', 'find', 'material']);
		recordSummary();
		showMsg(msg, 'Label read: find ' + (r.record.find || '?') + '.', 'ok');
	} catch (e) {
		showMsg(msg, errorWords(e), 'error');
	} finally {
		button.disabled = false;
	}
});

/* The list's filter: exact find number and context. */
function scanFilterQuery() {
	const q = new URLSearchParams();
	for (const f of ['find', 'context']) {
		const v = document.getElementById('filter-' + f).value.trim();
		if (v) q.set(f, v);
	}
	const s = q.toString();
	return s ? '?' + s : '';
}
/* The forms' submit is the page's own (a real submit would load the page again). */
document.getElementById('record-form').addEventListener('submit', (ev) => ev.preventDefault());
document.getElementById('scan-filter').addEventListener('submit', (ev) => { ev.preventDefault(); loadScans(); });
document.getElementById('filter-clear').addEventListener('click', () => {
	document.getElementById('filter-find').value = '';
	document.getElementById('filter-context').value = '';
	loadScans();
});

/* A card's line: find number, context, site and trench. */
function recordLine(s) {
	const r = s.record || {};
	const parts = [];
	if (r.find) parts.push('find ' + r.find);
	if (r.context) parts.push('context ' + r.context);
	if (r.site || r.trench) parts.push([r.site, r.trench].filter(Boolean).join(' '));
	return el('div', { class: 'record small', dataset: { find: r.find || '', context: r.context || '' } },
		parts.length ? parts.join(' · ') : 'no record');
}

/* The scan page's record: its fields to edit and its log. */
let recordScanId = null;
async function showScanRecord(id) {
	recordScanId = id;
	const msg = document.getElementById('scan-record-msg');
	showMsg(msg, '');
	document.getElementById('scan-record-log').replaceChildren();
	try {
		const r = await api(scanPath(id) + '/record');
		if (recordScanId !== id) return;
		fillRecord('scan-record-', r.record);
		renderRecordLog(r.log || []);
	} catch (e) {
		showMsg(msg, errorWords(e), 'error');
	}
}

function renderRecordLog(log) {
	document.getElementById('scan-record-log').replaceChildren(...log.map((e) =>
		el('li', { dataset: { field: e.field } },
			el('span', { class: 'muted' }, (e.at || '') + ' ' + (e.by || '') + ': '),
			e.field + ' ', el('del', {}, e.old || '(empty)'), ' \u2192 ', el('ins', {}, e.new || '(empty)'))));
}

document.getElementById('scan-record-form').addEventListener('submit', async (ev) => {
	ev.preventDefault();
	const id = recordScanId;
	const msg = document.getElementById('scan-record-msg');
	if (!id) return;
	const body = {};
	for (const f of RECORD_FIELDS) body[f] = document.getElementById('scan-record-' + f).value.trim();
	const by = document.getElementById('scan-record-by').value.trim();
	if (by) body.by = by;
	try {
		const r = await api(scanPath(id), { method: 'PATCH', body });
		fillRecord('scan-record-', r.record);
		renderRecordLog(r.log || []);
		showMsg(msg, 'Saved.', 'ok');
	} catch (e) {
		showMsg(msg, errorWords(e), 'error');
	}
});
