// A full-screen triangle for the background pass.
void main() {
    vec2 q = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2)) * 2.0 - 1.0;
    gl_Position = vec4(q, 1.0, 1.0);
}
