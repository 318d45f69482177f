// The dashboard's only way to the server: JSON over the v1 API.
//
// Errors come back as ApiError carrying the contract's
// {"error": {"code", "message", "path"}} so views can show the message next to
// the field that the JSON pointer names. A 401 asks the user for the API key
// once (one dialog even when several requests fail together), keeps it in
// sessionStorage and retries with `Authorization: Bearer <key>`.

const KEY_STORAGE = 'efeplan.apiKey';

export class ApiError extends Error {
  constructor(status, code, message, path = '', details = []) {
    super(message);
    this.name = 'ApiError';
    this.status = status;
    this.code = code;
    this.path = path;
    // A 422 lists every independent mistake ({code, message, path}), the first being this one.
    this.details = details;
  }
}

let keyRequest = null;  // the pending key dialog, shared by concurrent 401s
let memoryKey = '';     // the key when sessionStorage is unavailable

function storedKey() {
  try { return sessionStorage.getItem(KEY_STORAGE) || ''; } catch { return ''; }
}

function storeKey(key) {
  try {
    if (key) sessionStorage.setItem(KEY_STORAGE, key);
    else sessionStorage.removeItem(KEY_STORAGE);
  } catch { /* storage disabled: the key lives only in this page */ }
  memoryKey = key;
}

function currentKey() { return storedKey() || memoryKey; }

// Opens the key dialog; resolves to the key, or '' when the user cancels.
function askForKey(rejected) {
  if (keyRequest) return keyRequest;
  const dialog = document.getElementById('key-dialog');
  const input = document.getElementById('key-input');
  const text = document.getElementById('key-dialog-text');
  const form = document.getElementById('key-form');
  const cancel = document.getElementById('key-cancel');
  text.textContent = rejected
    ? 'The server did not accept the API key. Enter it again; it is kept for this browser session only.'
    : 'This efeplan server requires an API key. It is kept for this browser session only.';
  input.value = '';
  keyRequest = new Promise((resolve) => {
    const finish = (key) => {
      form.removeEventListener('submit', onSubmit);
      cancel.removeEventListener('click', onCancel);
      dialog.removeEventListener('cancel', onCancel);
      if (dialog.open) dialog.close();
      keyRequest = null;
      resolve(key);
    };
    const onSubmit = (ev) => { ev.preventDefault(); finish(input.value.trim()); };
    const onCancel = (ev) => { ev.preventDefault(); finish(''); };
    form.addEventListener('submit', onSubmit);
    cancel.addEventListener('click', onCancel);
    dialog.addEventListener('cancel', onCancel);
    dialog.showModal();
    input.focus();
  });
  return keyRequest;
}

async function send(method, url, body, signal) {
  const headers = { Accept: 'application/json' };
  if (body !== undefined) headers['Content-Type'] = 'application/json';
  const key = currentKey();
  if (key) headers.Authorization = `Bearer ${key}`;
  try {
    return await fetch(url, {
      method, headers, signal,
      body: body === undefined ? undefined : JSON.stringify(body),
    });
  } catch (e) {
    if (e && e.name === 'AbortError') throw e;
    throw new ApiError(0, 'network', `The server could not be reached (${e.message}).`);
  }
}

// api('POST', 'v1/plan', body) -> parsed JSON (null for an empty body).
export async function api(method, url, body, { signal } = {}) {
  let res = await send(method, url, body, signal);
  // Ask for a key at most once per failing request: a second 401 is final.
  if (res.status === 401) {
    const hadKey = Boolean(currentKey());
    const key = await askForKey(hadKey);
    if (key) {
      storeKey(key);
      res = await send(method, url, body, signal);
    }
  }
  const text = await res.text();
  let data = null;
  if (text) {
    try { data = JSON.parse(text); } catch { data = null; }
  }
  if (!res.ok) {
    const e = data && typeof data === 'object' ? data.error : null;
    if (res.status === 401) storeKey('');
    throw new ApiError(
      res.status,
      (e && e.code) || `http_${res.status}`,
      (e && e.message) || `The server answered ${res.status} ${res.statusText || ''}`.trim(),
      (e && typeof e.path === 'string') ? e.path : '',
      (e && Array.isArray(e.details)) ? e.details.filter((d) => d && typeof d.message === 'string') : []);
  }
  if (text && data === null) {
    throw new ApiError(res.status, 'bad_response', 'The server answered with something that is not JSON.');
  }
  return data;
}

export function describeError(err) {
  if (err instanceof ApiError) {
    const where = err.path ? ` (at ${err.path})` : '';
    const status = err.status ? `${err.status} ${err.code}` : err.code;
    return `${err.message}${where} [${status}]`;
  }
  return String(err && err.message ? err.message : err);
}
