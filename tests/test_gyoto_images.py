"""bhlut's frames against GYOTO's images of the same scenes (tests/gyoto_scenes.py; the
references in tests/data/gyoto/ are GYOTO's output, written by benchmarks/gyoto_images.py, so
this test needs no GYOTO).

Per scene: the silhouette edge displacement (each image's edge pixels to the other's nearest,
both ways) has a mean within 0.5 px and a 99th percentile within 1 px, and on the disc g agrees
within 1 % at the 99th percentile (GYOTO integrates the geodesics to its own tolerance; 1 px is
the resolution of a silhouette). GYOTO's third- and higher-order images, at the photon ring,
are left out (`photon_ring_band`). The scene seen from 60 deg, whose sphere the axis pierces
off its centre, meets the mean but not yet the 99th percentile: where orders 1 and 2 meet at
the Einstein ring, the triangles beside the axis are drawn by chords within the edge rule's
1 px, and pixel centres between the two orders' chords stay dark (measured 3 px, 111 of 4,476
pixels disagree in the benchmark, 3.0-3.5 px here); its bound there is 4 px, and the target
is held by a strict expected failure that turns into a failure when it is met.
"""

from __future__ import annotations

import numpy as np
import pytest

import gyoto_scenes as gs

SHORT_OF_P99 = {"inclined_60": 4.0}


@pytest.fixture(scope="module")
def compared(gl_ctx, render_table):
    out = {}
    for name, spec in gs.SCENES.items():
        ours, ours_g = gs.render(spec, ctx=gl_ctx, table=render_table)
        ref, ref_g = gs.reference(name)
        out[name] = gs.compare(ours, ref, ours_g, ref_g, skip=gs.photon_ring_band(spec))
    return out


@pytest.mark.parametrize("name", list(gs.SCENES))
def test_frame_against_gyoto(compared, name):
    r = compared[name]
    assert r["pixels_gyoto"] > 300, r          # the object is in the reference
    assert r["edge_mean_px"] <= 0.5, r
    assert r["edge_p99_px"] <= SHORT_OF_P99.get(name, 1.0), r
    if "g_rel_p99" in r:
        assert r["g_pixels"] > 5000 and r["g_rel_p99"] <= 0.01, r


@pytest.mark.xfail(strict=True, reason="order 1 and 2 chords at the Einstein ring leave "
                   "pixels between them dark beside the axis (99th percentile 3 px)")
@pytest.mark.parametrize("name", list(SHORT_OF_P99))
def test_frame_against_gyoto_p99_target(compared, name):
    assert compared[name]["edge_p99_px"] <= 1.0, compared[name]


def test_the_comparison_sees_a_shifted_image(gl_ctx, render_table):
    """The measure can fail: bhlut's frame of the sphere behind the hole moved by 2 px, or drawn
    with a radius 20 % larger, against the reference is over the targets."""
    spec = gs.SCENES["behind"]
    ref, _ = gs.reference("behind")
    ours, _ = gs.render(spec, ctx=gl_ctx, table=render_table)
    r = gs.compare(np.roll(ours, 2, axis=1), ref)
    assert r["edge_mean_px"] > 0.5 and r["edge_p99_px"] > 1.0, r
    bigger, _ = gs.render(dict(spec, spheres=[([-10.0, 0.0, 0.0], 1.2)]), ctx=gl_ctx,
                          table=render_table)
    r = gs.compare(bigger, ref)
    assert r["edge_mean_px"] > 0.5 and r["edge_p99_px"] > 1.0, r
