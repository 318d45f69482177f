// Request forms: every input edits one JSON pointer of a request object that
// is also shown, and editable, as raw JSON. Because each field knows its
// pointer, an API error's `path` finds the field it belongs to.

// ---- JSON pointers (RFC 6901) ----
export function splitPointer(ptr) {
  if (!ptr || ptr === '/') return ptr === '/' ? [''] : [];
  return ptr.replace(/^\//, '').split('/').map((s) => s.replace(/~1/g, '/').replace(/~0/g, '~'));
}

export function getAt(obj, ptr) {
  let cur = obj;
  for (const key of splitPointer(ptr)) {
    if (cur === null || typeof cur !== 'object') return undefined;
    cur = cur[key];
  }
  return cur;
}

export function setAt(obj, ptr, value) {
  const keys = splitPointer(ptr);
  let cur = obj;
  keys.forEach((key, i) => {
    if (i === keys.length - 1) {
      cur[key] = value;
    } else {
      if (cur[key] === null || typeof cur[key] !== 'object') cur[key] = {};
      cur = cur[key];
    }
  });
}

export function deleteAt(obj, ptr) {
  const keys = splitPointer(ptr);
  const parents = [];
  let cur = obj;
  for (let i = 0; i < keys.length - 1; i++) {
    if (cur === null || typeof cur !== 'object') return;
    parents.push([cur, keys[i]]);
    cur = cur[keys[i]];
  }
  if (cur && typeof cur === 'object') delete cur[keys[keys.length - 1]];
  // Drop objects the deletion left empty (an empty "solver": {} says nothing).
  for (let i = parents.length - 1; i >= 0; i--) {
    const [parent, key] = parents[i];
    const v = parent[key];
    if (v && typeof v === 'object' && !Array.isArray(v) && Object.keys(v).length === 0) delete parent[key];
    else break;
  }
}

// ---- numbers, vectors and matrices as text ----
// Shortest text that reads back as the same double.
export function numText(v) {
  if (typeof v !== 'number') return v === undefined || v === null ? '' : String(v);
  return String(v);
}

export function vectorText(v) {
  return Array.isArray(v) ? v.map(numText).join(', ') : (v === undefined ? '' : JSON.stringify(v));
}

export function matrixText(m) {
  if (!Array.isArray(m)) return m === undefined ? '' : JSON.stringify(m);
  if (!m.every(Array.isArray)) return JSON.stringify(m);
  return m.map((row) => row.map(numText).join('  ')).join('\n');
}

export class InputError extends Error {}

function parseNumber(text, what = 'a number') {
  const t = text.trim();
  if (t === '') throw new InputError(`Enter ${what}.`);
  const v = Number(t);
  if (!Number.isFinite(v)) throw new InputError(`"${t}" is not a finite number.`);
  return v;
}

export function parseVector(text) {
  const t = text.trim();
  if (t.startsWith('[')) {
    let v;
    try { v = JSON.parse(t); } catch { throw new InputError('Not valid JSON: write numbers separated by commas or spaces, or a JSON array.'); }
    if (!Array.isArray(v)) throw new InputError('Expected an array of numbers.');
    return v;
  }
  if (t === '') return [];
  return t.split(/[\s,;]+/).filter(Boolean).map((s, i) => {
    const v = Number(s);
    if (!Number.isFinite(v)) throw new InputError(`Entry ${i + 1} ("${s}") is not a finite number.`);
    return v;
  });
}

export function parseMatrix(text) {
  const t = text.trim();
  if (t.startsWith('[')) {
    let v;
    try { v = JSON.parse(t); } catch { throw new InputError('Not valid JSON: write one row per line (or rows separated by ";"), or a JSON array of rows.'); }
    if (!Array.isArray(v)) throw new InputError('Expected an array of rows.');
    return v;
  }
  if (t === '') return [];
  return t.split(/\s*[;\n]\s*/).filter((r) => r.trim() !== '').map((row, i) =>
    row.trim().split(/[\s,]+/).filter(Boolean).map((s, j) => {
      const v = Number(s);
      if (!Number.isFinite(v)) throw new InputError(`Row ${i + 1}, column ${j + 1} ("${s}") is not a finite number.`);
      return v;
    }));
}

// JSON with numeric vectors on one line and matrices one row a line, so a
// request reads like the maths.
export function prettyJson(value, indent = '') {
  const inner = `${indent}  `;
  const flat = (v) => v === null || typeof v !== 'object';
  const line = (row) => `[${row.map((v) => JSON.stringify(v)).join(', ')}]`;
  if (Array.isArray(value)) {
    if (value.every(flat)) return line(value);
    if (value.every((row) => Array.isArray(row) && row.every(flat))) {
      return `[\n${value.map((row) => `${inner}${line(row)}`).join(',\n')}\n${indent}]`;
    }
    return `[\n${value.map((v) => `${inner}${prettyJson(v, inner)}`).join(',\n')}\n${indent}]`;
  }
  if (value && typeof value === 'object') {
    const keys = Object.keys(value);
    if (keys.length === 0) return '{}';
    return `{\n${keys.map((k) => `${inner}${JSON.stringify(k)}: ${prettyJson(value[k], inner)}`).join(',\n')}\n${indent}}`;
  }
  return JSON.stringify(value);
}

// ---- the form ----
let uid = 0;
const idFor = (prefix, path) => `${prefix}${path.replace(/[^a-zA-Z0-9]+/g, '-')}-${++uid}`;

// fields: [{path, label, kind: number|int|text|vector|matrix|select|checkbox|checkset,
//           options, optional, help, when(request), group, rows,
//           get(request) / set(request, value) for a field that is no single pointer}]
// The group (a string) puts consecutive fields into a <fieldset> with that legend.
export class RequestForm {
  constructor({ prefix, container, raw, rawError, formError, fields, initial, onChange }) {
    this.prefix = prefix;
    this.container = container;
    this.raw = raw;
    this.rawError = rawError;
    this.formError = formError;
    this.fields = fields;
    this.onChange = onChange || (() => {});
    this.request = structuredClone(initial);
    this.inputErrors = new Map();  // path -> client-side parse message
    this.controls = new Map();     // path -> {field, wrap, input(s), error}
    this.build();
    this.raw.addEventListener('input', () => this.fromRaw());
    this.refresh();
  }

  build() {
    this.container.textContent = '';
    let fieldset = null;
    let groupName = null;
    for (const field of this.fields) {
      if (field.group !== groupName) {
        groupName = field.group;
        fieldset = null;
        if (groupName) {
          fieldset = document.createElement('fieldset');
          fieldset.className = 'group';
          const legend = document.createElement('legend');
          legend.textContent = groupName;
          fieldset.append(legend);
          this.container.append(fieldset);
        }
      }
      (fieldset || this.container).append(this.buildField(field));
    }
  }

  buildField(field) {
    const wrap = document.createElement('div');
    wrap.className = `field field-${field.kind}`;
    wrap.dataset.path = field.path;
    const id = idFor(this.prefix, field.path);
    const errId = `${id}-error`;
    const helpId = `${id}-help`;
    const error = document.createElement('p');
    error.className = 'field-error';
    error.id = errId;
    error.dataset.errorFor = field.path;
    error.setAttribute('aria-live', 'polite');
    let help = null;
    if (field.help) {
      help = document.createElement('p');
      help.className = 'field-help';
      help.id = helpId;
      help.textContent = typeof field.help === 'function' ? '' : field.help;
    }
    const describedBy = [help ? helpId : '', errId].filter(Boolean).join(' ');
    const entry = { field, wrap, error, help, inputs: [], labelNode: null };
    const labelText = typeof field.label === 'function' ? '' : field.label;

    if (field.kind === 'checkset') {
      const fs = document.createElement('fieldset');
      fs.className = 'checkset';
      fs.setAttribute('aria-describedby', describedBy);
      const legend = document.createElement('legend');
      legend.textContent = labelText;
      entry.labelNode = legend;
      fs.append(legend);
      for (const opt of field.options) {
        const lab = document.createElement('label');
        lab.className = 'check';
        const box = document.createElement('input');
        box.type = 'checkbox';
        box.value = opt;
        box.dataset.path = field.path;
        box.addEventListener('change', () => this.fromField(entry));
        lab.append(box, document.createTextNode(` ${opt}`));
        if (field.swatch) lab.prepend(field.swatch(opt));
        fs.append(lab);
        entry.inputs.push(box);
      }
      wrap.append(fs);
    } else if (field.kind === 'checkbox') {
      const lab = document.createElement('label');
      lab.className = 'check';
      const box = document.createElement('input');
      box.type = 'checkbox';
      box.id = id;
      box.dataset.path = field.path;
      box.setAttribute('aria-describedby', describedBy);
      box.addEventListener('change', () => this.fromField(entry));
      const text = document.createTextNode(` ${labelText}`);
      entry.labelNode = text;
      lab.append(box, text);
      wrap.append(lab);
      entry.inputs.push(box);
    } else {
      const label = document.createElement('label');
      label.htmlFor = id;
      label.textContent = labelText;
      entry.labelNode = label;
      let input;
      if (field.kind === 'select') {
        input = document.createElement('select');
        const options = field.optional ? [['', field.placeholder || 'server default'], ...field.options] : field.options;
        for (const opt of options) {
          const o = document.createElement('option');
          const [value, text] = Array.isArray(opt) ? opt : [opt, opt];
          o.value = value;
          o.textContent = text;
          input.append(o);
        }
        input.addEventListener('change', () => this.fromField(entry));
      } else if (field.kind === 'matrix') {
        input = document.createElement('textarea');
        input.rows = field.rows || 4;
        input.spellcheck = false;
        input.addEventListener('input', () => this.fromField(entry));
      } else {
        input = document.createElement('input');
        input.type = 'text';
        if (field.kind === 'number' || field.kind === 'int') input.inputMode = field.kind === 'int' ? 'numeric' : 'decimal';
        input.spellcheck = false;
        input.autocomplete = 'off';
        input.addEventListener('input', () => this.fromField(entry));
      }
      input.id = id;
      input.name = field.path;
      input.dataset.path = field.path;
      input.setAttribute('aria-describedby', describedBy);
      if (field.optional) input.placeholder = field.placeholder || 'server default';
      wrap.append(label, input);
      entry.inputs.push(input);
    }
    if (help) wrap.append(help);
    // Buttons that act on the request (add or remove an entry), rebuilt as
    // the request changes: field.buttons(request) -> [{label, aria, run(request)}].
    if (field.buttons) {
      entry.buttonBox = document.createElement('div');
      entry.buttonBox.className = 'field-buttons';
      wrap.append(entry.buttonBox);
    }
    wrap.append(error);
    this.controls.set(field.path, entry);
    return wrap;
  }

  // Reads one field into the request; parse problems stay next to the field.
  fromField(entry) {
    const { field, inputs } = entry;
    this.clearError(field.path);
    try {
      let value;
      let remove = false;
      const input = inputs[0];
      switch (field.kind) {
        case 'checkbox': value = input.checked; break;
        case 'checkset': value = inputs.filter((b) => b.checked).map((b) => b.value); break;
        case 'select':
          value = input.value;
          if (field.optional && value === '') remove = true;
          break;
        case 'text':
          value = input.value;
          if (field.optional && value.trim() === '') remove = true;
          break;
        case 'number':
        case 'int':
          if (field.optional && input.value.trim() === '') { remove = true; break; }
          // Sent as typed (3.7 for an integer too): the server judges the
          // contract and says why at this field.
          value = parseNumber(input.value);
          break;
        case 'vector':
          if (field.optional && input.value.trim() === '') { remove = true; break; }
          value = parseVector(input.value);
          break;
        case 'matrix':
          if (field.optional && input.value.trim() === '') { remove = true; break; }
          value = parseMatrix(input.value);
          break;
        default: throw new Error(`unknown field kind ${field.kind}`);
      }
      this.inputErrors.delete(field.path);
      if (field.set) field.set(this.request, value);
      else if (remove) deleteAt(this.request, field.path);
      else setAt(this.request, field.path, value);
      if (field.onSet) field.onSet(this.request, value);
    } catch (e) {
      if (!(e instanceof InputError)) throw e;
      this.inputErrors.set(field.path, e.message);
      this.showFieldMessage(field.path, e.message);
    }
    this.writeRaw();
    this.updateVisibility();
    if (field.kind === 'select' || field.kind === 'checkbox' || field.kind === 'checkset' || field.onSet || field.set) this.fillFields(field.path);
    this.onChange(this.request);
  }

  fromRaw() {
    let value;
    try {
      value = JSON.parse(this.raw.value);
    } catch (e) {
      this.rawError.textContent = `Not valid JSON: ${e.message}`;
      this.raw.setAttribute('aria-invalid', 'true');
      this.rawInvalid = true;
      return;
    }
    if (value === null || typeof value !== 'object' || Array.isArray(value)) {
      this.rawError.textContent = 'The request must be a JSON object.';
      this.raw.setAttribute('aria-invalid', 'true');
      this.rawInvalid = true;
      return;
    }
    this.rawInvalid = false;
    this.rawError.textContent = '';
    this.raw.removeAttribute('aria-invalid');
    this.request = value;
    this.inputErrors.clear();
    this.clearErrors();
    this.updateVisibility();
    this.fillFields();
    this.onChange(this.request);
  }

  writeRaw() {
    this.raw.value = prettyJson(this.request);
    this.rawError.textContent = '';
    this.raw.removeAttribute('aria-invalid');
    this.rawInvalid = false;
  }

  // Writes the request's values into the fields (all, or all but `except`).
  fillFields(except) {
    for (const [path, entry] of this.controls) {
      if (path === except) continue;
      const { field, inputs } = entry;
      const v = field.get ? field.get(this.request) : getAt(this.request, path);
      const input = inputs[0];
      switch (field.kind) {
        case 'checkbox': input.checked = v === undefined ? Boolean(field.defaultValue) : Boolean(v); break;
        case 'checkset': {
          const set = new Set((Array.isArray(v) ? v : []).map((x) => (typeof x === 'string' ? x : x && (x.name || x.agent))));
          for (const b of inputs) b.checked = set.has(b.value);
          break;
        }
        case 'select': {
          const s = v === undefined ? (field.defaultValue ?? '') : String(v);
          if (![...input.options].some((o) => o.value === s)) {
            const o = document.createElement('option');
            o.value = s; o.textContent = s;
            input.append(o);
          }
          input.value = s;
          break;
        }
        case 'vector': input.value = vectorText(v); break;
        case 'matrix': input.value = matrixText(v); break;
        default: input.value = v === undefined ? '' : (typeof v === 'number' ? numText(v) : (typeof v === 'string' ? v : JSON.stringify(v)));
      }
    }
  }

  updateVisibility() {
    for (const entry of this.controls.values()) {
      const { field, wrap } = entry;
      wrap.hidden = field.when ? !field.when(this.request) : false;
      if (wrap.hidden) continue;
      // Labels and help that depend on the request (dimensions, the sensor's outputs).
      if (typeof field.label === 'function' && entry.labelNode) {
        const t = field.label(this.request);
        entry.labelNode.textContent = field.kind === 'checkbox' ? ` ${t}` : t;
      }
      if (typeof field.help === 'function' && entry.help) entry.help.textContent = field.help(this.request);
      if (entry.buttonBox) this.fillButtons(entry);
    }
    // Hide a group whose fields are all hidden.
    for (const fs of this.container.querySelectorAll('fieldset.group')) {
      const fields = [...fs.querySelectorAll(':scope > .field')];
      fs.hidden = fields.length > 0 && fields.every((f) => f.hidden);
    }
  }

  fillButtons(entry) {
    entry.buttonBox.textContent = '';
    for (const b of entry.field.buttons(this.request)) {
      const button = document.createElement('button');
      button.type = 'button';
      button.className = 'small';
      button.textContent = b.label;
      if (b.aria) button.setAttribute('aria-label', b.aria);
      button.addEventListener('click', () => {
        b.run(this.request);
        this.inputErrors.delete(entry.field.path);
        this.clearError(entry.field.path);
        this.refresh();
        this.onChange(this.request);
      });
      entry.buttonBox.append(button);
    }
  }

  refresh() {
    this.updateVisibility();
    this.fillFields();
    this.writeRaw();
  }

  set(request) {
    this.request = structuredClone(request);
    this.inputErrors.clear();
    this.clearErrors();
    this.refresh();
    this.onChange(this.request);
  }

  // The request to send, or null (with messages shown) when a field or the
  // raw JSON does not parse.
  value() {
    if (this.rawInvalid) {
      this.showFormError('The JSON request does not parse; fix it below before sending.');
      this.raw.closest('details').open = true;
      this.raw.focus();
      return null;
    }
    if (this.inputErrors.size > 0) {
      const [path, msg] = this.inputErrors.entries().next().value;
      this.showFieldMessage(path, msg);
      this.focusField(path);
      this.showFormError('Some fields do not parse; see the messages next to them.');
      return null;
    }
    return structuredClone(this.request);
  }

  // ---- messages ----
  clearError(path) {
    const entry = this.controls.get(path);
    if (!entry) return;
    entry.error.textContent = '';
    entry.wrap.classList.remove('has-error');
    for (const i of entry.inputs) i.removeAttribute('aria-invalid');
  }

  clearErrors() {
    for (const path of this.controls.keys()) this.clearError(path);
    this.rawError.textContent = '';
    this.formError.hidden = true;
    this.formError.textContent = '';
  }

  showFieldMessage(path, message) {
    const entry = this.controls.get(path);
    if (!entry) return;
    entry.error.textContent = message;
    entry.wrap.classList.add('has-error');
    for (const i of entry.inputs) i.setAttribute('aria-invalid', 'true');
  }

  showFormError(message) {
    this.formError.textContent = message;
    this.formError.hidden = false;
  }

  focusField(path) {
    const entry = this.controls.get(path);
    if (!entry) return;
    entry.wrap.scrollIntoView({ block: 'center' });
    entry.inputs[0].focus({ preventScroll: true });
  }

  // The visible field an error pointer belongs to: the field at the pointer or
  // its nearest ancestor (/belief/cov/0/1 -> /belief/cov), else the first field
  // below it (/belief -> /belief/mean). Null when no field matches.
  fieldFor(pointer) {
    if (!pointer) return null;
    const visible = [...this.controls.values()].filter((e) => !e.wrap.hidden);
    let best = null;
    for (const e of visible) {
      const p = e.field.path;
      const aliases = [p, ...(e.field.aliases || [])];
      for (const a of aliases) {
        if ((pointer === a || pointer.startsWith(`${a}/`)) && (!best || a.length > best.len)) best = { path: p, len: a.length };
      }
    }
    if (best) return best.path;
    const below = visible.find((e) => e.field.path.startsWith(`${pointer}/`));
    return below ? below.field.path : null;
  }

  // Shows an ApiError (or any error) at its field, or above the form.
  showApiError(err) {
    this.clearErrors();
    const pointer = err && typeof err.path === 'string' ? err.path : '';
    const message = err && err.message ? err.message : String(err);
    const path = this.fieldFor(pointer);
    // The other mistakes of the same answer, each at its field.
    const others = (err && Array.isArray(err.details) ? err.details : []).filter((d) => d.path !== pointer);
    for (const d of others) {
      const at = this.fieldFor(d.path);
      if (at && at !== path) this.showFieldMessage(at, d.message);
    }
    const more = others.length ? ` The server found ${others.length} more mistake${others.length === 1 ? '' : 's'}: ${others.map((d) => `${d.message}${d.path ? ` (at ${d.path})` : ''}`).join('; ')}.` : '';
    if (path) {
      this.showFieldMessage(path, message);
      this.focusField(path);
      this.showFormError(`The server rejected the request: ${message}${pointer ? ` (at ${pointer})` : ''}. See the highlighted field${others.length ? 's' : ''}.${more}`);
    } else if (pointer) {
      // No form field for that pointer: show it at the JSON editor.
      const details = this.raw.closest('details');
      if (details) details.open = true;
      this.rawError.textContent = `${message} (at ${pointer})`;
      this.showFormError(`The server rejected the request: ${message} (at ${pointer}).${more}`);
      this.rawError.scrollIntoView({ block: 'nearest' });
      this.raw.focus({ preventScroll: true });
    } else {
      this.showFormError(`${message}${more}`);
    }
  }
}
