/*
 * scrapsort labeling UI — browser front end (plain ES2020, no dependencies).
 *
 * Structure:
 *   constants & state ......... `state` (data + editor), `view` (image -> canvas transform),
 *                               `pointer` (mouse, hover, drag)
 *   API ....................... `api()` and one function per endpoint action
 *   editing ................... history (undo/redo snapshots), instance edits
 *   geometry & hit-testing .... point-in-polygon, nearest vertex / edge
 *   drawing ................... `requestRedraw()` -> one `render()` per animation frame
 *   input ..................... mouse, wheel, keyboard handlers
 *   DOM rendering ............. navigator, classes, jobs, status, buttons
 *   window.labeler ............ read-only hooks for automated tests
 *
 * Coordinates: polygons are stored in image pixels. Canvas CSS pixels are
 *   sx = x * view.scale + view.ox,  sy = y * view.scale + view.oy
 * and the backing store is scaled by devicePixelRatio for a crisp picture.
 */
'use strict';

(function () {
  // ===========================================================================
  // Constants
  // ===========================================================================

  const CLASS_COLORS = ['#ff8c1a', '#2f9bff', '#3cc45a', '#e64b8c', '#b07cff',
    '#f2d13a', '#1fd1c8', '#ff5a4a', '#9cc43c', '#c08a5a'];
  const UNKNOWN_CLASS_COLOR = '#9a9a9a';
  const HANDLE_PX = 6;          // side of a vertex handle, CSS px
  const HIT_PX = 7;             // vertex / edge hit tolerance, CSS px
  const CLOSE_PX = 8;           // closing a draft near its first vertex, CSS px
  const DRAG_THRESHOLD_PX = 2;  // movement before a press becomes a drag
  const DUPLICATE_PX = 2;       // a draft click this close to the last vertex is ignored
  const MAX_HISTORY = 200;
  const JOB_POLL_MS = 2000;
  const MAX_ZOOM = 40;
  const LABEL_FONT = '11px system-ui, sans-serif';
  const NO_DASH = [];
  const SCREEN_DASH = [5, 4];

  // ===========================================================================
  // State
  // ===========================================================================

  const state = {
    // From /api/state.
    classes: [],
    classStyles: new Map(),   // class name -> precomputed colours
    images: [],
    activeModel: null,
    jobKinds: [],
    jobs: [],
    lastAutolabelModel: null,

    // Current image.
    imageName: null,
    img: null,                // HTMLImageElement or null when it failed to load
    width: 0,
    height: 0,
    revision: 0,
    updatedAt: null,
    instances: [],            // [{id, class, polygon: [[x, y], ...], verified, source, score}]
    selected: -1,             // index into instances, -1 = none
    nextId: 1,
    savedJson: '[]',          // serialized instances as last loaded / saved
    dirty: false,
    dirtyForced: false,       // auto-label marks the image dirty even if nothing changed
    lastSaveOk: null,
    conflict: false,          // last save got 409
    loaded: false,            // image + labels of imageName are in
    ready: false,             // ... and drawn
    loadToken: 0,             // guards against out-of-order loads
    showOverlay: true,

    // Editor.
    currentClass: null,       // class for new polygons
    mode: 'select',           // 'select' | 'draw'
    draft: [],                // vertices of the polygon being drawn
    history: [],              // undo stack of snapshots {instances, selected}
    future: [],               // redo stack
    busy: { save: false, autolabel: false, train: false, upload: false },
  };

  /** The view transform: canvas CSS px = image px * scale + offset. */
  const view = { scale: 1, ox: 0, oy: 0, dpr: 1, cssW: 0, cssH: 0, needsFit: true };

  const pointer = {
    sx: 0, sy: 0,             // canvas CSS px
    ix: 0, iy: 0,             // image px
    inside: false,            // over the canvas
    spaceDown: false,
    drag: null,               // {kind: 'pan'|'vertex'|'move', ...}
    hoverVertex: -1,          // vertex of the selected instance under the mouse
    hoverEdge: -1,            // edge (i -> i+1) of the selected instance under the mouse
    edgeX: 0, edgeY: 0,       // projection of the mouse onto that edge, image px
    overSelected: false,      // mouse inside the selected polygon
    cursor: '',
  };

  let frameRequested = false;
  let jobsTimer = null;
  let jobsInFlight = false;
  let jobsAgain = false;
  const jobStatusSeen = new Map();   // job id -> last status seen (to spot finished jobs)

  const $ = (id) => document.getElementById(id);
  const dom = {};

  // ===========================================================================
  // Small helpers
  // ===========================================================================

  const clamp = (v, lo, hi) => (v < lo ? lo : v > hi ? hi : v);
  const enc = encodeURIComponent;
  const round2 = (v) => Math.round(v * 100) / 100;
  const pct = (v) => (typeof v === 'number' && isFinite(v) ? `${(v * 100).toFixed(1)}%` : '–');

  function hexToRgb(hex) {
    const h = hex.replace('#', '');
    return [parseInt(h.slice(0, 2), 16), parseInt(h.slice(2, 4), 16), parseInt(h.slice(4, 6), 16)];
  }

  function makeStyle(hex) {
    const [r, g, b] = hexToRgb(hex);
    return {
      color: hex,
      stroke: `rgb(${r},${g},${b})`,
      fill: `rgba(${r},${g},${b},0.35)`,
      fillUnverified: `rgba(${r},${g},${b},0.2)`,
      fillSelected: `rgba(${r},${g},${b},0.45)`,
      labelBg: `rgba(${Math.round(r * 0.45)},${Math.round(g * 0.45)},${Math.round(b * 0.45)},0.85)`,
    };
  }
  const UNKNOWN_STYLE = makeStyle(UNKNOWN_CLASS_COLOR);

  function classStyle(cls) {
    return state.classStyles.get(cls) || UNKNOWN_STYLE;
  }

  function fmtTime(iso) {
    if (!iso) return '';
    const d = new Date(iso);
    return isNaN(d.getTime()) ? String(iso) : d.toLocaleString();
  }

  function cloneInstance(inst) {
    const poly = inst.polygon;
    const copy = new Array(poly.length);
    for (let i = 0; i < poly.length; i++) copy[i] = [poly[i][0], poly[i][1]];
    return { id: inst.id, class: inst.class, polygon: copy, verified: inst.verified,
      source: inst.source, score: inst.score };
  }

  function cloneInstances(list) {
    return list.map(cloneInstance);
  }

  /** The API shape of an instance (coordinates rounded to 0.01 px like the server). */
  function toApi(inst) {
    return {
      id: inst.id,
      class: inst.class,
      polygon: inst.polygon.map((p) => [round2(p[0]), round2(p[1])]),
      verified: !!inst.verified,
      source: inst.source || 'manual',
      score: inst.score == null ? null : inst.score,
    };
  }

  function serialize(list) {
    return JSON.stringify(list.map(toApi));
  }

  /** An instance from the server in the editor's shape, clamped into the image; null if unusable. */
  function normalizeInstance(raw) {
    if (!raw || typeof raw !== 'object') return null;
    let poly = Array.isArray(raw.polygon) ? raw.polygon : [];
    if (poly.length && typeof poly[0] === 'number') {       // tolerate a flat [x0, y0, x1, ...]
      const pairs = [];
      for (let i = 0; i + 1 < poly.length; i += 2) pairs.push([poly[i], poly[i + 1]]);
      poly = pairs;
    }
    const polygon = [];
    for (const p of poly) {
      const x = Number(p && p[0]);
      const y = Number(p && p[1]);
      if (!isFinite(x) || !isFinite(y)) continue;
      polygon.push([clampX(x), clampY(y)]);
    }
    if (polygon.length < 3) return null;
    const id = Number.isInteger(raw.id) ? raw.id : null;
    const score = typeof raw.score === 'number' && isFinite(raw.score) ? raw.score : null;
    return { id, class: String(raw.class), polygon, verified: !!raw.verified,
      source: typeof raw.source === 'string' && raw.source ? raw.source : 'manual', score };
  }

  /** Normalized instances with unique integer ids; sets state.nextId past them. */
  function normalizeList(rawList) {
    const out = [];
    const used = new Set();
    let dropped = 0;
    for (const raw of Array.isArray(rawList) ? rawList : []) {
      const inst = normalizeInstance(raw);
      if (!inst) { dropped++; continue; }
      if (inst.id != null && !used.has(inst.id)) used.add(inst.id);
      else inst.id = null;
      out.push(inst);
    }
    let next = 1;
    for (const id of used) next = Math.max(next, id + 1);
    for (const inst of out) if (inst.id == null) inst.id = next++;
    state.nextId = next;
    return { list: out, dropped };
  }

  function clampX(x) { return state.width > 0 ? clamp(x, 0, state.width) : x; }
  function clampY(y) { return state.height > 0 ? clamp(y, 0, state.height) : y; }

  function selectedInstance() {
    return state.selected >= 0 && state.selected < state.instances.length
      ? state.instances[state.selected] : null;
  }

  function currentIndex() {
    return state.images.findIndex((im) => im.name === state.imageName);
  }

  // ===========================================================================
  // API
  // ===========================================================================

  class ApiError extends Error {
    constructor(status, message, data) {
      super(message);
      this.status = status;
      this.data = data;
    }
  }

  /**
   * One request. `body` is JSON-encoded unless it is a Blob/File (sent raw).
   * Resolves to the parsed JSON; rejects with ApiError carrying the server's "error" text.
   */
  async function api(method, path, body) {
    const init = { method, headers: {}, cache: 'no-store' };
    if (body instanceof Blob) {
      init.body = body;
      init.headers['Content-Type'] = body.type || 'application/octet-stream';
    } else if (body !== undefined) {
      init.body = JSON.stringify(body);
      init.headers['Content-Type'] = 'application/json';
    }
    let resp;
    try {
      resp = await fetch(path, init);
    } catch (err) {
      throw new ApiError(0, `cannot reach the server (${err.message})`, null);
    }
    const text = await resp.text();
    let data = null;
    try { data = text ? JSON.parse(text) : null; } catch (_) { data = null; }
    if (!resp.ok) {
      const msg = (data && typeof data.error === 'string' && data.error) ||
        (text && text.length < 300 ? text.trim() : '') ||
        `HTTP ${resp.status} ${resp.statusText}`.trim();
      throw new ApiError(resp.status, msg, data);
    }
    return data;
  }

  const labelsUrl = (name) => `/api/labels/${enc(name)}`;
  const imageUrl = (name) => `/api/images/${enc(name)}`;

  /** GET /api/state and apply it (classes, images, active model, job kinds). */
  async function refreshState() {
    try {
      applyState(await api('GET', '/api/state'));
      return true;
    } catch (err) {
      setStatus(`Could not load the image list: ${err.message}`, 'error');
      return false;
    }
  }

  function applyState(data) {
    data = data || {};
    const classes = Array.isArray(data.classes) ? data.classes.map(String) : [];
    const classesChanged = classes.join('\u0000') !== state.classes.join('\u0000');
    state.classes = classes;
    if (classesChanged) {
      state.classStyles = new Map(classes.map((c, i) =>
        [c, makeStyle(CLASS_COLORS[i % CLASS_COLORS.length])]));
      if (!classes.includes(state.currentClass)) state.currentClass = classes[0] || null;
      renderClasses();
      requestRedraw();
    }
    state.images = Array.isArray(data.images) ? data.images : [];
    state.activeModel = data.active_model || null;
    const kinds = Array.isArray(data.job_kinds) ? data.job_kinds.map(String) : [];
    if (kinds.join('\u0000') !== state.jobKinds.join('\u0000')) {
      state.jobKinds = kinds;
      renderJobKinds();
    }
    renderImageList();
    renderModelInfo();
    updateUI();
  }

  /** Load image `name` and its labels into the editor (no unsaved-changes guard here). */
  async function loadImage(name) {
    const token = ++state.loadToken;
    Object.assign(state, {
      imageName: name, img: null, width: 0, height: 0, revision: 0, updatedAt: null,
      instances: [], selected: -1, history: [], future: [], savedJson: '[]',
      dirty: false, dirtyForced: false, conflict: false, lastSaveOk: null,
      loaded: false, ready: false, mode: 'select',
    });
    state.draft.length = 0;
    pointer.drag = null;
    clearHover();
    try {
      history.replaceState(null, '', `#${enc(name)}`);
    } catch (_) { /* file:// or sandboxed: ignore */ }
    renderImageList();
    updateUI();
    requestRedraw();

    const imgPromise = loadImageElement(imageUrl(name));
    let labels;
    try {
      labels = await api('GET', labelsUrl(name));
    } catch (err) {
      if (token === state.loadToken) {
        setStatus(`Could not load labels of ${name}: ${err.message}`, 'error');
        requestRedraw();
      }
      return false;
    }
    const img = await imgPromise;
    if (token !== state.loadToken) return false;   // another image was opened meanwhile

    state.img = img;
    state.width = Number(labels && labels.width) || (img ? img.naturalWidth : 0);
    state.height = Number(labels && labels.height) || (img ? img.naturalHeight : 0);
    const dropped = applyLabels(labels);
    state.loaded = true;
    view.needsFit = true;
    fitView();
    if (!img) setStatus(`Could not load the image ${name} (labels are shown on a blank page).`, 'error');
    else if (dropped) setStatus(`${name}: ignored ${dropped} malformed instance(s) from the server.`, 'error');
    updateUI();
    requestRedraw();
    return true;
  }

  function loadImageElement(url) {
    return new Promise((resolve) => {
      const img = new Image();
      img.decoding = 'async';
      img.onload = () => resolve(img);
      img.onerror = () => resolve(null);
      img.src = url;
    });
  }

  /** Put a labels response into the editor; returns how many instances were unusable. */
  function applyLabels(labels) {
    state.revision = Number(labels && labels.revision) || 0;
    state.updatedAt = (labels && labels.updated_at) || null;
    const { list, dropped } = normalizeList(labels && labels.instances);
    state.instances = list;
    state.selected = -1;
    state.savedJson = serialize(list);
    state.dirtyForced = false;
    state.conflict = false;
    updateDirty();
    return dropped;
  }

  /**
   * Reload the current image's labels from the server (e.g. after a conflict). The editor
   * content it replaces goes on the undo stack, so Ctrl+Z brings the local edits back.
   */
  async function reloadLabels() {
    const name = state.imageName;
    if (!name) return;
    if (!state.loaded) { await loadImage(name); return; }
    const token = state.loadToken;
    setStatus(`Reloading ${name}…`, 'busy');
    let labels;
    try {
      labels = await api('GET', labelsUrl(name));
    } catch (err) {
      if (token === state.loadToken) setStatus(`Reload failed: ${err.message}`, 'error');
      return;
    }
    if (token !== state.loadToken) return;
    const hadEdits = state.dirty;
    const before = snapshot();
    state.mode = 'select';
    state.draft.length = 0;
    pointer.drag = null;
    clearHover();
    if (labels && labels.width) state.width = Number(labels.width);
    if (labels && labels.height) state.height = Number(labels.height);
    applyLabels(labels);
    if (hadEdits) pushHistory(before);
    state.lastSaveOk = null;
    state.ready = false;   // true again once drawn
    setStatus(`Reloaded ${name} from the server (revision ${state.revision}).` +
      (hadEdits ? ' Your local edits were replaced; Ctrl+Z brings them back.' : ''), 'ok');
    updateUI();
    requestRedraw();
  }

  /** PUT the labels with the revision last loaded / saved. */
  async function save() {
    if (!state.loaded || state.busy.save) return;
    const name = state.imageName;
    const token = state.loadToken;
    const payload = state.instances.map(toApi);
    const json = JSON.stringify(payload);
    const baseRevision = state.revision;
    state.busy.save = true;
    updateUI();
    setStatus(`Saving ${name}…`, 'busy');
    try {
      const res = await api('PUT', labelsUrl(name), { revision: baseRevision, instances: payload });
      if (token !== state.loadToken) return;
      state.revision = Number(res && res.revision);
      if (!isFinite(state.revision)) state.revision = baseRevision + 1;
      state.updatedAt = (res && res.updated_at) || null;
      state.savedJson = json;
      state.dirtyForced = false;
      state.conflict = false;
      state.lastSaveOk = true;
      updateDirty();
      setStatus(`Saved ${name} (revision ${state.revision}).` +
        (state.dirty ? ' (Edits made while saving are not saved yet.)' : ''), 'ok');
      refreshState();
    } catch (err) {
      if (token !== state.loadToken) return;
      state.lastSaveOk = false;
      if (err.status === 409) {
        state.conflict = true;
        const current = err.data && err.data.revision != null ? err.data.revision : '?';
        setStatus(`Not saved: ${name} was changed in another tab or window since you loaded it ` +
          `(server revision ${current}, yours ${baseRevision}). Nothing was overwritten. ` +
          'Click "Reload" to load the latest labels (Ctrl+Z afterwards brings your edits back).', 'error');
      } else {
        setStatus(`Save failed: ${err.message}`, 'error');
      }
    } finally {
      state.busy.save = false;
      updateUI();
    }
  }

  /** POST /api/autolabel: replace the unverified instances by the model's, keep verified ones. */
  async function autolabel() {
    if (!state.loaded || state.busy.autolabel) return;
    const name = state.imageName;
    const token = state.loadToken;
    state.busy.autolabel = true;
    updateUI();
    setStatus(`Auto-labeling ${name}…`, 'busy');
    try {
      const res = await api('POST', `/api/autolabel/${enc(name)}`, {});
      if (token !== state.loadToken) return;
      const incoming = [];
      for (const raw of (res && Array.isArray(res.instances) ? res.instances : [])) {
        const inst = normalizeInstance(raw);
        if (!inst) continue;
        inst.id = state.nextId++;
        inst.verified = false;
        if (inst.source === 'manual') inst.source = 'auto';
        incoming.push(inst);
      }
      pushHistory();
      const sel = selectedInstance();
      const kept = state.instances.filter((i) => i.verified);
      const replaced = state.instances.length - kept.length;
      state.instances = kept.concat(incoming);
      state.selected = sel && sel.verified ? state.instances.indexOf(sel) : -1;
      state.dirtyForced = true;
      state.lastAutolabelModel = (res && res.model) || null;
      afterEdit();
      renderModelInfo();
      setStatus(`Auto-labeled ${name} with ${state.lastAutolabelModel || 'the model'}: ` +
        `${incoming.length} unverified proposal(s)` +
        (replaced ? `, replacing ${replaced} unverified instance(s)` : '') +
        '. Review, accept (V / Shift+A) and save.', 'ok');
    } catch (err) {
      if (token === state.loadToken) setStatus(`Auto-label failed: ${err.message}`, 'error');
    } finally {
      state.busy.autolabel = false;
      updateUI();
    }
  }

  /** POST /api/upload?name=... for each chosen file, then refresh the list. */
  async function uploadFiles(files) {
    if (!files || !files.length || state.busy.upload) return;
    state.busy.upload = true;
    const ok = [];
    const failed = [];
    setStatus(`Uploading ${files.length} file(s)…`, 'busy');
    for (const file of files) {
      try {
        const res = await api('POST', `/api/upload?name=${enc(file.name)}`, file);
        ok.push((res && res.name) || file.name);
      } catch (err) {
        failed.push(`${file.name}: ${err.status === 413 && /^HTTP/.test(err.message)
          ? 'file too large' : err.message}`);
      }
    }
    state.busy.upload = false;
    dom.upload.value = '';
    await refreshState();
    if (failed.length) {
      setStatus(`Upload failed — ${failed.join('; ')}` +
        (ok.length ? ` (uploaded: ${ok.join(', ')})` : ''), 'error');
    } else {
      setStatus(`Uploaded ${ok.join(', ')}.`, 'ok');
    }
    if (!state.imageName && ok.length) openImage(ok[0]);
  }

  /** POST /api/jobs with the chosen kind. */
  async function train() {
    const kind = dom.jobKind.value;
    if (!kind) { setStatus('No model kind to train.', 'error'); return; }
    if (state.busy.train) return;
    state.busy.train = true;
    updateUI();
    try {
      const job = await api('POST', '/api/jobs', { kind });
      if (job && job.id != null && !state.jobs.some((j) => String(j.id) === String(job.id))) {
        state.jobs = [job].concat(state.jobs);
        renderJobs();
      }
      setStatus(`Training job ${job && job.id} (${kind}) ${(job && job.status) || 'queued'}.` +
        (state.dirty ? ' Note: unsaved changes of this image are not included — save first.' : ''), 'ok');
    } catch (err) {
      setStatus(`Cannot train: ${err.message}`, 'error');
    } finally {
      state.busy.train = false;
      updateUI();
      refreshJobs();
    }
  }

  /** POST /api/jobs/<id>/promote: use a done job's model for auto-labeling. */
  async function promote(id) {
    try {
      const res = await api('POST', `/api/jobs/${enc(id)}/promote`, {});
      if (res && res.active_model) state.activeModel = res.active_model;
      const job = state.jobs.find((j) => String(j.id) === String(id));
      setStatus(`Auto-label now uses ${job ? job.kind : 'the model'} (job ${id}).`, 'ok');
    } catch (err) {
      setStatus(`Cannot use job ${id}: ${err.message}`, 'error');
    }
    renderModelInfo();
    await refreshJobs();
    refreshState();
  }

  /** GET /api/jobs; polls every 2 s while a job is queued or running. */
  async function refreshJobs() {
    if (jobsInFlight) { jobsAgain = true; return; }
    jobsInFlight = true;
    clearTimeout(jobsTimer);
    jobsTimer = null;
    let finished = false;
    try {
      const data = await api('GET', '/api/jobs');
      state.jobs = data && Array.isArray(data.jobs) ? data.jobs : [];
      for (const job of state.jobs) {
        const id = String(job.id);
        const before = jobStatusSeen.get(id);
        if ((before === 'queued' || before === 'running') &&
            (job.status === 'done' || job.status === 'failed')) finished = true;
        jobStatusSeen.set(id, job.status);
      }
      dom.jobsNote.textContent = '';
      renderJobs();
    } catch (err) {
      dom.jobsNote.textContent = `jobs: ${err.message}`;
    } finally {
      jobsInFlight = false;
    }
    if (finished) refreshState();   // the server may have changed the active model
    if (jobsAgain) { jobsAgain = false; refreshJobs(); return; }
    const busy = state.jobs.some((j) => j.status === 'queued' || j.status === 'running');
    if (busy) jobsTimer = setTimeout(refreshJobs, JOB_POLL_MS);
  }

  // ===========================================================================
  // Navigation between images
  // ===========================================================================

  /** Ask before throwing away unsaved edits; true when it is fine to go on. */
  function confirmDiscard() {
    if (!state.dirty) return true;
    return window.confirm(`${state.imageName} has unsaved changes. Discard them?`);
  }

  async function openImage(name) {
    if (!name) return false;
    if (name === state.imageName && state.loaded) return true;
    if (!confirmDiscard()) return false;
    return loadImage(name);
  }

  function openRelative(delta) {
    const i = currentIndex();
    const next = state.images[i < 0 ? 0 : i + delta];
    if (next) openImage(next.name);
  }

  // ===========================================================================
  // Editing: history and instance edits
  // ===========================================================================

  function snapshot() {
    return { instances: cloneInstances(state.instances), selected: state.selected };
  }

  /** Record the state before an edit (the snapshot defaults to "now"); clears redo. */
  function pushHistory(snap) {
    state.history.push(snap || snapshot());
    if (state.history.length > MAX_HISTORY) state.history.shift();
    state.future.length = 0;
  }

  function updateDirty() {
    state.dirty = state.dirtyForced || serialize(state.instances) !== state.savedJson;
  }

  /** After any committed edit: dirty flag, picture, controls. */
  function afterEdit() {
    if (state.selected >= state.instances.length) state.selected = -1;
    updateDirty();
    clearHover();
    updateHover();
    requestRedraw();
    updateUI();
  }

  /** Run `fn` as one undoable edit. */
  function edit(fn) {
    pushHistory();
    fn();
    afterEdit();
  }

  function restore(snap) {
    state.instances = snap.instances;   // popped snapshots are owned by nobody else
    state.selected = snap.selected < snap.instances.length ? snap.selected : -1;
    afterEdit();
  }

  function undo() {
    endDrag();
    if (state.mode === 'draw' && state.draft.length) {
      state.draft.pop();
      requestRedraw();
      updateUI();
      return;
    }
    if (!state.history.length) { setStatus('Nothing to undo.'); return; }
    state.future.push(snapshot());
    restore(state.history.pop());
  }

  function redo() {
    endDrag();
    if (!state.future.length) { setStatus('Nothing to redo.'); return; }
    state.history.push(snapshot());
    restore(state.future.pop());
  }

  function select(index) {
    if (index === state.selected) return;
    state.selected = index;
    clearHover();
    updateHover();
    requestRedraw();
    updateUI();
  }

  /** Choosing a class: it becomes the drawing class and relabels the selected instance. */
  function chooseClass(cls) {
    if (!state.classes.includes(cls)) return;
    state.currentClass = cls;
    const sel = selectedInstance();
    if (sel && sel.class !== cls) edit(() => { sel.class = cls; });
    else { updateUI(); requestRedraw(); }
  }

  function chooseClassIndex(i) {
    if (i >= 0 && i < state.classes.length) chooseClass(state.classes[i]);
  }

  function acceptSelected() {
    if (!state.loaded) return;
    const sel = selectedInstance();
    if (!sel) { setStatus('Select an instance first (click on it), or use Accept all.'); return; }
    if (sel.verified) { setStatus(`Instance #${sel.id} is already verified.`); return; }
    edit(() => { sel.verified = true; });
    setStatus(`Accepted instance #${sel.id} (${sel.class}).`, 'ok');
  }

  function acceptAll() {
    if (!state.loaded) return;
    const todo = state.instances.filter((i) => !i.verified);
    if (!todo.length) { setStatus('All instances are verified already.'); return; }
    edit(() => { for (const inst of todo) inst.verified = true; });
    setStatus(`Accepted ${todo.length} instance(s).`, 'ok');
  }

  function deleteSelected() {
    const sel = selectedInstance();
    if (!sel) return;
    const index = state.selected;
    edit(() => {
      state.instances.splice(index, 1);
      state.selected = -1;
    });
    setStatus(`Deleted instance #${sel.id} (${sel.class}).`);
  }

  function deleteVertex(vi) {
    const sel = selectedInstance();
    if (!sel || vi < 0) return;
    if (sel.polygon.length <= 3) {
      setStatus('A polygon needs at least 3 vertices (Delete removes the whole instance).');
      return;
    }
    edit(() => { sel.polygon.splice(vi, 1); });
  }

  function insertVertex(edgeIndex, x, y) {
    const sel = selectedInstance();
    if (!sel) return;
    edit(() => { sel.polygon.splice(edgeIndex + 1, 0, [clampX(x), clampY(y)]); });
  }

  // ---- draw mode --------------------------------------------------------------

  function startDraw() {
    if (!state.loaded) return;
    if (!state.currentClass) { setStatus('There is no class to draw.', 'error'); return; }
    if (state.mode !== 'draw') {
      state.mode = 'draw';
      state.draft.length = 0;
    }
    state.selected = -1;
    clearHover();
    setStatus(`Drawing a ${state.currentClass} polygon: click to add vertices; Enter or a click ` +
      'on the first vertex closes it; Esc cancels.');
    updateCursor();
    requestRedraw();
    updateUI();
  }

  function cancelDraw() {
    state.mode = 'select';
    state.draft.length = 0;
    updateCursor();
    requestRedraw();
    updateUI();
  }

  function addDraftPoint() {
    const d = state.draft;
    if (d.length >= 3 && screenDistance(d[0][0], d[0][1], pointer.sx, pointer.sy) <= CLOSE_PX) {
      finishDraft();
      return;
    }
    const x = clampX(pointer.ix);
    const y = clampY(pointer.iy);
    const last = d[d.length - 1];
    if (last && screenDistance(last[0], last[1], pointer.sx, pointer.sy) < DUPLICATE_PX) return;
    d.push([x, y]);
    requestRedraw();
    updateUI();
  }

  function finishDraft() {
    if (state.mode !== 'draw') return;
    if (state.draft.length < 3) {
      setStatus('A polygon needs at least 3 vertices.');
      return;
    }
    const cls = state.currentClass || state.classes[0];
    const polygon = state.draft.map((p) => [p[0], p[1]]);
    state.mode = 'select';
    state.draft.length = 0;
    edit(() => {
      state.instances.push({ id: state.nextId++, class: cls, polygon, verified: true,
        source: 'manual', score: null });
      state.selected = -1;
    });
    updateCursor();
    setStatus(`Added a ${cls} polygon with ${polygon.length} vertices.`);
  }

  // ===========================================================================
  // Geometry and hit-testing
  // ===========================================================================

  /** Distance in CSS px between image point (x, y) and canvas point (sx, sy). */
  function screenDistance(x, y, sx, sy) {
    return Math.hypot(x * view.scale + view.ox - sx, y * view.scale + view.oy - sy);
  }

  function pointInPolygon(poly, x, y) {
    let inside = false;
    for (let i = 0, j = poly.length - 1; i < poly.length; j = i++) {
      const xi = poly[i][0], yi = poly[i][1], xj = poly[j][0], yj = poly[j][1];
      if ((yi > y) !== (yj > y) && x < ((xj - xi) * (y - yi)) / (yj - yi) + xi) inside = !inside;
    }
    return inside;
  }

  function polygonArea(poly) {
    let a = 0;
    for (let i = 0, j = poly.length - 1; i < poly.length; j = i++) {
      a += (poly[j][0] + poly[i][0]) * (poly[j][1] - poly[i][1]);
    }
    return Math.abs(a / 2);
  }

  /** Nearest vertex within `tolPx` CSS px of the mouse, or -1. */
  function hitVertex(poly, tolPx) {
    const tol = tolPx / view.scale;
    let best = -1;
    let bestD = tol * tol;
    for (let i = 0; i < poly.length; i++) {
      const dx = poly[i][0] - pointer.ix;
      const dy = poly[i][1] - pointer.iy;
      const d = dx * dx + dy * dy;
      if (d <= bestD) { bestD = d; best = i; }
    }
    return best;
  }

  /** Nearest edge (i -> i+1) within `tolPx`, or -1; its foot point goes to pointer.edgeX/Y. */
  function hitEdge(poly, tolPx) {
    const tol = tolPx / view.scale;
    let best = -1;
    let bestD = tol * tol;
    const px = pointer.ix, py = pointer.iy;
    for (let i = 0; i < poly.length; i++) {
      const a = poly[i];
      const b = poly[(i + 1) % poly.length];
      const vx = b[0] - a[0], vy = b[1] - a[1];
      const len2 = vx * vx + vy * vy;
      let t = len2 > 0 ? ((px - a[0]) * vx + (py - a[1]) * vy) / len2 : 0;
      t = clamp(t, 0, 1);
      const fx = a[0] + t * vx, fy = a[1] + t * vy;
      const d = (fx - px) * (fx - px) + (fy - py) * (fy - py);
      if (d <= bestD) { bestD = d; best = i; pointer.edgeX = fx; pointer.edgeY = fy; }
    }
    return best;
  }

  /** The instance under the mouse: the smallest containing polygon, later (topmost) on ties. */
  function hitInstance() {
    let best = -1;
    let bestArea = Infinity;
    const list = state.instances;
    for (let i = 0; i < list.length; i++) {
      const poly = list[i].polygon;
      if (!pointInPolygon(poly, pointer.ix, pointer.iy)) continue;
      const area = polygonArea(poly);
      if (area <= bestArea) { bestArea = area; best = i; }
    }
    return best;
  }

  function clearHover() {
    pointer.hoverVertex = -1;
    pointer.hoverEdge = -1;
    pointer.overSelected = false;
  }

  /** Hover state from the mouse — only against the selected instance (cheap on mouse move). */
  function updateHover() {
    let v = -1, e = -1, inside = false;
    const sel = selectedInstance();
    if (sel && state.mode === 'select' && pointer.inside && !pointer.drag) {
      v = hitVertex(sel.polygon, HIT_PX);
      if (v < 0) e = hitEdge(sel.polygon, HIT_PX);
      if (v < 0 && e < 0) inside = pointInPolygon(sel.polygon, pointer.ix, pointer.iy);
    }
    const changed = v !== pointer.hoverVertex || e !== pointer.hoverEdge;
    pointer.hoverVertex = v;
    pointer.hoverEdge = e;
    pointer.overSelected = inside;
    if (changed || e >= 0) requestRedraw();   // the insertion marker follows the mouse
    updateCursor();
  }

  function updateCursor() {
    let c = 'default';
    const d = pointer.drag;
    if (d && d.kind === 'pan') c = 'grabbing';
    else if (pointer.spaceDown) c = 'grab';
    else if (d && d.active) c = d.kind === 'vertex' ? 'grabbing' : 'move';
    else if (state.mode === 'draw') c = 'crosshair';
    else if (pointer.hoverVertex >= 0) c = 'pointer';
    else if (pointer.hoverEdge >= 0) c = 'copy';
    else if (pointer.overSelected) c = 'move';
    if (c !== pointer.cursor) {
      pointer.cursor = c;
      dom.canvas.style.cursor = c;
    }
  }

  // ===========================================================================
  // View transform
  // ===========================================================================

  /** Canvas size follows #stage; the backing store is scaled by devicePixelRatio. */
  function resizeCanvas() {
    const r = dom.stage.getBoundingClientRect();
    const w = Math.max(1, Math.floor(r.width));
    const h = Math.max(1, Math.floor(r.height));
    const dpr = window.devicePixelRatio || 1;
    if (w === view.cssW && h === view.cssH && dpr === view.dpr) return;
    if (view.cssW > 0 && state.loaded && !view.needsFit) {
      // Keep the picture centred where it was.
      view.ox += (w - view.cssW) / 2;
      view.oy += (h - view.cssH) / 2;
    }
    view.cssW = w;
    view.cssH = h;
    view.dpr = dpr;
    dom.canvas.width = Math.round(w * dpr);
    dom.canvas.height = Math.round(h * dpr);
    dom.canvas.style.width = `${w}px`;
    dom.canvas.style.height = `${h}px`;
    if (view.needsFit && state.loaded) fitView();
    render();   // resizing cleared the canvas: draw now, not a frame later
  }

  function fitScale() {
    if (!state.width || !state.height || !view.cssW || !view.cssH) return 1;
    const pad = 12;
    const s = Math.min((view.cssW - 2 * pad) / state.width, (view.cssH - 2 * pad) / state.height);
    return s > 0 ? s : Math.min(view.cssW / state.width, view.cssH / state.height) || 1;
  }

  function fitView() {
    if (!view.cssW) resizeCanvas();
    if (!state.width || !state.height) return;
    const s = fitScale();
    view.scale = s;
    view.ox = (view.cssW - state.width * s) / 2;
    view.oy = (view.cssH - state.height * s) / 2;
    view.needsFit = false;
    requestRedraw();
    updateCanvasInfo();
  }

  /** Zoom so that the image point under canvas point (sx, sy) stays put. */
  function zoomAt(sx, sy, newScale) {
    const minScale = Math.min(fitScale() / 8, 1);
    newScale = clamp(newScale, minScale, MAX_ZOOM);
    const ix = (sx - view.ox) / view.scale;
    const iy = (sy - view.oy) / view.scale;
    view.scale = newScale;
    view.ox = sx - ix * newScale;
    view.oy = sy - iy * newScale;
    pointer.ix = (pointer.sx - view.ox) / view.scale;
    pointer.iy = (pointer.sy - view.oy) / view.scale;
    requestRedraw();
    updateCanvasInfo();
  }

  // ===========================================================================
  // Drawing
  // ===========================================================================

  function requestRedraw() {
    if (frameRequested) return;
    frameRequested = true;
    requestAnimationFrame(() => {
      frameRequested = false;
      render();
    });
  }

  // Reused scratch values (no per-frame allocation).
  const imageDash = [0, 0];
  const bbox = { minX: 0, minY: 0 };

  function render() {
    const ctx = dom.ctx;
    const dpr = view.dpr;
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.clearRect(0, 0, dom.canvas.width, dom.canvas.height);
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);

    if (!state.loaded) {
      ctx.fillStyle = '#7d8590';
      ctx.font = '14px system-ui, sans-serif';
      ctx.textAlign = 'center';
      const msg = state.imageName ? `Loading ${state.imageName}…` : 'No image open';
      ctx.fillText(msg, view.cssW / 2, view.cssH / 2);
      ctx.textAlign = 'start';
      return;
    }

    const s = view.scale;
    // Image space.
    ctx.setTransform(dpr * s, 0, 0, dpr * s, dpr * view.ox, dpr * view.oy);
    ctx.imageSmoothingEnabled = s < 2;
    if (state.img) ctx.drawImage(state.img, 0, 0, state.width, state.height);
    else { ctx.fillStyle = '#2a2e36'; ctx.fillRect(0, 0, state.width, state.height); }
    ctx.lineWidth = 1 / s;
    ctx.strokeStyle = 'rgba(255,255,255,0.25)';
    ctx.strokeRect(0, 0, state.width, state.height);

    if (state.showOverlay) {
      imageDash[0] = 6 / s;
      imageDash[1] = 4 / s;
      const list = state.instances;
      for (let i = 0; i < list.length; i++) {
        if (i !== state.selected) drawInstance(ctx, list[i], false, s, dpr);
      }
      const sel = selectedInstance();
      if (sel) drawInstance(ctx, sel, true, s, dpr);

      // Screen space overlays.
      ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
      if (sel) drawHandles(ctx, sel);
    }
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    if (state.mode === 'draw') drawDraft(ctx);

    state.ready = true;
  }

  /** Trace a closed polygon (image space) and note its top-left corner in `bbox`. */
  function tracePolygon(ctx, poly) {
    ctx.beginPath();
    let minX = poly[0][0], minY = poly[0][1];
    ctx.moveTo(minX, minY);
    for (let i = 1; i < poly.length; i++) {
      const x = poly[i][0], y = poly[i][1];
      ctx.lineTo(x, y);
      if (x < minX) minX = x;
      if (y < minY) minY = y;
    }
    ctx.closePath();
    bbox.minX = minX;
    bbox.minY = minY;
  }

  function drawInstance(ctx, inst, selected, s, dpr) {
    const poly = inst.polygon;
    if (!poly || poly.length < 2) return;
    const st = classStyle(inst.class);
    tracePolygon(ctx, poly);
    ctx.fillStyle = selected ? st.fillSelected : inst.verified ? st.fill : st.fillUnverified;
    ctx.fill();
    if (selected) {
      ctx.setLineDash(NO_DASH);
      ctx.lineWidth = 4 / s;
      ctx.strokeStyle = 'rgba(255,255,255,0.85)';
      ctx.stroke();
    }
    if (inst.verified) {
      ctx.lineWidth = (selected ? 2 : 1.5) / s;
      ctx.strokeStyle = st.stroke;
      ctx.stroke();
    } else {
      // Unverified: a dark underlay with coloured dashes on top, visible on any background.
      if (!selected) {
        ctx.lineWidth = 3 / s;
        ctx.strokeStyle = 'rgba(0,0,0,0.55)';
        ctx.stroke();
      }
      ctx.setLineDash(imageDash);
      ctx.lineWidth = 2 / s;
      ctx.strokeStyle = st.stroke;
      ctx.stroke();
      ctx.setLineDash(NO_DASH);
    }

    // Class tag at the top-left corner (screen space); unverified ones get "?" and the score.
    const x = bbox.minX * s + view.ox;
    const y = bbox.minY * s + view.oy;
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    const text = inst.verified ? inst.class
      : `${inst.class} ?${inst.score != null ? ` ${inst.score.toFixed(2)}` : ''}`;
    ctx.font = LABEL_FONT;
    const w = ctx.measureText(text).width + 8;
    const ty = y >= 15 ? y - 15 : y;
    ctx.fillStyle = st.labelBg;
    ctx.fillRect(x, ty, w, 14);
    if (!inst.verified) {
      ctx.setLineDash(SCREEN_DASH);
      ctx.lineWidth = 1;
      ctx.strokeStyle = st.stroke;
      ctx.strokeRect(x + 0.5, ty + 0.5, w - 1, 13);
      ctx.setLineDash(NO_DASH);
    }
    ctx.fillStyle = '#fff';
    ctx.fillText(text, x + 4, ty + 11);
    ctx.setTransform(dpr * s, 0, 0, dpr * s, dpr * view.ox, dpr * view.oy);
  }

  /** Vertex handles of the selected instance, plus hover / insertion markers (screen space). */
  function drawHandles(ctx, inst) {
    const poly = inst.polygon;
    const s = view.scale, ox = view.ox, oy = view.oy;
    // Dense outlines (auto-labels, many vertices) get smaller handles.
    let perimeter = 0;
    for (let i = 0, j = poly.length - 1; i < poly.length; j = i++) {
      perimeter += Math.hypot(poly[i][0] - poly[j][0], poly[i][1] - poly[j][1]);
    }
    const h = (perimeter * s) / poly.length < 3 * HANDLE_PX ? 3 : HANDLE_PX;
    const hh = h / 2;
    ctx.beginPath();
    for (let i = 0; i < poly.length; i++) {
      ctx.rect(poly[i][0] * s + ox - hh, poly[i][1] * s + oy - hh, h, h);
    }
    ctx.fillStyle = '#ffffff';
    ctx.fill();
    ctx.lineWidth = 1;
    ctx.strokeStyle = classStyle(inst.class).stroke;
    ctx.stroke();

    const v = pointer.drag && pointer.drag.kind === 'vertex' ? pointer.drag.index : pointer.hoverVertex;
    if (v >= 0 && v < poly.length) {
      ctx.beginPath();
      ctx.arc(poly[v][0] * s + ox, poly[v][1] * s + oy, HANDLE_PX, 0, Math.PI * 2);
      ctx.lineWidth = 2;
      ctx.strokeStyle = '#ffe14d';
      ctx.stroke();
    } else if (pointer.hoverEdge >= 0 && !pointer.drag) {
      ctx.beginPath();
      ctx.arc(pointer.edgeX * s + ox, pointer.edgeY * s + oy, 3.5, 0, Math.PI * 2);
      ctx.fillStyle = '#ffe14d';
      ctx.fill();
    }
  }

  /** The polygon being drawn, the rubber band to the mouse and the closing target. */
  function drawDraft(ctx) {
    const d = state.draft;
    if (!d.length) return;
    const s = view.scale, ox = view.ox, oy = view.oy;
    const st = classStyle(state.currentClass);
    const mx = pointer.sx, my = pointer.sy;
    const closable = d.length >= 3 && screenDistance(d[0][0], d[0][1], mx, my) <= CLOSE_PX;

    // Preview fill including the mouse position.
    ctx.beginPath();
    ctx.moveTo(d[0][0] * s + ox, d[0][1] * s + oy);
    for (let i = 1; i < d.length; i++) ctx.lineTo(d[i][0] * s + ox, d[i][1] * s + oy);
    if (pointer.inside && !closable) ctx.lineTo(mx, my);
    ctx.closePath();
    ctx.fillStyle = st.fillUnverified;
    ctx.fill();

    // Placed edges.
    ctx.beginPath();
    ctx.moveTo(d[0][0] * s + ox, d[0][1] * s + oy);
    for (let i = 1; i < d.length; i++) ctx.lineTo(d[i][0] * s + ox, d[i][1] * s + oy);
    ctx.lineWidth = 2;
    ctx.strokeStyle = st.stroke;
    ctx.stroke();

    // Rubber band.
    if (pointer.inside) {
      const last = d[d.length - 1];
      ctx.beginPath();
      ctx.moveTo(last[0] * s + ox, last[1] * s + oy);
      if (closable) ctx.lineTo(d[0][0] * s + ox, d[0][1] * s + oy);
      else ctx.lineTo(mx, my);
      ctx.setLineDash(SCREEN_DASH);
      ctx.lineWidth = 1.5;
      ctx.strokeStyle = '#ffffff';
      ctx.stroke();
      ctx.setLineDash(NO_DASH);
    }

    // Vertices; the first one is the closing target.
    ctx.beginPath();
    for (let i = 1; i < d.length; i++) {
      ctx.rect(d[i][0] * s + ox - 2.5, d[i][1] * s + oy - 2.5, 5, 5);
    }
    ctx.fillStyle = '#ffffff';
    ctx.fill();
    ctx.beginPath();
    ctx.arc(d[0][0] * s + ox, d[0][1] * s + oy, closable ? CLOSE_PX : 4, 0, Math.PI * 2);
    ctx.fillStyle = closable ? '#ffe14d' : '#ffffff';
    ctx.fill();
    ctx.lineWidth = 1.5;
    ctx.strokeStyle = st.stroke;
    ctx.stroke();
  }

  // ===========================================================================
  // Input: mouse
  // ===========================================================================

  function updatePointer(e) {
    const r = dom.canvas.getBoundingClientRect();
    pointer.sx = e.clientX - r.left;
    pointer.sy = e.clientY - r.top;
    pointer.ix = (pointer.sx - view.ox) / view.scale;
    pointer.iy = (pointer.sy - view.oy) / view.scale;
    pointer.inside = pointer.sx >= 0 && pointer.sy >= 0 &&
      pointer.sx <= r.width && pointer.sy <= r.height;
  }

  function startPan() {
    pointer.drag = { kind: 'pan', startSX: pointer.sx, startSY: pointer.sy,
      startOX: view.ox, startOY: view.oy, active: true };
    updateCursor();
  }

  /** A press on the selected instance: becomes a vertex / move drag once the mouse moves. */
  function startDrag(kind, vertexIndex) {
    pointer.drag = { kind, index: vertexIndex, inst: state.selected,
      startSX: pointer.sx, startSY: pointer.sy, startIX: pointer.ix, startIY: pointer.iy,
      active: false, orig: null, minDX: 0, maxDX: 0, minDY: 0, maxDY: 0 };
  }

  function onMouseDown(e) {
    dom.canvas.focus({ preventScroll: true });
    updatePointer(e);
    if (e.button === 1 || (e.button === 0 && pointer.spaceDown)) {
      e.preventDefault();   // no middle-click autoscroll
      startPan();
      return;
    }
    if (!state.loaded) return;
    const sel = selectedInstance();

    if (e.button === 2) {   // right-click a vertex of the selected instance: delete it
      if (sel && state.mode === 'select') deleteVertex(hitVertex(sel.polygon, HIT_PX));
      return;
    }
    if (e.button !== 0) return;

    if (state.mode === 'draw') {
      addDraftPoint();
      return;
    }

    if (sel) {
      const v = hitVertex(sel.polygon, HIT_PX);
      if (v >= 0) {
        if (e.altKey) deleteVertex(v);
        else startDrag('vertex', v);
        return;
      }
    }
    const hit = hitInstance();
    if (hit >= 0) {
      select(hit);
      startDrag('move', -1);
      return;
    }
    // Near an edge of the selected instance (just outside it) still grabs it; this also keeps
    // it selected for a double-click that inserts a vertex there.
    if (sel && hitEdge(sel.polygon, HIT_PX) >= 0) {
      startDrag('move', -1);
      return;
    }
    select(-1);
  }

  function onMouseMove(e) {
    updatePointer(e);
    const d = pointer.drag;
    if (d) {
      onDragMove(d);
    } else if (e.target === dom.canvas || pointer.inside) {
      if (state.mode === 'draw') requestRedraw();
      else updateHover();
    }
    updateCanvasInfo();
  }

  function onDragMove(d) {
    if (d.kind === 'pan') {
      view.ox = d.startOX + (pointer.sx - d.startSX);
      view.oy = d.startOY + (pointer.sy - d.startSY);
      pointer.ix = (pointer.sx - view.ox) / view.scale;
      pointer.iy = (pointer.sy - view.oy) / view.scale;
      requestRedraw();
      return;
    }
    const inst = state.instances[d.inst];
    if (!inst) { pointer.drag = null; return; }
    if (!d.active) {
      if (Math.hypot(pointer.sx - d.startSX, pointer.sy - d.startSY) < DRAG_THRESHOLD_PX) return;
      d.active = true;
      pushHistory();   // the state before the drag
      if (d.kind === 'move') {
        d.orig = inst.polygon.map((p) => [p[0], p[1]]);
        let minX = Infinity, minY = Infinity, maxX = -Infinity, maxY = -Infinity;
        for (const p of d.orig) {
          if (p[0] < minX) minX = p[0];
          if (p[0] > maxX) maxX = p[0];
          if (p[1] < minY) minY = p[1];
          if (p[1] > maxY) maxY = p[1];
        }
        // The instance may move only as far as it stays inside the image.
        d.minDX = -minX; d.maxDX = state.width - maxX;
        d.minDY = -minY; d.maxDY = state.height - maxY;
      }
      clearHover();
      updateCursor();
      state.dirty = true;
      updateUI();
    }
    if (d.kind === 'vertex') {
      const p = inst.polygon[d.index];
      p[0] = clampX(pointer.ix);
      p[1] = clampY(pointer.iy);
    } else {
      const dx = clamp(pointer.ix - d.startIX, Math.min(d.minDX, 0), Math.max(d.maxDX, 0));
      const dy = clamp(pointer.iy - d.startIY, Math.min(d.minDY, 0), Math.max(d.maxDY, 0));
      const poly = inst.polygon, orig = d.orig;
      for (let i = 0; i < poly.length; i++) {
        poly[i][0] = orig[i][0] + dx;
        poly[i][1] = orig[i][1] + dy;
      }
    }
    requestRedraw();
  }

  function endDrag() {
    const d = pointer.drag;
    if (!d) return;
    pointer.drag = null;
    if (d.kind !== 'pan' && d.active) afterEdit();
    updateHover();
    updateCursor();
  }

  function onDoubleClick(e) {
    if (!state.loaded || state.mode !== 'select') return;
    const sel = selectedInstance();
    if (!sel) return;
    updatePointer(e);
    const edge = hitEdge(sel.polygon, HIT_PX);
    if (edge < 0) return;
    // Not on top of an existing vertex.
    if (hitVertex(sel.polygon, 3) >= 0) return;
    insertVertex(edge, pointer.edgeX, pointer.edgeY);
  }

  function onWheel(e) {
    e.preventDefault();
    if (!state.loaded) return;
    updatePointer(e);
    let dy = e.deltaY;
    if (e.deltaMode === 1) dy *= 16;
    else if (e.deltaMode === 2) dy *= 400;
    zoomAt(pointer.sx, pointer.sy, view.scale * Math.exp(-dy * 0.0015));
  }

  // ===========================================================================
  // Input: keyboard
  // ===========================================================================

  function isTypingTarget(t) {
    if (!t || !t.tagName) return false;
    if (t.isContentEditable) return true;
    const tag = t.tagName;
    if (tag === 'TEXTAREA' || tag === 'SELECT') return true;
    if (tag === 'INPUT') {
      const type = (t.type || 'text').toLowerCase();
      return !['file', 'radio', 'checkbox', 'button', 'submit', 'reset', 'range', 'color'].includes(type);
    }
    return false;
  }

  function digitOf(e) {
    if (/^[1-9]$/.test(e.key)) return Number(e.key);
    const m = /^(?:Digit|Numpad)([1-9])$/.exec(e.code || '');
    return m ? Number(m[1]) : 0;
  }

  function onKeyDown(e) {
    const ctrl = e.ctrlKey || e.metaKey;
    const key = e.key || '';
    const lower = key.length === 1 ? key.toLowerCase() : key;

    // Ctrl/Cmd combinations.
    if (ctrl && !e.altKey) {
      if (lower === 's') { e.preventDefault(); if (!e.repeat) save(); return; }
      if (isTypingTarget(e.target)) return;
      if (lower === 'z' && !e.shiftKey) { e.preventDefault(); undo(); return; }
      if ((lower === 'z' && e.shiftKey) || lower === 'y') { e.preventDefault(); redo(); return; }
      return;   // leave other shortcuts (copy, reload, ...) to the browser
    }
    if (isTypingTarget(e.target) || e.altKey) return;

    if (key === ' ' || e.code === 'Space') {
      e.preventDefault();
      // A focused button would be "clicked" by the space key's release.
      if (document.activeElement && document.activeElement !== dom.canvas &&
          document.activeElement !== document.body) document.activeElement.blur();
      if (!pointer.spaceDown) { pointer.spaceDown = true; updateCursor(); }
      return;
    }

    const digit = digitOf(e);
    if (digit && !e.shiftKey) {
      e.preventDefault();
      chooseClassIndex(digit - 1);
      return;
    }

    let handled = true;
    switch (lower) {
      case 'n': startDraw(); break;
      case 'Enter': if (state.mode === 'draw') finishDraft(); else handled = false; break;
      case 'Escape':
        if (state.mode === 'draw') cancelDraw();
        else if (state.selected >= 0) select(-1);
        else handled = false;
        break;
      case 'Delete':
      case 'Backspace':
        if (state.mode === 'draw') {
          if (state.draft.length) { state.draft.pop(); requestRedraw(); updateUI(); }
        } else deleteSelected();
        break;
      case 'v': acceptSelected(); break;
      case 'a':
        if (e.shiftKey) acceptAll();
        else if (!e.repeat) autolabel();
        break;
      case 's': if (!e.repeat) save(); break;
      case 'f': fitView(); break;
      case 'h': state.showOverlay = !state.showOverlay; requestRedraw(); updateCanvasInfo(); break;
      case '+': case '=': zoomAt(view.cssW / 2, view.cssH / 2, view.scale * 1.25); break;
      case '-': case '_': zoomAt(view.cssW / 2, view.cssH / 2, view.scale / 1.25); break;
      case 'PageUp': openRelative(-1); break;
      case 'PageDown': openRelative(1); break;
      default: handled = false;
    }
    if (handled) e.preventDefault();
  }

  function onKeyUp(e) {
    if (e.key === ' ' || e.code === 'Space') {
      if (!isTypingTarget(e.target)) e.preventDefault();
      pointer.spaceDown = false;
      updateCursor();
    }
  }

  // ===========================================================================
  // DOM rendering
  // ===========================================================================

  function setStatus(text, kind) {
    dom.status.textContent = text;
    dom.status.className = kind || 'info';
  }

  function renderClasses() {
    dom.classList.textContent = '';
    state.classes.forEach((cls, i) => {
      const b = document.createElement('button');
      b.type = 'button';
      b.className = 'class-option';
      b.dataset.class = cls;
      b.setAttribute('role', 'radio');
      b.setAttribute('aria-checked', 'false');
      b.title = i < 9 ? `${cls} (key ${i + 1})` : cls;
      const sw = document.createElement('span');
      sw.className = 'swatch';
      sw.style.background = classStyle(cls).color;
      const name = document.createElement('span');
      name.className = 'class-name';
      name.textContent = cls;
      b.append(sw, name);
      if (i < 9) {
        const k = document.createElement('kbd');
        k.textContent = String(i + 1);
        b.append(k);
      }
      b.addEventListener('click', () => chooseClass(cls));
      dom.classList.append(b);
    });
  }

  function renderImageList() {
    const list = dom.imageList;
    list.textContent = '';
    for (const im of state.images) {
      const li = document.createElement('li');
      li.className = 'image-item';
      li.dataset.name = im.name;
      li.dataset.status = im.status || 'unlabeled';
      li.title = im.updated_at ? `${im.name} — saved ${fmtTime(im.updated_at)}` : im.name;
      const name = document.createElement('span');
      name.className = 'img-name';
      name.textContent = im.name;
      const badge = document.createElement('span');
      badge.className = `badge st-${im.status || 'unlabeled'}`;
      badge.textContent = im.status || 'unlabeled';
      const count = document.createElement('span');
      count.className = 'img-count';
      count.textContent = String(im.instances != null ? im.instances : 0);
      count.title = 'instances';
      li.append(name, badge, count);
      list.append(li);
    }
    dom.imageEmpty.hidden = state.images.length > 0;
    markCurrentImage(true);
  }

  /** Highlight the open image in the navigator (and its unsaved-changes dot). */
  function markCurrentImage(scroll) {
    let current = null;
    for (const li of dom.imageList.children) {
      const isCurrent = li.dataset.name === state.imageName;
      li.classList.toggle('current', isCurrent);
      li.classList.toggle('dirty', isCurrent && state.dirty);
      if (isCurrent) { li.setAttribute('aria-current', 'true'); current = li; }
      else li.removeAttribute('aria-current');
    }
    if (scroll && current) current.scrollIntoView({ block: 'nearest' });
    const i = currentIndex();
    dom.imageCounter.textContent = state.images.length
      ? `${i >= 0 ? i + 1 : '–'} / ${state.images.length}` : '';
  }

  function renderJobKinds() {
    const sel = dom.jobKind;
    const previous = sel.value;
    sel.textContent = '';
    for (const kind of state.jobKinds) {
      const o = document.createElement('option');
      o.value = kind;
      o.textContent = kind;
      sel.append(o);
    }
    if (state.jobKinds.includes(previous)) sel.value = previous;
  }

  function renderModelInfo() {
    const m = state.activeModel;
    let text = m
      ? `Model: ${m.kind || 'model'}${m.job_id ? ` (job ${m.job_id})` : ''}`
      : 'No model yet — train one below, then "Use for auto-label".';
    if (state.lastAutolabelModel) text += ` · last auto-label: ${state.lastAutolabelModel}`;
    dom.modelInfo.textContent = text;
  }

  /** Keyed update of the job list so buttons survive polling. */
  function renderJobs() {
    const list = dom.jobList;
    const existing = new Map();
    for (const li of list.children) existing.set(li.dataset.id, li);
    const activeId = state.activeModel && state.activeModel.job_id != null
      ? String(state.activeModel.job_id) : null;
    let prev = null;
    const seen = new Set();
    for (const job of state.jobs) {
      const id = String(job.id);
      seen.add(id);
      let li = existing.get(id);
      if (!li) li = createJobItem(id);
      updateJobItem(li, job, job.active === true || (job.active == null && id === activeId));
      const expected = prev ? prev.nextSibling : list.firstChild;
      if (li !== expected) list.insertBefore(li, expected);
      prev = li;
    }
    for (const [id, li] of existing) if (!seen.has(id)) li.remove();
    dom.jobsEmpty.hidden = state.jobs.length > 0;
  }

  function createJobItem(id) {
    const li = document.createElement('li');
    li.className = 'job';
    li.dataset.id = id;
    const el = (tag, cls) => {
      const x = document.createElement(tag);
      if (cls) x.className = cls;
      return x;
    };
    const head = el('div', 'job-head');
    const kind = el('span', 'job-kind');
    const status = el('span', 'badge job-status');
    const active = el('span', 'badge job-active');
    active.textContent = 'active';
    head.append(kind, status, active);
    const meta = el('div', 'job-meta');
    const bar = el('div', 'progress');
    bar.setAttribute('role', 'progressbar');
    bar.setAttribute('aria-valuemin', '0');
    bar.setAttribute('aria-valuemax', '100');
    const fill = el('div', 'progress-fill');
    bar.append(fill);
    const stage = el('div', 'job-stage');
    const error = el('div', 'job-error');
    const metrics = el('div', 'job-metrics');
    const promoteBtn = el('button', 'btn-promote');
    promoteBtn.type = 'button';
    promoteBtn.textContent = 'Use for auto-label';
    promoteBtn.title = 'Use this model for auto-labeling';
    promoteBtn.addEventListener('click', () => promote(li.dataset.id));
    li.append(head, meta, bar, stage, error, metrics, promoteBtn);
    li._refs = { kind, status, active, meta, bar, fill, stage, error, metrics, promoteBtn,
      metricsKey: null };
    return li;
  }

  function updateJobItem(li, job, isActive) {
    const r = li._refs;
    const status = String(job.status || 'queued');
    li.dataset.status = status;
    li.classList.toggle('active', isActive);
    r.kind.textContent = job.kind || '?';
    r.status.textContent = status;
    r.status.className = `badge job-status st-${status}`;
    r.active.hidden = !isActive;

    const meta = [String(job.id)];
    if (job.created_at) meta.push(fmtTime(job.created_at));
    if (job.train_images != null) {
      meta.push(`${job.train_images} train / ${job.validation_images ?? 0} val images`);
    } else if (Array.isArray(job.images)) {
      meta.push(`${job.images.length} verified images`);
    }
    r.meta.textContent = meta.join(' · ');

    let p = typeof job.progress === 'number' ? clamp(job.progress, 0, 1) : (status === 'done' ? 1 : 0);
    if (status === 'done') p = 1;
    r.fill.style.width = `${(p * 100).toFixed(1)}%`;
    r.bar.setAttribute('aria-valuenow', String(Math.round(p * 100)));
    r.stage.textContent = `${job.stage || status} · ${Math.round(p * 100)}%` +
      (job.finished_at ? ` · finished ${fmtTime(job.finished_at)}` : '');

    r.error.hidden = !job.error;
    r.error.textContent = job.error ? String(job.error) : '';

    const key = JSON.stringify(job.metrics || null);
    if (key !== r.metricsKey) {
      r.metricsKey = key;
      renderMetrics(r.metrics, job.metrics);
    }
    r.promoteBtn.hidden = status !== 'done';
    r.promoteBtn.title = isActive ? 'This model is in use for auto-labeling (click to use it again)'
      : 'Use this model for auto-labeling';
  }

  /** Per-class precision / recall as percentages and the mask mAP. */
  function renderMetrics(box, metrics) {
    box.textContent = '';
    if (!metrics) return;
    const perClass = metrics.per_class && typeof metrics.per_class === 'object' ? metrics.per_class : {};
    const names = Object.keys(perClass);
    if (names.length) {
      const table = document.createElement('table');
      const head = table.insertRow();
      for (const h of ['class', 'precision', 'recall']) {
        const th = document.createElement('th');
        th.textContent = h;
        head.append(th);
      }
      for (const name of names) {
        const m = perClass[name] || {};
        const row = table.insertRow();
        row.insertCell().textContent = name;
        row.insertCell().textContent = pct(m.precision);
        row.insertCell().textContent = pct(m.recall);
      }
      box.append(table);
    }
    const extra = [];
    if (typeof metrics.mask_map === 'number') extra.push(`mask mAP ${pct(metrics.mask_map)}`);
    if (typeof metrics.missed === 'number') extra.push(`missed ${metrics.missed}`);
    if (typeof metrics.spurious === 'number') extra.push(`spurious ${metrics.spurious}`);
    if (extra.length) {
      const div = document.createElement('div');
      div.className = 'map';
      div.textContent = extra.join(' · ');
      box.append(div);
    }
  }

  function updateCanvasInfo() {
    if (!dom.canvasInfo) return;
    if (!state.loaded) { dom.canvasInfo.textContent = ''; return; }
    let text = `${state.mode === 'draw' ? 'draw' : 'select'} · ${Math.round(view.scale * 100)}%`;
    if (pointer.inside) {
      text += ` · ${Math.floor(clamp(pointer.ix, -1e6, 1e6))}, ${Math.floor(clamp(pointer.iy, -1e6, 1e6))}`;
    }
    if (!state.showOverlay) text += ' · polygons hidden (H)';
    dom.canvasInfo.textContent = text;
  }

  /** Buttons, class list, selection info, navigator highlight, title. */
  function updateUI() {
    const loaded = state.loaded;
    dom.btnDraw.classList.toggle('active', state.mode === 'draw');
    dom.btnDraw.setAttribute('aria-pressed', String(state.mode === 'draw'));
    dom.btnDraw.disabled = !loaded;
    dom.btnSave.disabled = !loaded || state.busy.save;
    dom.btnSave.classList.toggle('dirty', state.dirty);
    dom.dirtyIndicator.hidden = !state.dirty;
    dom.btnAutolabel.disabled = !loaded || state.busy.autolabel;
    dom.btnAccept.disabled = !loaded;
    dom.btnAcceptAll.disabled = !loaded;
    dom.btnUndo.disabled = !loaded || (!state.history.length && !(state.mode === 'draw' && state.draft.length));
    dom.btnRedo.disabled = !loaded || !state.future.length;
    dom.btnReload.disabled = !state.imageName;
    dom.btnReload.classList.toggle('attention', state.conflict);
    dom.btnTrain.disabled = state.busy.train || !state.jobKinds.length;
    const i = currentIndex();
    dom.btnPrev.disabled = i <= 0;
    dom.btnNext.disabled = i < 0 ? !state.images.length : i >= state.images.length - 1;

    const sel = selectedInstance();
    const shownClass = sel ? sel.class : state.currentClass;
    for (const b of dom.classList.children) {
      b.setAttribute('aria-checked', String(b.dataset.class === shownClass));
    }

    if (!loaded) {
      dom.selectionInfo.textContent = '';
    } else if (state.mode === 'draw') {
      dom.selectionInfo.textContent = `Drawing ${state.currentClass}: ${state.draft.length} vertices`;
    } else if (sel) {
      dom.selectionInfo.textContent = `Selected #${sel.id} · ${sel.class} · ` +
        `${sel.verified ? 'verified' : 'unverified'} · ${sel.source}` +
        `${sel.score != null ? ` · score ${sel.score.toFixed(2)}` : ''} · ${sel.polygon.length} vertices`;
    } else {
      const unverified = state.instances.reduce((n, x) => n + (x.verified ? 0 : 1), 0);
      dom.selectionInfo.textContent = `${state.instances.length} instance(s)` +
        `${unverified ? `, ${unverified} unverified` : ''} · revision ${state.revision}`;
    }

    markCurrentImage(false);
    document.title = `${state.dirty ? '● ' : ''}${state.imageName || 'scrapsort label'}` +
      `${state.imageName ? ' — scrapsort label' : ''}`;
    updateCanvasInfo();
  }

  // ===========================================================================
  // Wiring
  // ===========================================================================

  function bindDom() {
    Object.assign(dom, {
      stage: $('stage'),
      canvas: $('canvas'),
      canvasInfo: $('canvas-info'),
      imageList: $('image-list'),
      imageEmpty: $('image-empty'),
      imageCounter: $('image-counter'),
      upload: $('upload'),
      classList: $('class-list'),
      modelInfo: $('model-info'),
      selectionInfo: $('selection-info'),
      status: $('status'),
      dirtyIndicator: $('dirty-indicator'),
      btnDraw: $('btn-draw'),
      btnSave: $('btn-save'),
      btnAutolabel: $('btn-autolabel'),
      btnAccept: $('btn-accept'),
      btnAcceptAll: $('btn-accept-all'),
      btnUndo: $('btn-undo'),
      btnRedo: $('btn-redo'),
      btnReload: $('btn-reload'),
      btnPrev: $('btn-prev'),
      btnNext: $('btn-next'),
      btnTrain: $('btn-train'),
      jobKind: $('job-kind'),
      jobEpochs: $('job-epochs'),
      jobList: $('job-list'),
      jobsEmpty: $('jobs-empty'),
      jobsNote: $('jobs-note'),
    });
    dom.ctx = dom.canvas.getContext('2d');
  }

  function bindEvents() {
    dom.btnDraw.addEventListener('click', startDraw);
    dom.btnSave.addEventListener('click', save);
    dom.btnAutolabel.addEventListener('click', autolabel);
    dom.btnAccept.addEventListener('click', acceptSelected);
    dom.btnAcceptAll.addEventListener('click', acceptAll);
    dom.btnUndo.addEventListener('click', undo);
    dom.btnRedo.addEventListener('click', redo);
    dom.btnReload.addEventListener('click', reloadLabels);
    dom.btnPrev.addEventListener('click', () => openRelative(-1));
    dom.btnNext.addEventListener('click', () => openRelative(1));
    dom.btnTrain.addEventListener('click', train);
    dom.jobKind.addEventListener('change', updateUI);
    dom.upload.addEventListener('change', () => uploadFiles(Array.from(dom.upload.files || [])));
    dom.imageList.addEventListener('click', (e) => {
      const li = e.target.closest('.image-item');
      if (li) openImage(li.dataset.name);
    });

    const c = dom.canvas;
    c.addEventListener('mousedown', onMouseDown);
    c.addEventListener('dblclick', onDoubleClick);
    c.addEventListener('contextmenu', (e) => e.preventDefault());
    c.addEventListener('wheel', onWheel, { passive: false });
    c.addEventListener('mouseleave', () => {
      pointer.inside = false;
      if (!pointer.drag) { clearHover(); updateCursor(); requestRedraw(); updateCanvasInfo(); }
    });
    window.addEventListener('mousemove', onMouseMove);
    window.addEventListener('mouseup', endDrag);
    window.addEventListener('blur', () => {
      pointer.spaceDown = false;
      endDrag();
      updateCursor();
    });
    document.addEventListener('keydown', onKeyDown);
    document.addEventListener('keyup', onKeyUp);

    window.addEventListener('beforeunload', (e) => {
      if (!state.dirty) return undefined;
      e.preventDefault();
      e.returnValue = '';
      return '';
    });
    window.addEventListener('hashchange', () => {
      const name = decodeURIComponent(location.hash.slice(1));
      if (name && name !== state.imageName) {
        openImage(name).then((ok) => {
          if (!ok && state.imageName) history.replaceState(null, '', `#${enc(state.imageName)}`);
        });
      }
    });

    if (window.ResizeObserver) new ResizeObserver(resizeCanvas).observe(dom.stage);
    window.addEventListener('resize', resizeCanvas);
  }

  /** Read-only hooks for automated browser tests. */
  function exposeHooks() {
    window.labeler = Object.freeze({
      instances: () => state.instances.map(toApi),
      imageName: () => state.imageName,
      dirty: () => state.dirty,
      revision: () => state.revision,
      imageToClient: (x, y) => {
        const r = dom.canvas.getBoundingClientRect();
        return { x: r.left + view.ox + x * view.scale, y: r.top + view.oy + y * view.scale };
      },
      ready: () => state.ready && state.loaded,
      lastSaveOk: () => state.lastSaveOk,
      // Extras (read-only): selection, mode, view.
      selectedIndex: () => state.selected,
      mode: () => state.mode,
      view: () => ({ scale: view.scale, ox: view.ox, oy: view.oy }),
    });
  }

  async function init() {
    bindDom();
    bindEvents();
    exposeHooks();
    resizeCanvas();
    renderModelInfo();
    updateUI();
    setStatus('Loading…', 'busy');
    refreshJobs();
    const ok = await refreshState();
    if (!ok) return;
    const fromHash = decodeURIComponent(location.hash.slice(1));
    const first = state.images.find((im) => im.name === fromHash) || state.images[0];
    if (first) {
      setStatus('Ready.');
      await loadImage(first.name);
    } else {
      setStatus('No images in the data folder — use Upload to add some.');
    }
  }

  if (document.readyState === 'loading') document.addEventListener('DOMContentLoaded', init);
  else init();
})();
