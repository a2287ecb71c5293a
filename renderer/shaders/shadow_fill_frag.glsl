// Inside the shadow's edge by at least 3 pixels: black, no per-pixel test.
out vec4 frag;
void main() {
    frag = vec4(0.0, 0.0, 0.0, 1.0);
}
