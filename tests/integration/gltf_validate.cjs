// Runs the Khronos glTF validator on a GLB and prints {errors, warnings, messages} as JSON.
//   NODE_PATH=tools/node_modules node tests/integration/gltf_validate.cjs FILE.glb
const fs = require('fs');
const validator = require('gltf-validator');
const data = new Uint8Array(fs.readFileSync(process.argv[2]));
validator.validateBytes(data, { maxIssues: 100 }).then((r) => {
  const bad = r.issues.messages.filter((m) => m.severity === 0).slice(0, 10);
  console.log(JSON.stringify({ errors: r.issues.numErrors, warnings: r.issues.numWarnings, messages: bad }));
}).catch((e) => { console.error(String(e)); process.exit(2); });
