#!/usr/bin/env node
// Checks efeplan's OpenAPI document:
//  1. @apidevtools/swagger-parser validates it against the OpenAPI 3.0 schema
//     and resolves every $ref;
//  2. every operation of the v1 contract (api.md) is present;
//  3. every example in the document (request and response) and every sample
//     response produced by efeplan-openapi-dump --samples is valid against the
//     schema the document gives for it (checked with Ajv after mapping the
//     OpenAPI 3.0 schema dialect to JSON Schema: nullable, boolean
//     exclusiveMinimum, discriminator).
// Usage: node validate.js FILE   (FILE from efeplan-openapi-dump --samples)
'use strict';

const fs = require('fs');
const SwaggerParser = require('@apidevtools/swagger-parser');
const Ajv = require('ajv');

const REQUIRED = [
  ['get', '/healthz'], ['get', '/v1/version'], ['get', '/v1/openapi.json'],
  ['post', '/v1/filter'], ['post', '/v1/efe'], ['post', '/v1/plan'], ['post', '/v1/landscape'],
  ['post', '/v1/runs'], ['get', '/v1/runs'], ['get', '/v1/runs/{id}'], ['delete', '/v1/runs/{id}'],
  ['get', '/v1/runs/{id}/trajectories'], ['get', '/metrics'], ['get', '/'],
];

function clone(x) { return JSON.parse(JSON.stringify(x)); }

const { toJsonSchema, resolve } = require('./openapi_schema');

async function main() {
  const file = process.argv[2];
  if (!file) {
    console.error('usage: node validate.js FILE');
    process.exit(2);
  }
  const input = JSON.parse(fs.readFileSync(file, 'utf8'));
  const doc = input.document || input;
  const samples = input.samples || [];
  let failures = 0;
  let checks = 0;
  const fail = (msg) => { failures += 1; console.error('FAIL ' + msg); };

  // 1. The standard validator.
  try {
    await SwaggerParser.validate(clone(doc));
    checks += 1;
    console.log('ok swagger-parser: valid OpenAPI ' + doc.openapi);
  } catch (e) {
    fail('swagger-parser: ' + e.message);
  }

  // 2. Every operation of the contract.
  for (const [method, path] of REQUIRED) {
    checks += 1;
    if (!doc.paths || !doc.paths[path] || !doc.paths[path][method]) {
      fail(`missing operation ${method.toUpperCase()} ${path}`);
    }
  }

  // 3. Examples and samples against their schemas.
  const ajv = new Ajv({ strict: false, allErrors: true, validateFormats: false });
  ajv.addSchema({ $id: 'efeplan', definitions: toJsonSchema(doc.components.schemas) });
  const validatorFor = (schema) => {
    if (schema.$ref && schema.$ref.startsWith('#/components/schemas/')) {
      return ajv.getSchema('efeplan#/definitions/' + schema.$ref.split('/').pop());
    }
    return ajv.compile(toJsonSchema(schema));
  };
  const check = (what, schema, value) => {
    checks += 1;
    const validate = validatorFor(schema);
    if (!validate) {
      fail(`${what}: its schema does not resolve`);
      return;
    }
    if (!validate(value)) {
      fail(`${what}: ${ajv.errorsText(validate.errors, { separator: '; ' })}`);
    } else {
      console.log(`ok ${what}`);
    }
  };
  let examples = 0;
  for (const [path, item] of Object.entries(doc.paths)) {
    for (const [method, op] of Object.entries(item)) {
      if (method === 'parameters') continue;
      const body = op.requestBody && resolve(doc, op.requestBody).content['application/json'];
      if (body && body.example !== undefined) {
        examples += 1;
        check(`example request ${method.toUpperCase()} ${path}`, body.schema, body.example);
      }
      for (const [status, r] of Object.entries(op.responses || {})) {
        const resp = resolve(doc, r);
        const media = resp.content && resp.content['application/json'];
        if (media && media.example !== undefined) {
          examples += 1;
          check(`example response ${status} ${method.toUpperCase()} ${path}`, media.schema, media.example);
        }
      }
    }
  }
  if (examples < 8) fail(`expected examples for every POST endpoint, found ${examples}`);
  for (const s of samples) {
    const op = doc.paths[s.path] && doc.paths[s.path][s.method];
    const r = op && op.responses && op.responses[s.status];
    if (!r) {
      fail(`sample ${s.status} ${s.method.toUpperCase()} ${s.path}: the document has no such response`);
      continue;
    }
    const media = resolve(doc, r).content['application/json'];
    check(`sample ${s.status} ${s.method.toUpperCase()} ${s.path}`, media.schema, s.body);
  }

  console.log(`${checks - failures} passed, ${failures} failed`);
  process.exit(failures === 0 ? 0 : 1);
}

main().catch((e) => {
  console.error(e);
  process.exit(1);
});
