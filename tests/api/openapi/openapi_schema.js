// Shared by the OpenAPI checks in this folder (validate.js, validate_requests.js):
// the OpenAPI 3.0 schema dialect mapped to JSON Schema for Ajv, and $ref
// resolution within the document.
'use strict';

// OpenAPI 3.0 schema object -> JSON Schema (draft-07) for Ajv.
function toJsonSchema(node) {
  if (Array.isArray(node)) return node.map(toJsonSchema);
  if (node === null || typeof node !== 'object') return node;
  const out = {};
  for (const [k, v] of Object.entries(node)) {
    if (k === 'properties' || k === 'definitions') {
      out[k] = Object.fromEntries(Object.entries(v).map(([p, s]) => [p, toJsonSchema(s)]));
    } else if (k === 'discriminator' || k === 'example' || k === 'nullable') {
      // handled below or dropped
    } else if (k === '$ref') {
      out[k] = v.replace('#/components/schemas/', '#/definitions/');
    } else {
      out[k] = toJsonSchema(v);
    }
  }
  if (node.exclusiveMinimum === true) {
    out.exclusiveMinimum = node.minimum;
    delete out.minimum;
  } else if (node.exclusiveMinimum === false) {
    delete out.exclusiveMinimum;
  }
  if (node.exclusiveMaximum === true) {
    out.exclusiveMaximum = node.maximum;
    delete out.maximum;
  } else if (node.exclusiveMaximum === false) {
    delete out.exclusiveMaximum;
  }
  if (node.nullable === true) {
    if (typeof out.type === 'string') return { ...out, type: [out.type, 'null'] };
    return { anyOf: [out, { type: 'null' }] };
  }
  return out;
}

function resolve(doc, obj) {
  while (obj && obj.$ref) {
    const parts = obj.$ref.replace(/^#\//, '').split('/');
    obj = parts.reduce((o, p) => o[p.replace(/~1/g, '/').replace(/~0/g, '~')], doc);
  }
  return obj;
}

module.exports = { toJsonSchema, resolve };
