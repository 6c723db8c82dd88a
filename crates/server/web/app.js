// heatseek's page: search by dropping a model, browse and grow the library,
// watch tasks, and look at any shape in 3D with its heat kernel signature.
// Plain modules, no build step; three.js is vendored under /vendor.

import * as THREE from 'three';
import { OrbitControls } from '/vendor/OrbitControls.js';

const $ = (sel) => document.querySelector(sel);
const keyInput = $('#key');
keyInput.value = localStorage.getItem('heatseek-key') || '';
keyInput.addEventListener('change', () => localStorage.setItem('heatseek-key', keyInput.value.trim()));

// ------------------------------------------------------------------ API

class ApiError extends Error {
  constructor(status, code, message) {
    super(message);
    this.status = status;
    this.code = code;
  }
}

/** Calls the API; every failure becomes an ApiError with a readable message. */
async function api(method, path, body, contentType) {
  const headers = {};
  const key = keyInput.value.trim();
  if (key) headers['Authorization'] = `Bearer ${key}`;
  if (contentType) headers['Content-Type'] = contentType;
  let response;
  try {
    response = await fetch(path, { method, headers, body });
  } catch (e) {
    throw new ApiError(0, 'network', `the server cannot be reached (${e.message})`);
  }
  const type = response.headers.get('content-type') || '';
  if (!response.ok) {
    let code = `http_${response.status}`;
    let message = `${response.status} ${response.statusText}`;
    if (type.includes('json')) {
      const e = await response.json().catch(() => null);
      if (e && e.error) { code = e.error.code; message = e.error.message; }
    }
    throw new ApiError(response.status, code, message);
  }
  return type.includes('json') ? response.json() : response;
}

function showError(e) {
  const text = e instanceof ApiError ? `${e.message} (${e.code})` : String(e.message || e);
  $('#error-text').textContent = text;
  $('#error').hidden = false;
}
$('#error-close').addEventListener('click', () => { $('#error').hidden = true; });
window.addEventListener('unhandledrejection', (ev) => showError(ev.reason));

const fmt = (x, digits = 4) => (typeof x === 'number' ? x.toPrecision(digits) : '–');
const esc = (s) => String(s).replace(/[&<>"']/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' }[c]));

// ------------------------------------------------------------------ tabs

let currentTab = 'search';
for (const b of document.querySelectorAll('.tab')) {
  b.addEventListener('click', () => {
    currentTab = b.dataset.tab;
    for (const t of document.querySelectorAll('.tab')) t.classList.toggle('active', t === b);
    for (const p of document.querySelectorAll('.panel')) p.hidden = p.id !== `tab-${currentTab}`;
    if (currentTab === 'library') loadLibrary();
    if (currentTab === 'tasks') loadTasks();
  });
}

// ------------------------------------------------------------------ vocabulary

async function refreshVocabulary() {
  try {
    const v = await api('GET', '/vocabulary');
    const el = $('#vocabulary');
    if (v.current) {
      el.textContent = `vocabulary v${v.current.version}: ${v.current.words} words, ${v.shapes} shapes` +
        (v.added_since ? ` (${v.added_since} added since)` : '');
    } else {
      el.textContent = `no vocabulary yet (${v.shapes} shapes): Shape DNA only`;
    }
  } catch (e) {
    $('#vocabulary').textContent = `vocabulary: ${e.code === 'missing_key' || e.code === 'invalid_key' ? 'needs the API key' : 'unavailable'}`;
  }
}

// ------------------------------------------------------------------ search

function card(m, extra) {
  const b = document.createElement('button');
  b.className = 'card result-card';
  b.dataset.id = m.id;
  b.innerHTML = `<img alt="" loading="lazy" src="${esc(m.thumbnail || `/shapes/${m.id}/thumbnail.png`)}">
    <div class="name">${esc(m.name)}</div><div class="meta">${extra}</div>`;
  const img = b.querySelector('img');
  img.addEventListener('error', (ev) => { ev.target.style.visibility = 'hidden'; });
  // An <img> cannot send the key: with one, the picture comes through fetch.
  if (keyInput.value.trim()) {
    img.removeAttribute('src');
    api('GET', m.thumbnail || `/shapes/${m.id}/thumbnail.png`)
      .then((r) => r.blob())
      .then((blob) => { img.src = URL.createObjectURL(blob); })
      .catch(() => { img.style.visibility = 'hidden'; });
  }
  b.addEventListener('click', () => openViewer({ id: m.id, name: m.name }));
  return b;
}

let lastQuery = null;

async function search(file) {
  if (!file) return;
  lastQuery = file;
  $('#error').hidden = true;
  const k = Math.max(1, parseInt($('#k').value, 10) || 12);
  const method = $('#method').value;
  $('#search-status').textContent = `searching with ${file.name}…`;
  $('#results').replaceChildren();
  $('#query').hidden = true;
  try {
    const r = await api('POST', `/search?k=${k}&method=${method}&filename=${encodeURIComponent(file.name)}`,
      await file.arrayBuffer(), 'application/octet-stream');
    $('#search-status').textContent = `${r.matches.length} matches by ${r.method}` +
      (r.vocabulary != null ? ` (vocabulary v${r.vocabulary})` : '') + ` in ${Math.round(r.took_ms)} ms`;
    const q = $('#query');
    q.innerHTML = `<div><strong>query</strong> ${esc(file.name)}: ${r.query.mesh.vertices} vertices,
      ${r.query.mesh.faces} faces, ${esc(r.query.repair_summary)}</div>
      <button type="button" id="view-query">view in 3D</button>`;
    q.hidden = false;
    $('#view-query').addEventListener('click', () => openViewer({ file, name: file.name }));
    $('#results').replaceChildren(...r.matches.map((m) => card(m, `#${m.rank} · distance ${fmt(m.distance)}`)));
  } catch (e) {
    $('#search-status').textContent = 'search failed';
    showError(e);
  }
}

const drop = $('#drop');
drop.addEventListener('dragover', (ev) => { ev.preventDefault(); drop.classList.add('over'); });
drop.addEventListener('dragleave', () => drop.classList.remove('over'));
drop.addEventListener('drop', (ev) => {
  ev.preventDefault();
  drop.classList.remove('over');
  search(ev.dataTransfer.files[0]);
});
$('#file').addEventListener('change', (ev) => search(ev.target.files[0]));
$('#method').addEventListener('change', () => lastQuery && search(lastQuery));

// ------------------------------------------------------------------ library

let pages = [null];
async function loadLibrary() {
  const after = pages[pages.length - 1];
  try {
    const p = await api('GET', `/shapes?limit=24${after != null ? `&after=${after}` : ''}`);
    $('#library').replaceChildren(...p.results.map((s) =>
      card(s, `#${s.id} · ${s.mesh.vertices} vertices${s.collection ? ` · ${esc(s.collection)}` : ''}`)));
    $('#page-info').textContent = `${p.total} shapes, page ${pages.length}`;
    $('#prev').disabled = pages.length === 1;
    $('#next').disabled = p.next == null;
    $('#next').onclick = () => { pages.push(p.next); loadLibrary(); };
  } catch (e) { showError(e); }
}
$('#prev').addEventListener('click', () => { if (pages.length > 1) { pages.pop(); loadLibrary(); } });

$('#upload').addEventListener('submit', async (ev) => {
  ev.preventDefault();
  const files = $('#upload-files').files;
  if (!files.length) return showError(new Error('choose one or more model files to upload'));
  const form = new FormData();
  for (const f of files) form.append('files', f, f.name);
  const c = $('#upload-collection').value.trim();
  try {
    await api('POST', `/shapes${c ? `?collection=${encodeURIComponent(c)}` : ''}`, form);
    $('#upload-files').value = '';
    document.querySelector('[data-tab="tasks"]').click();
  } catch (e) { showError(e); }
});

$('#retrain').addEventListener('click', async () => {
  try {
    await api('POST', '/vocabulary/retrain', '{}', 'application/json');
    document.querySelector('[data-tab="tasks"]').click();
  } catch (e) { showError(e); }
});

// ------------------------------------------------------------------ tasks

let taskTimer = null;
async function loadTasks() {
  clearTimeout(taskTimer);
  try {
    const t = await api('GET', '/tasks?limit=30');
    const rows = t.results.map((x) => {
      const tr = document.createElement('tr');
      const stages = x.stages.map((s) => `${s.name} ${Math.round(s.ms)} ms`).join(', ');
      tr.innerHTML = `<td>${x.id}</td><td>${x.kind}${x.name ? `: ${esc(x.name)}` : ''}</td>
        <td class="${x.status}">${x.status}</td><td>${x.shape ?? (x.vocabulary != null ? `v${x.vocabulary}` : '')}</td>
        <td>${esc(stages)}</td><td>${x.error ? esc(`${x.error.code}: ${x.error.message}`) : ''}${
          x.duplicate_of != null ? `${x.skipped ? 'skipped: ' : ''}the same mesh as shape ${x.duplicate_of}` : ''}</td>`;
      return tr;
    });
    $('#tasks tbody').replaceChildren(...rows);
    const busy = t.results.some((x) => x.status === 'enqueued' || x.status === 'processing');
    if (busy || currentTab === 'tasks') taskTimer = setTimeout(loadTasks, busy ? 1000 : 4000);
    if (!busy) refreshVocabulary();
  } catch (e) { showError(e); }
}

// ------------------------------------------------------------------ 3D view

const viewer = $('#viewer');
const holder = $('#viewer-canvas');
let renderer = null, scene, camera, controls, current = null, currentTarget = null;

function setupRenderer() {
  if (renderer) return;
  // preserveDrawingBuffer lets the page (and the browser test) read pixels.
  renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
  holder.appendChild(renderer.domElement);
  scene = new THREE.Scene();
  scene.background = new THREE.Color(0xeef0f3);
  camera = new THREE.PerspectiveCamera(35, 1, 0.01, 100);
  camera.position.set(0, 0, 3.2);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x445566, 1.6));
  const sun = new THREE.DirectionalLight(0xffffff, 1.4);
  sun.position.set(-2, 3, 4);
  camera.add(sun);
  scene.add(camera);
  controls = new OrbitControls(camera, renderer.domElement);
  controls.enableDamping = true;
  const loop = () => {
    if (viewer.open) {
      const w = holder.clientWidth, h = holder.clientHeight;
      if (renderer.domElement.width !== Math.floor(w * renderer.getPixelRatio())) {
        renderer.setSize(w, h, false);
        camera.aspect = w / Math.max(h, 1);
        camera.updateProjectionMatrix();
      }
      controls.update();
      renderer.render(scene, camera);
    }
    requestAnimationFrame(loop);
  };
  loop();
}

/** A blue → white → red colour for s in [0, 1]. */
function heat(s) {
  const a = new THREE.Color(0x2c7bb6), b = new THREE.Color(0xffffbf), c = new THREE.Color(0xd7191c);
  return s < 0.5 ? a.lerp(b, s * 2) : b.clone().lerp(c, (s - 0.5) * 2);
}

function buildMesh(m) {
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.Float32BufferAttribute(m.vertices, 3));
  g.setIndex(m.faces);
  g.computeVertexNormals();
  g.computeBoundingSphere();
  const { center, radius } = g.boundingSphere;
  g.translate(-center.x, -center.y, -center.z);
  g.scale(1 / radius, 1 / radius, 1 / radius);
  let material;
  if (m.hks) {
    // log k_t(x, x), stretched between its 2nd and 98th percentiles.
    const logs = m.hks.map((v) => Math.log(Math.max(v, 1e-300)));
    const sorted = [...logs].sort((x, y) => x - y);
    const lo = sorted[Math.floor(sorted.length * 0.02)], hi = sorted[Math.floor(sorted.length * 0.98)];
    const colors = new Float32Array(logs.length * 3);
    logs.forEach((v, i) => heat(Math.min(1, Math.max(0, (v - lo) / Math.max(hi - lo, 1e-12)))).toArray(colors, i * 3));
    g.setAttribute('color', new THREE.BufferAttribute(colors, 3));
    material = new THREE.MeshLambertMaterial({ vertexColors: true, side: THREE.DoubleSide });
  } else {
    material = new THREE.MeshStandardMaterial({ color: 0xb8c4d6, roughness: 0.7, metalness: 0.05, side: THREE.DoubleSide });
  }
  return new THREE.Mesh(g, material);
}

async function loadModel() {
  const target = currentTarget;
  const withHks = $('#hks').checked;
  const t = $('#hks-time').value;
  holder.dataset.state = 'loading';
  $('#viewer-status').textContent = withHks ? 'computing the heat kernel signature…' : 'loading…';
  const q = withHks && t ? `hks_t=${t}` : (withHks ? 'hks_t=default' : '');
  try {
    const m = target.id != null
      ? await api('GET', `/shapes/${target.id}/mesh${q ? `?${q}` : ''}`)
      : await api('POST', `/mesh?filename=${encodeURIComponent(target.file.name)}${q ? `&${q}` : ''}`,
        await target.file.arrayBuffer(), 'application/octet-stream');
    if (target !== currentTarget) return;
    const select = $('#hks-time');
    if (!select.options.length) {
      for (const time of m.times) select.add(new Option(`t = ${Math.round(time)}`, String(time)));
    }
    if (current) { scene.remove(current); current.geometry.dispose(); current.material.dispose(); }
    current = buildMesh(m);
    scene.add(current);
    $('#viewer-status').textContent = `${m.vertices.length / 3} vertices, ${m.faces.length / 3} faces` +
      (m.hks ? ` · HKS at t = ${Math.round(m.t)}` : '');
    holder.dataset.state = m.hks ? 'hks-ready' : 'ready';
  } catch (e) {
    holder.dataset.state = 'error';
    $('#viewer-status').textContent = 'failed';
    showError(e);
  }
}

function openViewer(target) {
  setupRenderer();
  currentTarget = target;
  $('#viewer-title').textContent = target.name;
  viewer.showModal();
  controls.reset();
  loadModel();
}
$('#viewer-close').addEventListener('click', () => viewer.close());
$('#hks').addEventListener('change', loadModel);
$('#hks-time').addEventListener('change', () => { if ($('#hks').checked) loadModel(); });

refreshVocabulary();
