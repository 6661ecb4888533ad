// Validate glTF/GLB files with the Khronos glTF-Validator; prints one JSON report per line.
// Usage: node validate.mjs FILE...   (external resources are read relative to each file)
import { readFile } from "node:fs/promises";
import path from "node:path";
import validator from "gltf-validator";

for (const file of process.argv.slice(2)) {
  const data = new Uint8Array(await readFile(file));
  const dir = path.dirname(file);
  let report;
  try {
    report = await validator.validateBytes(data, {
      uri: path.basename(file),
      maxIssues: 1000,
      externalResourceFunction: (uri) =>
        readFile(path.join(dir, decodeURIComponent(uri))).then((b) => new Uint8Array(b)),
    });
  } catch (err) {
    report = { fatal: String(err) };
  }
  const issues = report.issues || {};
  const messages = (issues.messages || []).map((m) => ({
    code: m.code, severity: m.severity, pointer: m.pointer, message: m.message,
  }));
  process.stdout.write(JSON.stringify({
    file, fatal: report.fatal || null, numErrors: issues.numErrors ?? null,
    numWarnings: issues.numWarnings ?? null, messages,
  }) + "\n");
}
