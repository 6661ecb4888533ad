// Read meshtool's features layout with gltf-transform's implementations of EXT_mesh_features
// and EXT_structural_metadata (@gltf-transform/extensions: EXTMeshFeatures,
// EXTStructuralMetadata); prints one JSON line per file: per triangle primitive (in document
// order) its feature-ID sets, the per-face feature ID of its triangles (-1 where the three
// corners disagree) and its property attributes as the schema declares them.
// Usage: node features_read.mjs [--write OUT_DIR] FILE...
//   --write: also write each document back (gltf-transform's writer) as OUT_DIR/<name>.glb
// docs/integration.md quotes the region between "doc:begin NAME" and "doc:end" verbatim.
import { mkdir, readFile } from "node:fs/promises";
import path from "node:path";
import { NodeIO } from "@gltf-transform/core";
import { ALL_EXTENSIONS } from "@gltf-transform/extensions";

const io = new NodeIO().registerExtensions(ALL_EXTENSIONS);

// doc:begin features-read
// Per face, meshtool's flag from the feature-ID set labelled "meshtool_normalize"
// (1 = normalize, 0 = may skip; the three corners of a face hold the same ID).
function faceFeatureIds(prim) {
  const features = prim.getExtension("EXT_mesh_features");
  const set = features?.listFeatureIDs().find((f) => f.getLabel() === "meshtool_normalize");
  if (!set) return null;
  const ids = prim.getAttribute(`_FEATURE_ID_${set.getAttribute()}`).getArray();
  const indices = prim.getIndices()?.getArray();
  const corners = indices ? indices.length : ids.length;
  const out = new Int32Array(corners / 3);
  for (let c = 0; c < corners; c += 3) {
    const [a, b, d] = [0, 1, 2].map((k) => ids[indices ? indices[c + k] : c + k]);
    out[c / 3] = a === b && b === d ? a : -1;
  }
  return out;
}
// doc:end

function propertyAttributes(document, prim) {
  const meta = prim.getExtension("EXT_structural_metadata");
  const schema = document.getRoot().getExtension("EXT_structural_metadata")?.getSchema();
  return (meta?.listPropertyAttributes() ?? []).map((pa) => {
    const cls = schema?.getClass(pa.getClass());
    const props = {};
    for (const key of pa.listPropertyKeys()) {
      const attr = pa.getProperty(key).getAttribute();
      const def = cls?.getProperty(key);
      props[key] = { attribute: attr, type: def?.getType() ?? null,
                     componentType: def?.getComponentType() ?? null,
                     count: prim.getAttribute(attr)?.getCount() ?? null };
    }
    return { class: pa.getClass(), schemaId: schema?.getId() ?? null, properties: props };
  });
}

const args = process.argv.slice(2);
let writeDir = null;
if (args[0] === "--write") { writeDir = args[1]; args.splice(0, 2); await mkdir(writeDir, { recursive: true }); }
for (const file of args) {
  let document;
  try {
    document = await io.read(file);
  } catch (err) {        // e.g. an image kept as an external reference it cannot find
    process.stdout.write(JSON.stringify({ file, error: String(err.message) }) + "\n");
    continue;
  }
  const prims = [];
  document.getRoot().listMeshes().forEach((mesh, mi) => mesh.listPrimitives().forEach((prim, pi) => {
    if (prim.getMode() !== 4) return;
    const sets = prim.getExtension("EXT_mesh_features")?.listFeatureIDs().map((f) => ({
      label: f.getLabel(), featureCount: f.getFeatureCount(), attribute: f.getAttribute() })) ?? [];
    const ids = faceFeatureIds(prim);
    prims.push({ mesh: mi, primitive: pi, sets, faceIds: ids ? Array.from(ids) : null,
                 propertyAttributes: propertyAttributes(document, prim) });
  }));
  let written = null;
  if (writeDir) {
    written = path.join(writeDir, path.basename(file).replace(/\.(gltf|glb)$/i, "") + ".glb");
    await io.write(written, document);
  }
  const used = document.getRoot().listExtensionsUsed().map((e) => e.extensionName);
  process.stdout.write(JSON.stringify({ file, extensionsUsed: used, primitives: prims, written }) + "\n");
}
