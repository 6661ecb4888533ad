#version 430 core
// meshtool reference renderer: Blinn-Phong fragment shader with the per-face normalize flag.
//
//   I = ambient kd + sum_lights intensity (kd max(N.L, 0) + ks max(N.H, 0)^shininess)
//
// (the convention of meshtool.scene and of the software renderer, meshtool/render/shade.py;
// one grey intensity, point lights not attenuated, no shadows, no textures).
//
// The flag. meshtool bakes, per triangle, `normalize` = 1 where the interpolated normal must
// be renormalized and 0 where it may be used as interpolated. On a normalize = 0 face the
// three corner normals are so close that the interpolated normal's length stays within
// 1 - bound .. 1 everywhere on the face, so every diffuse term changes by at most the
// face's `bound` (relative), which the bake kept under the budget (default 0.005, i.e.
// 1.3 of 255 levels at full intensity). A specular term is far more sensitive to |N|
// (N.H^n); when the bake was given a scene with specular materials, its specular guard set
// normalize = 1 on every face where a highlight can show. Without such a scene the flags
// are a diffuse-only guarantee.
//
// One source, three programs (the host inserts one `#define MESHTOOL_MODE n` after the
// #version line):
//   MESHTOOL_MODE 1  normalize group: always renormalize        (glTF split: the primitive
//                                                                with extras.meshtool
//                                                                .normalize == true)
//   MESHTOOL_MODE 0  skip group: never renormalize               (normalize == false; the
//                                                                saving: no rsqrt, no mul)
//   MESHTOOL_MODE 2  per-face: one draw, the flag read per triangle from a bit buffer
//                    indexed by gl_PrimitiveID (+ face_base)
// Modes 0 and 1 need no branch and no extra data: the split layout already grouped the
// faces into two primitives that share the vertex buffer, so a renderer binds one program
// per primitive. Mode 2 shows the same decision made per pixel, for formats that keep the
// flag as a face property (PLY) without a split.

#ifndef MESHTOOL_MODE
#define MESHTOOL_MODE 1
#endif

#define MAX_LIGHTS 16

uniform float kd;            // material of this draw (per primitive in glTF)
uniform float ks;
uniform float shininess;
uniform float ambient;
uniform int n_dir;                       // directional lights
uniform vec3 dir_l[MAX_LIGHTS];          // unit vector TOWARD the light (-direction)
uniform float dir_i[MAX_LIGHTS];
uniform int n_point;                     // point lights (world-space positions)
uniform vec3 pt_pos[MAX_LIGHTS];
uniform float pt_i[MAX_LIGHTS];
uniform vec3 eye;                        // camera position (perspective)
uniform vec3 view_dir;                   // unit vector toward the viewer (orthographic)
uniform bool orthographic;

#if MESHTOOL_MODE == 2
// One bit per face of this draw's index buffer, in index-buffer order: bit (f & 31) of
// word (f >> 5) is the face's normalize flag. gl_PrimitiveID counts the triangles of the
// current draw call from 0, so a draw that starts inside a larger face list passes the
// position of its first triangle as face_base. (glTF split primitives hold their faces in
// a different order than the source primitive: the flags must follow the index buffer that
// is drawn, not the source order. GL 3.3 / macOS: store the words in a usampler2D and
// texelFetch them; WebGL 2 has no gl_PrimitiveID, use the split draws there.)
layout(std430, binding = 0) readonly buffer NormalizeFlags {
    uint normalize_bits[];
};
uniform int face_base;
#endif

in vec3 v_world;
in vec3 v_normal;
out float intensity;         // linear intensity, 1 = white (not clamped)

void main() {
    vec3 n = v_normal;                   // interpolated: |n| <= 1
#if MESHTOOL_MODE == 2
    int f = face_base + gl_PrimitiveID;
    bool normalize_here = ((normalize_bits[f >> 5] >> uint(f & 31)) & 1u) != 0u;
#elif MESHTOOL_MODE == 1
    const bool normalize_here = true;
#else
    const bool normalize_here = false;
#endif
    if (normalize_here) {
        // THE renormalization the flag is about (the software renderer's "exact": a
        // division by the length; `n * inversesqrt(dot(n, n))` is the usual GPU form).
        float len = sqrt(dot(n, n));
        if (len > 0.0) n = n / len;
    }
    // normalize == 0: n is used as interpolated, |n| >= 1 - bound on this face.

    float acc = ambient * kd;
    bool specular = ks > 0.0 && (n_dir + n_point) > 0;
    vec3 v = view_dir;
    if (specular && !orthographic) {
        vec3 e = eye - v_world;
        v = e / sqrt(dot(e, e));
    }
    for (int j = 0; j < n_dir + n_point; ++j) {
        vec3 l;
        float li;
        if (j < n_dir) {
            l = dir_l[j];
            li = dir_i[j];
        } else {
            vec3 d = pt_pos[j - n_dir] - v_world;
            l = d / sqrt(dot(d, d));
            li = pt_i[j - n_dir];
        }
        float d = dot(n, l);
        if (d > 0.0) acc += li * (kd * d);
        if (specular) {
            vec3 h = l + v;
            float hl = sqrt(dot(h, h));
            if (hl > 0.0) {
                float sp = dot(n, h) / hl;   // N.H with unit H; N as above
                if (sp > 0.0) acc += li * (ks * pow(sp, shininess));
            }
        }
    }
    intensity = acc;
}
