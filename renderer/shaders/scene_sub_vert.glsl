// Vertex stage of the compute tessellator's draw (scene_subdivide.glsl): each generated vertex
// was looked up, projected and shaded by the compute passes; this stage only takes it, as
// vertex attributes (clip position, shaded colour, facing: this driver's vertex fetch is
// vectorised, a buffer load in the stage runs lane by lane).
in vec4 in_clip;
in vec4 in_colour;
in float in_facing;
out vec4 te_colour;             // shaded (bhlut_shade.glsl); alpha 0: not drawn
out float te_facing;

void main() {
    gl_Position = in_clip;
    te_colour = in_colour;
    te_facing = in_facing;
}
