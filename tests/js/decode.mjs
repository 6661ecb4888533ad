// Decode a glTF's EXT_meshopt_compression / KHR_draco_mesh_compression as a renderer's loader
// does, and write it back without them: node decode.mjs IN OUT.glb (scripts/survival.py, after
// gltf-transform optimize, whose default compresses with meshopt).
import { NodeIO } from "@gltf-transform/core";
import { ALL_EXTENSIONS } from "@gltf-transform/extensions";
import draco3d from "draco3dgltf";
import { MeshoptDecoder } from "meshoptimizer";

await MeshoptDecoder.ready;
const io = new NodeIO().registerExtensions(ALL_EXTENSIONS).registerDependencies({
  "meshopt.decoder": MeshoptDecoder, "draco3d.decoder": await draco3d.createDecoderModule(),
});
const [src, dst] = process.argv.slice(2);
const document = await io.read(src);
for (const ext of document.getRoot().listExtensionsUsed()) {
  if (["EXT_meshopt_compression", "KHR_meshopt_compression", "KHR_draco_mesh_compression"]
      .includes(ext.extensionName)) ext.dispose();
}
await io.write(dst, document);
