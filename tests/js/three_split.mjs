// Read meshtool's split layout with three.js (GLTFLoader) in Node; prints one JSON line per file.
// Usage: node three_split.mjs FILE.glb...
// docs/integration.md quotes the regions between "doc:begin NAME" and "doc:end" verbatim
// (tests/test_integration_readers.py checks that the quotes and this file agree).
//
// Node shims: none is needed for GLB files whose images are not decoded. GLTFLoader
// reads no `window`, `document` or `self` for geometry and materials, and it picks
// TextureLoader (which would need `document`) only to decode images; the plugin
// `stubImages` below answers every texture with an empty THREE.Texture instead.
// doc:begin three-load-node
import { readFile } from "node:fs/promises";
import * as THREE from "three";
import { GLTFLoader } from "three/examples/jsm/loaders/GLTFLoader.js";

// Node only: no image decoding (in a browser, leave the plugin out).
const stubImages = (parser) => ({
  name: "meshtool_stub_images",
  loadTexture: () => Promise.resolve(new THREE.Texture()),
});

async function load(file) {
  const data = await readFile(file);
  const buffer = data.buffer.slice(data.byteOffset, data.byteOffset + data.byteLength);
  const loader = new GLTFLoader().register(stubImages);
  return loader.parseAsync(buffer, "");   // gltf.scene, gltf.parser.associations
}
// doc:end

// doc:begin three-flags
// GLTFLoader: a glTF mesh with several primitives becomes a THREE.Group of THREE.Mesh, one
// per primitive. Primitive extras land in mesh.geometry.userData, mesh extras in
// mesh.userData (every Mesh of the group), material extras in mesh.material.userData.
function meshtoolGroup(mesh) {
  const flags = mesh.geometry.userData.meshtool;  // {normalize, source_primitive, faces}
  if (typeof flags?.normalize !== "boolean") return "unknown";  // not split: normalize
  return flags.normalize ? "normalize" : "skip";
}
// doc:end

// doc:begin three-skip-shader
// Meshes whose faces may skip get a variant of their material whose fragment shader takes
// the interpolated normal as it is (three's normal_fragment_begin chunk, minus normalize()).
const SKIP_CHUNK = THREE.ShaderChunk.normal_fragment_begin.replace(
  "vec3 normal = normalize( vNormal );", "vec3 normal = vNormal;");
const skipVariants = new Map();
function skipVariant(material) {
  if (!skipVariants.has(material)) {
    const variant = material.clone();
    variant.onBeforeCompile = (shader) => {
      shader.fragmentShader = shader.fragmentShader.replace(
        "#include <normal_fragment_begin>", SKIP_CHUNK);
    };
    variant.customProgramCacheKey = () => "meshtool-skip";
    skipVariants.set(material, variant);
  }
  return skipVariants.get(material);
}
function useSkipShaders(scene) {
  scene.traverse((object) => {
    if (object.isMesh && meshtoolGroup(object) === "skip") {
      object.material = skipVariant(object.material);
    }
  });
}
// doc:end

// doc:begin three-portable
// Portable layout: per-vertex float attributes; GLTFLoader lowercases custom names.
function portableFlags(mesh) {
  return mesh.geometry.attributes._normalize?.array ?? null;  // 1.0 = normalize, 3 a face
}
// doc:end

// What onBeforeCompile does to the fragment shader three would compile for this material
// (the ShaderLib source before includes are resolved, as WebGLPrograms hands it over).
function shaderCheck(material) {
  const lib = { MeshStandardMaterial: "standard", MeshPhysicalMaterial: "physical",
                MeshPhongMaterial: "phong", MeshLambertMaterial: "lambert" }[material.type];
  if (lib === undefined) return { lib: null, patched: false };
  const shader = { fragmentShader: THREE.ShaderLib[lib].fragmentShader, uniforms: {} };
  const before = shader.fragmentShader;
  material.onBeforeCompile(shader, null);
  return {
    lib,
    patched: shader.fragmentShader !== before,
    has_include: shader.fragmentShader.includes("#include <normal_fragment_begin>"),
    has_normalize_vnormal: shader.fragmentShader.includes("normalize( vNormal )"),
    has_plain_vnormal: shader.fragmentShader.includes("vec3 normal = vNormal;"),
    cache_key: material.customProgramCacheKey(),
  };
}

const ids = new Map();      // object identity -> small integer, to show what is shared
const idOf = (object) => (ids.has(object) ? ids.get(object) : ids.set(object, ids.size).get(object));

for (const file of process.argv.slice(2)) {
  const gltf = await load(file);
  const meshes = [];
  gltf.scene.traverse((object) => {
    if (!object.isMesh) return;
    const assoc = gltf.parser.associations.get(object) ?? {};
    const index = object.geometry.index;
    const portable = portableFlags(object);
    meshes.push({
      name: object.name,
      parent_is_group: object.parent?.type === "Group",
      siblings: object.parent ? object.parent.children.filter((c) => c.isMesh).length : 0,
      gltf_mesh: assoc.meshes ?? null,
      gltf_primitive: assoc.primitives ?? null,
      group: meshtoolGroup(object),
      triangles: (index ? index.count : object.geometry.attributes.position.count) / 3,
      position_id: idOf(object.geometry.attributes.position),
      index_id: index ? idOf(index) : null,
      geometry_userData: object.geometry.userData,
      mesh_userData_meshtool: object.userData.meshtool
        ? { schema: object.userData.meshtool.schema, layout: object.userData.meshtool.layout,
            primitives: object.userData.meshtool.primitives.map((p) => ({
              source_primitive: p.source_primitive, faces: p.faces,
              faces_normalize: p.faces_normalize, faces_skip: p.faces_skip })) }
        : null,
      portable: portable && { vertices: portable.length,
                              ones: portable.reduce((n, v) => n + (v === 1 ? 1 : 0), 0),
                              eta: object.geometry.attributes._eta !== undefined },
      material: { name: object.material.name, uuid: object.material.uuid,
                  type: object.material.type, userData: object.material.userData },
    });
  });
  useSkipShaders(gltf.scene);
  const after = [];
  gltf.scene.traverse((object) => {
    if (object.isMesh) after.push({ group: meshtoolGroup(object),
                                    shader: shaderCheck(object.material) });
  });
  process.stdout.write(JSON.stringify({ file, meshes, after }) + "\n");
}
