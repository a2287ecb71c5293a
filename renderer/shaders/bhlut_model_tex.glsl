// The model as textures (renderer/pipeline.py's GpuModel, uploaded once), for the compute
// passes (scene_classify.glsl, scene_subdivide.glsl): BHLUT_TEX_WIDTH texels a row, element i
// at texel i (bhlut_texel). This driver loads a storage buffer's value lane by lane (about
// 8 ns each), a texel for all lanes at once (1-2 ns). Per vertex 3 texels, (position, 1),
// (normal, 0), (linear RGB, temperature); per edge its two vertices; per triangle its three
// vertices and its three edges (edge e opposite corner e).
uniform sampler2D bhlut_vertex_tex;
uniform usampler2D bhlut_edge_tex;
uniform usampler2D bhlut_face_tex;
uniform usampler2D bhlut_tri_edge_tex;

ivec2 bhlut_texel(uint i) {
    return ivec2(int(i % uint(BHLUT_TEX_WIDTH)), int(i / uint(BHLUT_TEX_WIDTH)));
}

vec4 bhlut_model_texel(uint i, uint k) {   // texel k of vertex i in bhlut_vertex_tex
    return texelFetch(bhlut_vertex_tex, bhlut_texel(3u * i + k), 0);
}
