#!/usr/bin/env node
// Checks recorded requests against efeplan's OpenAPI document: every request
// a client sent must be an operation of the document (method and path
// template), with only the query parameters that operation declares, each
// valid against its schema (query values arrive as text and are read as the
// schema's type, as a server would), every required parameter present, a
// body exactly where the operation has a requestBody, and the body valid
// against its schema (Ajv, the OpenAPI 3.0 dialect mapped by
// openapi_schema.js). Prints "ok"/"FAIL" a request and "N passed, N failed".
// Usage: node validate_requests.js FILE
//   FILE: {"document": <OpenAPI document>, "requests": [{"method", "path",
//          "query": {name: value}, "body": <JSON or null>}]}
'use strict';

const fs = require('fs');
const Ajv = require('ajv');
const { toJsonSchema, resolve } = require('./openapi_schema');

// The template of `doc.paths` that a concrete path fits, with the values of
// its {name} segments; literal templates win over templated ones.
function findPath(doc, path) {
  const segs = path.split('/');
  let best = null;
  for (const template of Object.keys(doc.paths)) {
    const ts = template.split('/');
    if (ts.length !== segs.length) continue;
    const params = {};
    let literal = 0;
    let ok = true;
    for (let i = 0; i < ts.length && ok; i += 1) {
      const m = /^\{(.+)\}$/.exec(ts[i]);
      if (m) {
        if (segs[i] === '') ok = false;
        params[m[1]] = decodeURIComponent(segs[i]);
      } else if (ts[i] === segs[i]) {
        literal += 1;
      } else {
        ok = false;
      }
    }
    if (ok && (!best || literal > best.literal)) best = { template, params, literal };
  }
  return best;
}

// A query or path value (text on the wire) read as its schema's type.
function coerce(value, schema) {
  if (typeof value !== 'string') return value;
  const type = schema && schema.type;
  if ((type === 'integer' || type === 'number') && /^-?\d+(\.\d+)?([eE][+-]?\d+)?$/.test(value)) {
    return Number(value);
  }
  if (type === 'boolean' && (value === 'true' || value === 'false')) return value === 'true';
  return value;
}

function main() {
  const file = process.argv[2];
  if (!file) {
    console.error('usage: node validate_requests.js FILE');
    process.exit(2);
  }
  const input = JSON.parse(fs.readFileSync(file, 'utf8'));
  const doc = input.document;
  const ajv = new Ajv({ strict: false, allErrors: true, validateFormats: false });
  ajv.addSchema({ $id: 'efeplan', definitions: toJsonSchema(doc.components.schemas) });
  const validatorFor = (schema) => {
    if (schema.$ref && schema.$ref.startsWith('#/components/schemas/')) {
      return ajv.getSchema('efeplan#/definitions/' + schema.$ref.split('/').pop());
    }
    return ajv.compile(toJsonSchema(schema));
  };
  let passed = 0;
  let failed = 0;
  for (const r of input.requests) {
    const what = `${r.method} ${r.path}` +
      (r.query && Object.keys(r.query).length ? '?' + new URLSearchParams(r.query) : '');
    const problems = [];
    const found = findPath(doc, r.path);
    const op = found && doc.paths[found.template][r.method.toLowerCase()];
    if (!op) {
      problems.push('no such operation in the document');
    } else {
      const declared = {};
      for (const p of [...(doc.paths[found.template].parameters || []), ...(op.parameters || [])]) {
        const param = resolve(doc, p);
        declared[`${param.in}:${param.name}`] = param;
      }
      for (const [name, value] of Object.entries(found.params)) {
        const param = declared[`path:${name}`];
        if (!param) problems.push(`path parameter {${name}} is not declared`);
      }
      const query = r.query || {};
      for (const [name, value] of Object.entries(query)) {
        const param = declared[`query:${name}`];
        if (!param) {
          problems.push(`query parameter '${name}' is not declared`);
          continue;
        }
        const validate = validatorFor(param.schema || {});
        if (!validate(coerce(String(value), param.schema))) {
          problems.push(`query parameter '${name}': ${ajv.errorsText(validate.errors)}`);
        }
      }
      for (const param of Object.values(declared)) {
        if (param.in === 'query' && param.required && !(param.name in query)) {
          problems.push(`required query parameter '${param.name}' is missing`);
        }
      }
      const rb = op.requestBody && resolve(doc, op.requestBody);
      const hasBody = r.body !== null && r.body !== undefined;
      if (!rb && hasBody) problems.push('a body where the operation has none');
      if (rb && rb.required && !hasBody) problems.push('the required body is missing');
      if (rb && hasBody) {
        const media = rb.content && rb.content['application/json'];
        const validate = media && validatorFor(media.schema);
        if (!validate) {
          problems.push('the body schema does not resolve');
        } else if (!validate(r.body)) {
          problems.push('body: ' + ajv.errorsText(validate.errors, { separator: '; ' }));
        }
      }
    }
    if (problems.length === 0) {
      passed += 1;
      console.log(`ok ${what}`);
    } else {
      failed += 1;
      console.error(`FAIL ${what}: ${problems.join('; ')}`);
    }
  }
  if (input.requests.length === 0) {
    failed += 1;
    console.error('FAIL no requests were recorded');
  }
  console.log(`${passed} passed, ${failed} failed`);
  process.exit(failed === 0 ? 0 : 1);
}

main();
