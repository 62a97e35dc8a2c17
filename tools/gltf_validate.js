// Runs the Khronos glTF-Validator on each file given and prints one JSON report per line.
// Usage: node tools/gltf_validate.js FILE...
'use strict';
const fs = require('fs');
const path = require('path');
const validator = require('gltf-validator');

async function validate(file) {
  const data = new Uint8Array(fs.readFileSync(file));
  const dir = path.dirname(file);
  const report = await validator.validateBytes(data, {
    uri: path.basename(file),
    maxIssues: 0,
    externalResourceFunction: (uri) => new Promise((resolve, reject) => {
      const target = path.resolve(dir, decodeURIComponent(uri));
      fs.readFile(target, (err, bytes) => (err ? reject(err.toString()) : resolve(new Uint8Array(bytes))));
    }),
  });
  const messages = report.issues.messages.map((m) => ({
    code: m.code, severity: m.severity, message: m.message, pointer: m.pointer,
  }));
  return {
    file, errors: report.issues.numErrors, warnings: report.issues.numWarnings, messages,
  };
}

(async () => {
  let failed = false;
  for (const file of process.argv.slice(2)) {
    try {
      console.log(JSON.stringify(await validate(file)));
    } catch (err) {
      failed = true;
      console.log(JSON.stringify({ file, errors: -1, fatal: String(err) }));
    }
  }
  process.exitCode = failed ? 1 : 0;
})();
