// Fragment stage: the interpolated shaded colour (bhlut_shade.glsl, per vertex); a fragment
// of a triangle touching the horizon (alpha below 1) is discarded.
in vec4 te_colour;
out vec4 frag;

void main() {
    if (te_colour.a < 0.9999) discard;
    frag = vec4(te_colour.rgb, 1.0);
}
