#version 430 core
// meshtool reference renderer, test aid (not for shipping): writes which triangle won each
// pixel, so that the GL image can be compared with the software renderer pixel by pixel on
// the pixels where both drew the same face. draw_base = triangles of the earlier draws.
uniform int draw_base;
out int face_id;
void main() {
    face_id = draw_base + gl_PrimitiveID;
}
