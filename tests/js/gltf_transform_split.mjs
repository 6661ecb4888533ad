// Read meshtool's split layout with gltf-transform (@gltf-transform/core + functions) and apply
// common transforms; prints one JSON line per file: the layout as read, after each transform,
// and the per-face flags decoded from the mesh records.
// Usage: node gltf_transform_split.mjs FILE.glb...
// docs/integration.md quotes the regions between "doc:begin NAME" and "doc:end" verbatim
// (tests/test_integration_readers.py checks that the quotes and this file agree).
// doc:begin gltf-transform-read
import { readFile } from "node:fs/promises";
import { Logger, NodeIO } from "@gltf-transform/core";
import { ALL_EXTENSIONS } from "@gltf-transform/extensions";
import { dedup, join, prune, simplify, weld } from "@gltf-transform/functions";
import { MeshoptSimplifier } from "meshoptimizer";   // for simplify only

const io = new NodeIO().registerExtensions(ALL_EXTENSIONS);

function splitLayout(document) {
  const root = document.getRoot();
  return root.listMeshes().map((mesh) => ({
    name: mesh.getName(),
    record: mesh.getExtras().meshtool,          // schema, layout, per source primitive counts
    primitives: mesh.listPrimitives().map((prim) => ({
      flags: prim.getExtras().meshtool,         // {normalize, source_primitive, faces}
      material: prim.getMaterial()?.getName() ?? null,
      materialFlags: prim.getMaterial()?.getExtras().meshtool ?? null,  // {normalize: true}
      triangles: prim.getMode() === 4
        ? (prim.getIndices() ?? prim.getAttribute("POSITION")).getCount() / 3 : null,
      positionAccessor: root.listAccessors().indexOf(prim.getAttribute("POSITION")),
    })),
  }));
}
// doc:end
io.setLogger(new Logger(Logger.Verbosity.WARN));  // transforms log to stdout otherwise

// doc:begin gltf-transform-flags
// Per source primitive, the flag of every face in the source face order (1 = normalize):
// output face k (normalize group first, then the skip group) is source face face_order[k].
function sourceFlags(mesh) {
  return mesh.getExtras().meshtool.primitives.map((p) => {
    if (!p.faces) return null;                  // points or lines: no faces
    const bytes = Uint8Array.from(Buffer.from(p.face_order, "base64"));
    const order = new Uint32Array(bytes.buffer);
    const flags = new Uint8Array(p.faces);
    for (let k = 0; k < p.faces_normalize; k++) flags[order[k]] = 1;
    return flags;
  });
}
// doc:end

// doc:begin gltf-transform-portable
// Portable layout: every vertex carries its face's flag in _NORMALIZE (1.0 = normalize).
function portableFacesNormalize(prim) {
  const flags = prim.getAttribute("_NORMALIZE")?.getArray();
  if (!flags) return null;
  const indices = prim.getIndices()?.getArray();          // weld and join add indices
  const corners = indices ? indices.length : flags.length;
  let n = 0;
  for (let c = 0; c < corners; c += 3) n += flags[indices ? indices[c] : c] === 1 ? 1 : 0;
  return n;
}
// doc:end

function uploadVertices(document) {
  // distinct vertex accessors in use, counted once each (what a GPU upload holds)
  const seen = new Set();
  let n = 0;
  for (const mesh of document.getRoot().listMeshes()) {
    for (const prim of mesh.listPrimitives()) {
      const pos = prim.getAttribute("POSITION");
      if (pos && !seen.has(pos)) { seen.add(pos); n += pos.getCount(); }
    }
  }
  return n;
}

function describe(document) {
  const prims = document.getRoot().listMeshes().map((mesh) => mesh.listPrimitives());
  const meshes = splitLayout(document).map((m, i) => ({
    ...m,
    primitives: m.primitives.map((p, j) => ({
      ...p, portableFacesNormalize: portableFacesNormalize(prims[i][j]) })),
    record: m.record ? { schema: m.record.schema, layout: m.record.layout,
                         primitives: m.record.primitives.map((p) => ({
                           source_primitive: p.source_primitive, faces: p.faces,
                           faces_normalize: p.faces_normalize, faces_skip: p.faces_skip })) }
                     : null,
  }));
  return { meshes, materials: document.getRoot().listMaterials().length,
           vertices: uploadVertices(document) };
}

// doc:begin gltf-transform-transforms
// Drop every trace of the flags from the materials (what a tool that strips extras and
// names does): dedup then merges each clone into its original and join merges the groups.
function stripMaterialExtras() {
  return (document) => {
    for (const material of document.getRoot().listMaterials()) {
      material.setExtras({});
      material.setName("");
    }
  };
}

await MeshoptSimplifier.ready;
const TRANSFORMS = {
  prune: () => [prune()],
  dedup: () => [dedup()],
  join: () => [join()],
  weld: () => [weld()],
  simplify: () => [weld(), simplify({ simplifier: MeshoptSimplifier, ratio: 0.5, error: 0.01 })],
  strip_dedup_join: () => [stripMaterialExtras(), dedup(), join()],
};
// each: document = await io.readBinary(bytes); await document.transform(...TRANSFORMS[name]());
// doc:end

for (const file of process.argv.slice(2)) {
  const bytes = new Uint8Array(await readFile(file));
  let document;
  try {
    document = await io.readBinary(bytes);
  } catch (err) {        // e.g. an image kept as an external reference in a GLB
    process.stdout.write(JSON.stringify({ file, error: String(err.message) }) + "\n");
    continue;
  }
  const out = { file, before: describe(document), after: {},
                flags: document.getRoot().listMeshes().map((mesh) =>
                  mesh.getExtras().meshtool?.layout === "split"
                    ? sourceFlags(mesh).map((f) => (f ? f.join("") : null)) : null) };
  for (const [name, make] of Object.entries(TRANSFORMS)) {
    const doc = await io.readBinary(bytes);
    try {
      await doc.transform(...make());
    } catch (err) {      // e.g. meshoptimizer's assertion on POINTS primitives (simplify)
      out.after[name] = { error: String(err.message) };
      continue;
    }
    // and back to bytes and in again: what a pipeline writing the result would keep
    out.after[name] = describe(await io.readBinary(await io.writeBinary(doc)));
  }
  process.stdout.write(JSON.stringify(out) + "\n");
}
