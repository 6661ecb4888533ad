#version 430 core
// meshtool reference renderer: vertex shader shared by every draw of a baked mesh.
//
// Both primitives of a glTF "split" pair (normalize group and skip group) use the SAME
// vertex buffer (the file's POSITION and NORMAL accessors); only the index buffers differ.
// Nothing here depends on the normalize flag: the flag only changes the fragment shader.

uniform mat4 mvp;            // projection * view * model
uniform mat4 model;          // node world matrix (identity for a PLY)
uniform mat3 normal_matrix;  // inverse transpose of model's 3x3, divided by its uniform
                             // scale so that it keeps the length of a normal. Keeping the
                             // length matters: the skip group relies on the interpolated
                             // normal being *nearly* unit, which holds for the unit normals
                             // stored in the file and for their rotations, not for normals
                             // scaled by a node's scale. (Under a non-uniform scale meshtool
                             // bakes every face as normalize = 1, so no face skips there.)

in vec3 in_position;         // POSITION (float32)
in vec3 in_normal;           // NORMAL: float32 unit vectors, exactly the values the flags
                             // were computed from (never re-quantize them: the flags hold
                             // for these normals only)

invariant gl_Position;       // the same coverage from every program using this shader

out vec3 v_world;            // world-space position (point lights, per-pixel view vector)
out vec3 v_normal;           // world-space normal, interpolated perspective-correctly and
                             // NOT normalized here: normalizing per vertex does not make
                             // the interpolated normal unit; that is the fragment's job

void main() {
    vec4 w = model * vec4(in_position, 1.0);
    v_world = w.xyz;
    v_normal = normal_matrix * in_normal;
    gl_Position = mvp * vec4(in_position, 1.0);
}
