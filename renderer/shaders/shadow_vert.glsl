// The hole's shadow as polygons at the far plane (positions in normalised device coordinates,
// from `renderer.pipeline.shadow_polygons`): a fan inside the shadow's edge and a band across it.
in vec2 bhlut_ndc;
void main() {
    gl_Position = vec4(bhlut_ndc, 1.0, 1.0);
}
