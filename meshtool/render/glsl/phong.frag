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
// One source, five programs (the host inserts one `#define MESHTOOL_MODE n` after the
// #version line, and for mode 3 one `#define MESHTOOL_TIER m`):
//   MESHTOOL_MODE 1  normalize group: always renormalize        (glTF split: the primitive
//                                                                with extras.meshtool
//                                                                .normalize == true)
//   MESHTOOL_MODE 0  skip group: never renormalize               (normalize == false; the
//                                                                saving: no rsqrt, no mul)
//   MESHTOOL_MODE 2  per-face: one draw, the flag read per triangle from a bit buffer
//                    indexed by gl_PrimitiveID (+ face_base)
//   MESHTOOL_MODE 3  one tier class (issue 16): the class's method MESHTOOL_TIER, one of
//                    the METHOD_* codes below (glTF split: the primitive with
//                                     extras.meshtool.tier == that method's name)
//   MESHTOOL_MODE 4  per-face tiers: one draw, the class's method code read per triangle
//                    from a byte buffer indexed by gl_PrimitiveID (+ face_base)
// Modes 0, 1 and 3 need no branch and no extra data: the split layout already grouped the
// faces into primitives that share the vertex buffer, so a renderer binds one program
// per primitive. Modes 2 and 4 show the same decision made per pixel, for formats that keep
// the flag or the class as a face property (PLY) without a split.
//
// Tier classes. Instead of skip-or-normalize, meshtool can bake per face the cheapest of
// several normalizations whose PROVEN worst error over the face fits the budget. Over a face
// the interpolated length |n| lies in [1 - s, 1 + x] (s: the face's shortfall bound, x: how
// far a corner normal is longer than 1; b = max(s, x) is the baked `bound`), and each method
// scales n by a function of x = dot(n, n), so its length error is a function of |n|:
//   METHOD_NONE    n                                  error <= b
//   METHOD_NEWTON  n (3 - x) / 2   one Newton step    error <= max(b^2 (3 - b) / 2,
//                  of 1/sqrt(x) from 1                                x^2 (3 + x) / 2)
//                                                     (about 1.5 b^2: 3.8e-5 at b = 0.005)
//   METHOD_TAYLOR  n (1 - d/2 + 3/8 d^2), d = x - 1   error <= max(b^3 (20 - 15 b + 3 b^2) / 8,
//                  (Lyon's Taylor form)                         x^3 (20 + 15 x + 3 x^2) / 8)
//   METHOD_EXACT   n / |n|                            error 0
//   METHOD_RSQRT   n * inversesqrt(x)                 error 0 up to inversesqrt's rounding
// (docs/numerics.md proves the bounds; meshtool/kernels/tiers.py computes them). Newton and
// Taylor need no MUFU instruction (no rsqrt, no division): on a GPU they are a few FMAs.
#define METHOD_NONE 0
#define METHOD_NEWTON 1
#define METHOD_TAYLOR 2
#define METHOD_EXACT 3
#define METHOD_RSQRT 4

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
#elif MESHTOOL_MODE == 4
// One byte per face of this draw's index buffer, in index-buffer order: byte (f & 3) of
// word (f >> 2) is the METHOD_* code of the face's class (same ordering rules as mode 2).
layout(std430, binding = 0) readonly buffer TierCodes {
    uint tier_codes[];
};
uniform int face_base;
#endif

// The normalization of a class. Called with a constant method (modes 0, 1, 3) the
// compiler keeps only that branch.
vec3 normalize_by(int method, vec3 n) {
    if (method == METHOD_EXACT) {
        // THE renormalization (the software renderer's "exact": a division by the length;
        // `n * inversesqrt(dot(n, n))` is the usual GPU form, METHOD_RSQRT).
        float len = sqrt(dot(n, n));
        return len > 0.0 ? n / len : n;
    }
    if (method == METHOD_NEWTON) {
        return n * ((3.0 - dot(n, n)) * 0.5);
    }
    if (method == METHOD_TAYLOR) {
        float d = dot(n, n) - 1.0;
        return n * (1.0 - d * 0.5 + 0.375 * (d * d));
    }
    if (method == METHOD_RSQRT) {
        return n * inversesqrt(dot(n, n));
    }
    return n;                            // METHOD_NONE: |n| >= 1 - bound on this face
}

in vec3 v_world;
in vec3 v_normal;
out float intensity;         // linear intensity, 1 = white (not clamped)

void main() {
    vec3 n = v_normal;                   // interpolated: |n| <= 1
#if MESHTOOL_MODE == 2
    int f = face_base + gl_PrimitiveID;
    bool normalize_here = ((normalize_bits[f >> 5] >> uint(f & 31)) & 1u) != 0u;
    int method = normalize_here ? METHOD_EXACT : METHOD_NONE;
#elif MESHTOOL_MODE == 4
    int f = face_base + gl_PrimitiveID;
    int method = int((tier_codes[f >> 2] >> (8u * uint(f & 3))) & 255u);
#elif MESHTOOL_MODE == 3
    const int method = MESHTOOL_TIER;
#elif MESHTOOL_MODE == 1
    const int method = METHOD_EXACT;     // normalize group
#else
    const int method = METHOD_NONE;      // skip group: n used as interpolated
#endif
    n = normalize_by(method, n);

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
