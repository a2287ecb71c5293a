// Fragment stage: the interpolated shaded colour (bhlut_shade.glsl, per vertex); a fragment
// of a triangle touching the horizon (alpha below 1), or on a closed model's back side, is
// discarded.
in vec4 te_colour;
in float te_facing;             // bhlut_facing: negative on a closed model's back side
out vec4 frag;

void main() {
    if (te_colour.a < 0.9999 || te_facing < 0.0) discard;
    frag = vec4(te_colour.rgb, 1.0);
}
