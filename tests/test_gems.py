# SPDX-License-Identifier: GPL-3.0-or-later
"""The runtime's gems (runtime/src/gems.js) checked against physics, in a real headless browser.

Studio renders (the jewel alone in a constant or an image environment) of stones exported by
Blender's exporter: a clear stone in a uniform environment shows that environment at every
pixel (the white furnace), whatever the view, the bounce limit, the dispersion, the size or the
IOR; an absorbing slab darkens as Beer-Lambert and Fresnel say; a prism's hypotenuse reflects
totally from exactly the critical IOR on; the shader's Fresnel split is reciprocal; bad plane
tables and missing optics are named; a designer's stone that is not convex falls back to one
refraction and says so."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from glb import edited, read_json

from jewel_mirror.mirror.chromium import executable
from jewel_mirror.mirror.cli import PageError, studio_picture

pytestmark = pytest.mark.slow

STONES = {  # name: (cut, gem, width mm, proportions)
    "round": ("round", "diamond", 6.5, {}),
    "girdle0": ("round", "diamond", 6.5, {"girdle": 0.0}),
    "melee": ("round", "diamond", 0.5, {}),
    "big": ("round", "diamond", 30.0, {}),
    "princess": ("princess", "cubic_zirconia", 5.0, {}),
    "emerald_cut": ("emerald", "cubic_zirconia", 6.0, {}),
    "sapphire": ("oval", "sapphire", 6.0, {}),
}


def linear(rgb: np.ndarray) -> np.ndarray:
    x = rgb.astype(np.float64) / 255.0
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


@pytest.fixture(scope="module")
def stones(tmp_path_factory):
    """Loose stones exported by the command line: {name: glb}."""
    try:
        executable()
    except Exception as e:  # noqa: BLE001 - the set-up installs it
        pytest.fail(f"the gem tests need Chromium: {e}")
    d = tmp_path_factory.mktemp("stones")
    files = []
    for name, (cut, gem, width, proportions) in STONES.items():
        part = {"id": "stone", "kind": "stone", "stone": {"cut": cut, "gem": gem, "size_by": "width", "width": width}}
        if proportions:
            part["proportions"] = proportions
        f = d / f"{name}.json"
        f.write_text(
            json.dumps(
                {
                    "format": "jewel_mirror.jewel",
                    "version": 1,
                    "name": name,
                    "metal": "gold_18k_yellow",
                    "parts": [part],
                }
            )
        )
        files.append(str(f))
    r = subprocess.run(
        [sys.executable, "-m", "jewel_mirror", "export", *files, "--out", str(d / "out"), "--workers", "1"],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    return {name: d / "out" / f"{name}.glb" for name in STONES}


def _copy_with(glb: Path, folder: Path, edit) -> Path:
    """The export ``glb`` (and its pass graph) in ``folder``, its glTF JSON changed by ``edit``."""
    folder.mkdir(exist_ok=True)
    graph = glb.with_suffix(".passgraph.json")
    (folder / graph.name).write_bytes(graph.read_bytes())
    return edited(glb, folder / glb.name, edit)


def _gem_extras(doc) -> dict:
    (mat,) = (m for m in doc["materials"] if m.get("extras", {}).get("jewel_mirror", {}).get("kind") == "gem")
    return mat["extras"]["jewel_mirror"]


def studio(glb, environment, view, size=(64, 64), supersample=1, lod=True, **kw):
    """(rgb, log) of a studio render, non-finite pixels shown magenta; no console error;
    ``lod=False``: every stone at the full bounce limit, with dispersion."""
    rgb, _stats, log, errors = studio_picture(
        glb,
        {"environment": environment, "view": view},
        size,
        supersample,
        msaa=0,
        page_options={"flagNonFinite": True, "gemLod": lod},
        **kw,
    )
    assert not errors, errors
    return rgb, log


def magenta(rgb) -> int:
    r, g, b = (rgb[..., k].astype(int) for k in range(3))
    return int(np.sum((r > 200) & (b > 200) & (g < 60)))


# ---------------------------------------------------------------------------------------------
# The export's plane tables
# ---------------------------------------------------------------------------------------------
def test_each_stone_mesh_carries_its_facet_planes(stones):
    """Per distinct stone mesh, unit normals and offsets (metres, glTF axes) that every vertex of
    it lies within and each triangle lies on; the material's optics beside them."""
    import struct

    data = stones["round"].read_bytes()
    doc = read_json(stones["round"])
    length = struct.unpack("<I", data[12:16])[0]
    binary = data[20 + length + 8 :]
    (mesh,) = (m for m in doc["meshes"] if "planes" in m.get("extras", {}).get("jewel_mirror", {}))
    planes = np.array(mesh["extras"]["jewel_mirror"]["planes"])
    from jewel_mirror.domain.cuts import build_stone

    assert len(planes) == build_stone("round", 6.5).mesh.facet_count()  # facets and girdle planes
    np.testing.assert_allclose(np.linalg.norm(planes[:, :3], axis=1), 1.0, atol=1e-6)
    acc = doc["accessors"][mesh["primitives"][0]["attributes"]["POSITION"]]
    view = doc["bufferViews"][acc["bufferView"]]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    pts = np.frombuffer(binary[start : start + 12 * acc["count"]], np.float32).reshape(-1, 3)
    size = np.ptp(pts, axis=0).max()
    assert 0.0064 < size < 0.0066  # metres: 6.5 mm across
    assert (pts @ planes[:, :3].T - planes[:, 3]).max() < 1e-6 * 1000 * size
    optics = _gem_extras(doc)
    assert optics["ior"] == pytest.approx(2.417) and len(optics["iors"]) == 3
    assert optics["iors"][0] < optics["ior"] < optics["iors"][2]  # normal dispersion: blue bends most
    assert optics["absorption_per_mm"] == [0.0, 0.0, 0.0]
    sapphire = _gem_extras(read_json(stones["sapphire"]))["absorption_per_mm"]
    assert sapphire[2] < sapphire[1] < sapphire[0]  # blue: red is absorbed most


# ---------------------------------------------------------------------------------------------
# White furnace: a clear stone in a uniform environment is invisible
# ---------------------------------------------------------------------------------------------
FURNACE = [  # (stone, view, options)
    ("round", {"yaw": 0, "pitch": 90}, {}),  # face up: the centre ray meets the culet
    ("round", {"yaw": 0, "pitch": 90}, {"dispersion": False}),
    ("round", {"yaw": 22.5, "pitch": 30}, {}),
    ("round", {"yaw": 0, "pitch": 0.5}, {}),  # grazing the girdle
    ("round", {"yaw": 0, "pitch": -90}, {}),  # from below: the pavilion
    ("round", {"yaw": 0, "pitch": 90}, {"bounces": 0}),
    ("round", {"yaw": 0, "pitch": 60}, {"bounces": 1}),  # light trapped past the limit
    ("round", {"yaw": 0, "pitch": 60}, {"bounces": 2}),
    ("girdle0", {"yaw": 0, "pitch": 10}, {}),
    ("melee", {"yaw": 0, "pitch": 70}, {}),
    ("melee", {"yaw": 0, "pitch": 70, "distanceMm": 8}, {}),  # 8 px across: no bounce traced
    ("big", {"yaw": 10, "pitch": 45}, {}),
    ("princess", {"yaw": 0, "pitch": 90}, {}),  # the centre ray meets the apex
    ("princess", {"yaw": 45, "pitch": 45}, {}),  # along an edge
    ("emerald_cut", {"yaw": 0, "pitch": 90}, {}),
]


@pytest.mark.parametrize(
    "name,view,options",
    FURNACE,
    ids=[f"{n}-{v['yaw']}-{v['pitch']}-{'-'.join(f'{k}{x}' for k, x in o.items())}" for n, v, o in FURNACE],
)
def test_white_furnace(stones, name, view, options):
    """A non-absorbing stone in a uniform environment of 0.5 shows 0.5 within 2 % at every
    pixel (odd size: the centre pixel's ray meets vertices and edges exactly), no NaN, no black."""
    rgb, log = studio(stones[name], [0.5, 0.5, 0.5], view, size=(65, 65), **options)
    assert any("traced in" in line for line in log), log  # the stone is traced, not the fallback
    lin = linear(rgb)
    assert magenta(rgb) == 0
    assert np.abs(lin - 0.5).max() <= 0.01, (name, view, float(np.abs(lin - 0.5).max()))


def test_furnace_at_ior_2_65_and_a_coloured_environment(stones, tmp_path):
    """Moissanite's IOR (and its spread) without its absorption: still the environment's
    colour, per channel."""

    def moissanite(doc):
        optics = _gem_extras(doc)
        optics.update(ior=2.65, iors=[2.62, 2.65, 2.71])

    glb = _copy_with(stones["round"], tmp_path / "m", moissanite)
    env = [0.2, 0.45, 0.8]
    rgb, log = studio(glb, env, {"yaw": 15, "pitch": 50}, size=(65, 65))
    assert any("2.7100" in line for line in log), log  # traced at the edited IORs
    assert magenta(rgb) == 0
    err = np.abs(linear(rgb) - np.array(env)) / np.array(env)
    assert err.max() <= 0.02, err.max()


def test_ior_one_is_invisible_in_any_environment(stones, tmp_path):
    """At n = 1 the stone bends and reflects nothing: its pixels show what the studio shows
    without it (a room photograph behind)."""
    room = Path(__file__).resolve().parents[1] / "data" / "preview_env"
    env = tmp_path / "room.png"
    faces = [cv2.imread(str(room / f"{f}.png")) for f in ("xp", "yp", "xm", "ym")]
    faces = [f if f is not None else np.full((64, 64, 3), 90, np.uint8) for f in faces]
    strip = np.concatenate([cv2.resize(f, (128, 128)) for f in faces], axis=1)
    cv2.imwrite(str(env), cv2.resize(strip, (512, 256)))

    def ior_one(doc):
        _gem_extras(doc).update(ior=1.0, iors=[1.0, 1.0, 1.0])

    def gone(doc):  # the stone shrunk to nothing, far aside: the studio's directions are the same
        node = next(n for n in doc["nodes"] if "mesh" in n)
        node["scale"] = [1e-6] * 3
        node["translation"] = [1.0, 0.0, 0.0]

    view = {"yaw": 20, "pitch": 40, "distanceMm": 30}
    clear, _ = studio(_copy_with(stones["round"], tmp_path / "one", ior_one), str(env), view)
    empty, _ = studio(_copy_with(stones["round"], tmp_path / "gone", gone), str(env), view)
    seen, _ = studio(stones["round"], str(env), view)
    stone = np.abs(seen.astype(int) - empty.astype(int)).max(axis=2) > 8
    assert stone.sum() > 200  # the real stone shows
    assert np.abs(clear.astype(int) - empty.astype(int))[stone].max() <= 3


# ---------------------------------------------------------------------------------------------
# Beer-Lambert and Fresnel on a slab; total internal reflection in a prism
# ---------------------------------------------------------------------------------------------
def _solid(bpy, name, verts, faces, material, parent):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(v) for v in verts], [], faces)
    mesh.validate()
    import bmesh

    bm = bmesh.new()
    bm.from_mesh(mesh)
    bmesh.ops.recalc_face_normals(bm, faces=bm.faces)
    bm.to_mesh(mesh)
    bm.free()
    mesh.materials.append(material)
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    obj.parent = parent
    return obj


def _glass(bpy, name, ior):
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (1, 1, 1, 1)
    bsdf.inputs["Transmission Weight"].default_value = 1.0
    bsdf.inputs["Roughness"].default_value = 0.0
    bsdf.inputs["IOR"].default_value = ior
    return mat


def _box(x0, x1, y0, y1, z0, z1):
    v = [(x, y, z) for z in (z0, z1) for y in (y0, y1) for x in (x0, x1)]
    f = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    return v, f


def _export(bpy, objects, folder, name):
    from jewel_mirror.export import selection

    selection.export_selection(objects, folder, name)
    return folder / f"{name}.glb"


def _fresnel(cos_i, eta):
    """Unpolarised dielectric reflectance, eta = n_t / n_i (1.0 beyond the critical angle)."""
    sin_t2 = (1 - cos_i**2) / eta**2
    if sin_t2 >= 1:
        return 1.0
    cos_t = math.sqrt(1 - sin_t2)
    rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
    rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
    return 0.5 * (rs * rs + rp * rp)


THICK_MM = (1.0, 2.0, 4.0)
SIGMA_PER_MM = (0.4, 0.1, 0.0)


@pytest.mark.parametrize("form", ["extras", "KHR_materials_volume"])
def test_an_absorbing_slab_darkens_as_beer_lambert_says(bpy_empty, tmp_path, form):
    """Slabs 1, 2 and 4 mm thick (n = 1.5) seen face-on in a white environment: each channel is
    R + (1 - R)^2 T / (1 - R T) with T = exp(-sigma t), every internal reflection counted; the
    absorption from the catalogue's extras or from glTF's own KHR_materials_volume."""
    bpy = bpy_empty
    from jewel_mirror.preview.studio import studio_camera

    root = bpy.data.objects.new("Slabs", None)
    bpy.context.scene.collection.objects.link(root)
    glass = _glass(bpy, "Slab Glass", 1.5)
    slabs = [
        _solid(
            bpy,
            f"slab{k}",
            *_box(-3e-3 + 8e-3 * (k - 1), 3e-3 + 8e-3 * (k - 1), -3e-3, 3e-3, -t * 1e-3, 0),
            glass,
            root,
        )
        for k, t in enumerate(THICK_MM)
    ]
    glb = _export(bpy, [root, *slabs], tmp_path, "slabs")

    def absorbing(doc):
        (mat,) = doc["materials"]
        if form == "extras":
            mat.setdefault("extras", {})["jewel_mirror"] = {
                "kind": "gem",
                "ior": 1.5,
                "absorption_per_mm": list(SIGMA_PER_MM),
            }
        else:
            dist = 1e-3  # transmittance attenuationColor ^ (distance / attenuationDistance)
            mat.setdefault("extensions", {})["KHR_materials_volume"] = {
                "thicknessFactor": 1e-3,
                "attenuationDistance": dist,
                "attenuationColor": [math.exp(-s) for s in SIGMA_PER_MM],
            }
            doc.setdefault("extensionsUsed", []).append("KHR_materials_volume")

    glb = edited(glb, glb, absorbing)
    W = H = 121
    view = {"yaw": 0, "pitch": 90, "fov": 10}
    rgb, log = studio(glb, [1.0, 1.0, 1.0], view, size=(W, H))
    assert any("traced in 6 facet planes" in line for line in log), log
    lin = linear(rgb)
    cam = studio_camera(view, (W, H), np.array([-11e-3, -3e-3, -4e-3]), np.array([11e-3, 3e-3, 0.0]))
    R = ((1.5 - 1) / (1.5 + 1)) ** 2
    for k, t in enumerate(THICK_MM):
        centre = np.array([8e-3 * (k - 1), 0.0, 0.0])
        pc = cam["cam_to_world"].T @ (centre - cam["position"])
        u = cam["K"][0, 2] + cam["K"][0, 0] * pc[0] / -pc[2]
        v = cam["K"][1, 2] - cam["K"][1, 1] * pc[1] / -pc[2]
        seen = (
            lin[int(round(v)) - 2 : int(round(v)) + 3, int(round(u)) - 2 : int(round(u)) + 3]
            .reshape(-1, 3)
            .mean(axis=0)
        )
        T = np.exp(-np.array(SIGMA_PER_MM) * t)
        expected = R + (1 - R) ** 2 * T / (1 - R * T)
        np.testing.assert_allclose(seen, expected, atol=0.01, err_msg=f"{t} mm slab")


def _banded_environment(path):
    """Equirectangular: green above 20 deg of elevation, red within 20 deg of the horizon, blue
    below: where a ray leaves shows in its colour."""
    h, w = 180, 360
    elevation = 90 - (np.arange(h) + 0.5) * 180 / h
    img = np.zeros((h, w, 3), np.uint8)
    img[elevation > 20] = (0, 255, 0)
    img[np.abs(elevation) <= 20] = (0, 0, 255)  # BGR: red
    img[elevation < -20] = (255, 0, 0)  # blue
    cv2.imwrite(str(path), img)
    return path


@pytest.mark.parametrize("ior", [1.405, 1.410, 1.418, 1.43])
def test_total_internal_reflection_from_the_critical_ior_on(bpy_empty, tmp_path, ior):
    """A right-angle prism seen from above through a leg: the ray meets the hypotenuse at 45 deg,
    the critical angle at n = sqrt 2 = 1.4142. Below it the hypotenuse lets (1 - F) through,
    downwards (blue); above, none: all of it leaves sideways through the other leg (red)."""
    bpy = bpy_empty
    a = 4e-3
    root = bpy.data.objects.new("Prism", None)
    bpy.context.scene.collection.objects.link(root)
    v = [(x, y, z) for y in (-a / 2, a / 2) for x, z in ((0, 0), (a, 0), (0, -a))]
    f = [(0, 1, 4, 3), (0, 3, 5, 2), (1, 2, 5, 4), (0, 2, 1), (3, 4, 5)]
    prism = _solid(bpy, "prism", v, f, _glass(bpy, "Prism Glass", ior), root)
    glb = _export(bpy, [root, prism], tmp_path, "prism")
    rgb, log = studio(
        glb,
        str(_banded_environment(tmp_path / "bands.png")),
        {"yaw": 0, "pitch": 90, "fov": 5},
        size=(33, 33),
        lod=False,
    )  # the light's whole way, however small the prism
    assert any("traced in 5 facet planes" in line for line in log), log
    centre = linear(rgb)[16, 16]
    top = _fresnel(1.0, ior)  # entering the top leg face-on
    hyp = _fresnel(math.cos(math.pi / 4), 1 / ior)
    assert centre[2] == pytest.approx((1 - top) * (1 - hyp), abs=0.02), (ior, centre)
    if ior > math.sqrt(2):
        assert centre[2] < 1 / 255 and centre[0] == pytest.approx((1 - top) ** 2, abs=0.02)
    else:
        assert centre[2] > 0.1


def test_fresnel_split_is_reciprocal_and_total_past_the_critical_angle():
    """The shader's own Fresnel (evaluated on the GPU): R(theta_i, n) = R(theta_t, 1/n) for the
    refracted angle, R = 1 exactly beyond the critical angle and below 1 just before it, and
    R(0) = ((n - 1) / (n + 1))^2."""
    ns = [1.0, 1.5, 2.417, 2.65]
    body = """
    const float NS[4] = float[4](1.0, 1.5, 2.417, 2.65);
    vec4 probe(float i) {
      float n = NS[int(i) / 64];
      float ci = cos(float(int(i) % 64) / 63.0 * 1.5707963);
      float st = sqrt(1.0 - ci * ci) / n;
      float ct = sqrt(max(1.0 - st * st, 0.0));
      float crit = 1.0 / n;  // sin of the critical angle inside
      return vec4(fresnelDielectric(ci, n), fresnelDielectric(ct, 1.0 / n),
                  fresnelDielectric(sqrt(1.0 - (crit * 1.0001) * (crit * 1.0001)), 1.0 / n),
                  fresnelDielectric(sqrt(1.0 - (crit * 0.9999) * (crit * 0.9999)), 1.0 / n));
    }"""
    with _probe_session() as s:
        out = np.array(s.call("probe", body, 4 * 64)).reshape(4, 64, 4)
    for k, n in enumerate(ns):
        np.testing.assert_allclose(out[k, :, 0], out[k, :, 1], atol=1e-4)  # reciprocity (float32)
        assert out[k, 0, 0] == pytest.approx(((n - 1) / (n + 1)) ** 2, abs=1e-6)
        expected = [_fresnel(math.cos(j / 63 * math.pi / 2), n) for j in range(64)]
        np.testing.assert_allclose(out[k, :, 0], expected, atol=1e-4)
        if n > 1:
            assert np.all(out[k, :, 2] == 1.0) and np.all(out[k, :, 3] < 1.0)


def _probe_session():
    """A page (no jewel) whose window.jewelMirror.probe runs GLSL."""
    from jewel_mirror.mirror.chromium import Browser
    from jewel_mirror.mirror.server import MirrorServer

    class Probe:
        def __enter__(self):
            self.server = MirrorServer().start()
            self.browser = Browser().__enter__()
            self.browser.page.goto(self.server.page_url({"headless": "1"}))
            self.browser.page.wait_for_function("() => window.jewelMirror !== undefined", timeout=60_000)
            return self

        def call(self, name, *args):
            return self.browser.page.evaluate(f"(args) => window.jewelMirror.{name}(...args)", list(args))

        def __exit__(self, *exc):
            self.browser.__exit__(None, None, None)
            self.server.close()

    return Probe()


# ---------------------------------------------------------------------------------------------
# Bad input, and the fallback
# ---------------------------------------------------------------------------------------------
def _shift(doc):
    mesh = next(m for m in doc["meshes"] if m.get("extras", {}).get("jewel_mirror", {}).get("planes"))
    mesh["extras"]["jewel_mirror"]["planes"][0][3] += 0.2e-3


def _open(doc):
    mesh = next(m for m in doc["meshes"] if m.get("extras", {}).get("jewel_mirror", {}).get("planes"))
    info = mesh["extras"]["jewel_mirror"]
    info["planes"] = [p for p in info["planes"] if p[1] > 0.3]  # the crown's planes only (glTF +Y up)


def _no_ior(doc):
    del _gem_extras(doc)["ior"]


@pytest.mark.parametrize(
    "edit,field,expected",
    [
        (_shift, "extras.jewel_mirror.planes", "a plane for each facet"),
        (_open, "extras.jewel_mirror.planes", "bound a volume"),
        (_no_ior, "extras.jewel_mirror.ior", "n_D"),
    ],
    ids=["plane-off-its-facet", "planes-bound-nothing", "no-ior"],
)
def test_bad_optics_are_named_and_nothing_is_written(stones, tmp_path, capsys, edit, field, expected):
    from jewel_mirror.cli import main

    glb = _copy_with(stones["round"], tmp_path / "bad", edit)
    out = tmp_path / "picture.png"
    rc = main(["mirror", str(glb), "--environment", "0.5,0.5,0.5", "--size", "32x32", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2, err
    (line,) = (x for x in err.splitlines() if x.startswith("error:"))
    assert "round.glb" in line and field in line and expected in line, line
    assert not out.exists() and not list(tmp_path.glob(".studio.*"))


def test_a_designers_stone_that_is_not_convex_falls_back_and_says_so(bpy_empty, tmp_path):
    """A torus of glass: no facet planes at export (why is in the file), one refraction in the
    runtime, and the log says which stone and why."""
    bpy = bpy_empty
    bpy.ops.mesh.primitive_torus_add(major_radius=3e-3, minor_radius=1e-3)
    torus = bpy.context.active_object
    torus.name = "Glass Ring"
    torus.data.materials.append(_glass(bpy, "Ring Glass", 1.5))
    glb = _export(bpy, [torus], tmp_path, "torus")
    import jsonschema

    schema = json.loads((Path(__file__).resolve().parents[1] / "schemas" / "export.schema.json").read_text())
    jsonschema.validate(read_json(glb), schema)
    (mesh,) = read_json(glb)["meshes"]
    info = mesh["extras"]["jewel_mirror"]
    assert info["planes"] is None and "not convex" in info["planes_refused"]
    rgb, log = studio(glb, [0.5, 0.5, 0.5], {"yaw": 0, "pitch": 60})
    (note,) = (line for line in log if "one refraction" in line)
    assert "Ring Glass" in note and "not convex" in note
    assert magenta(rgb) == 0


def test_page_error_for_an_unreadable_environment(stones, tmp_path):
    bad = tmp_path / "env.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(PageError) as e:
        studio(stones["round"], str(bad), {"yaw": 0, "pitch": 90})
    assert "env.png" in str(e.value)


@pytest.mark.parametrize(
    "args,field",
    [
        (["--environment", "0.5,0.5"], "--environment"),
        (["--environment", "0.5,-1,0.5"], "--environment"),
        (["--environment", "missing.hdr"], "--environment"),
        (["--environment", "1,1,1", "--view", "10"], "--view"),
        (["--environment", "1,1,1", "--view", "0,90,-5"], "--view"),
        (["--environment", "1,1,1", "--fov", "0"], "--fov"),
        (["--environment", "1,1,1", "--supersample", "9"], "--supersample"),
        (["--environment", "1,1,1", "--budget", "30"], "--budget"),
        (["--environment", "1,1,1", "--see-setting", "65"], "--see-setting"),
    ],
    ids=[
        "two-numbers",
        "negative",
        "no-file",
        "one-angle",
        "negative-distance",
        "fov",
        "supersample",
        "budget",
        "see-setting",
    ],
)
def test_studio_arguments_are_checked_first(stones, tmp_path, capsys, args, field):
    from jewel_mirror.cli import main

    out = tmp_path / "studio.png"
    rc = main(["mirror", str(stones["round"]), *args, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and field in err, err
    assert not out.exists()


def test_studio_pictures_are_filtered_as_cycles_filters():
    """Supersampled studio pictures go down through Cycles' own pixel filter (Blackman-Harris,
    3 px across): a flat picture stays flat, a line one pixel wide stays centred and symmetric."""
    from jewel_mirror.mirror.cli import pixel_filter, supersampled

    for n in (2, 3, 4):
        offsets, weights = pixel_filter(n)
        assert weights.sum() == pytest.approx(1.0)
        centre = (n - 1) / 2
        np.testing.assert_allclose(sorted(offsets - centre), sorted(centre - offsets))  # symmetric
        flat = np.full((8 * n, 8 * n, 3), 188, np.uint8)
        assert np.all(supersampled(flat, n) == 188)
        line = np.zeros((8 * n, 8 * n, 3), np.uint8)
        line[:, 4 * n : 5 * n] = 255
        row = supersampled(line, n)[4, :, 0].astype(int)
        assert row.argmax() == 4 and row[3] == row[5] > 0 and row[2] == row[6]


@pytest.mark.parametrize(
    "view,size",
    [
        ({"yaw": 12, "pitch": 62, "fov": 30}, (64, 40)),
        ({"yaw": -100, "pitch": -20, "fov": 12}, (40, 64)),
        ({"yaw": 45, "pitch": 90, "fov": 40, "distanceMm": 25}, (33, 33)),
    ],
)
def test_the_blender_studio_sees_what_the_runtime_studio_sees(bpy_empty, view, size):
    """The Cycles reference's camera (jewel_mirror.preview.studio) and the runtime's
    (runtime/src/studio.js, run by node) put every corner of the jewel's bounds on the same
    pixel, to a hundredth of a pixel, at any view and picture shape."""
    import shutil

    import mathutils
    from bpy_extras.object_utils import world_to_camera_view

    from jewel_mirror.domain import config
    from jewel_mirror.preview import studio as bstudio

    node = shutil.which("node")
    assert node, "node runs the runtime's plain-math modules"
    cfg = config.parse(
        {
            "format": "jewel_mirror.jewel",
            "version": 1,
            "name": "cam",
            "metal": "gold_18k_yellow",
            "parts": [{"id": "stone", "kind": "stone", "stone": {"cut": "pear", "gem": "diamond"}}],
        }
    )
    W, H = size
    scene = bstudio.build_studio(cfg, [0.5, 0.5, 0.5], view, (W, H), samples=1)
    root = next(o for o in scene.objects if o.parent is None and o.type != "CAMERA")
    lo, hi = bstudio.jewel_bounds(root)
    corners = [[(lo, hi)[i >> k & 1][k] for k in range(3)] for i in range(8)]
    script = (
        "import('" + str(Path(__file__).resolve().parents[1] / "runtime" / "src" / "studio.js") + "')"
        f".then((m) => console.log(JSON.stringify(m.studioCamera({json.dumps(view)}, [{W}, {H}], "
        f"{json.dumps(list(map(float, lo)))}, {json.dumps(list(map(float, hi)))}))))"
    )
    cam = json.loads(
        subprocess.run([node, "--input-type=module", "-e", script], capture_output=True, text=True, check=True).stdout
    )
    K, R, t = np.array(cam["K"]), np.array(cam["pose"]["rotation"]), np.array(cam["pose"]["position"])
    for c in corners:
        x = R @ np.array(c) + t
        u, v = K[0, 2] + K[0, 0] * x[0] / -x[2], K[1, 2] - K[1, 1] * x[1] / -x[2]
        b = world_to_camera_view(scene, scene.camera, mathutils.Vector(c))
        assert (b.x * W - 0.5, (1 - b.y) * H - 0.5) == pytest.approx((u, v), abs=0.01)


def _softbox_environment(path):
    """Equirectangular: a dim room, a soft box above and one on a side, a warm floor."""
    h, w = 128, 256
    lat = 90 - (np.arange(h)[:, None] + 0.5) * 180 / h + 0 * np.arange(w)[None]
    lon = (np.arange(w)[None] + 0.5) * 360 / w - 180 + 0 * lat
    img = np.zeros((h, w, 3), np.uint8)
    img[:] = (40, 40, 42)
    img[lat < 0] = (40, 60, 80)  # BGR: warm
    img[lat > 60] = (240, 240, 240)
    img[(np.abs(lat - 15) < 15) & (np.abs(lon - 60) < 25)] = (210, 215, 220)
    cv2.imwrite(str(path), img)
    return path


def test_a_set_stone_sees_its_setting_from_where_it_sits(bpy_empty, tmp_path):
    """The brooch's crystal on its silver plate in a soft-box studio, against Cycles: with the
    plate drawn into a probe from the crystal's centre, the crystal's pixels come closer to Cycles
    than with the plate looked up on the picture behind the crystal (the paper's way), by at least
    0.5 dB (1.5 measured here, 4.6 in the benchmark's mirror), and closer again where its rays are
    marched to where they meet the plate (1.4 dB more here, 3.7 in the mirror); no pixel is
    non-finite; the log says which stone sees its setting so."""
    from jewel_mirror.domain import config
    from jewel_mirror.preview import studio as bstudio

    data = json.loads((Path(__file__).resolve().parents[1] / "examples" / "crystal_brooch.json").read_text())
    (tmp_path / "brooch.json").write_text(json.dumps(data))
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "jewel_mirror",
            "export",
            str(tmp_path / "brooch.json"),
            "--out",
            str(tmp_path),
            "--workers",
            "1",
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    glb = tmp_path / f"{data['name']}.glb"
    env = str(_softbox_environment(tmp_path / "softboxes.png"))
    view, size = {"yaw": 20, "pitch": 55}, (72, 72)
    scene = bstudio.build_studio(config.parse(data), env, view, size, samples=48)
    ref = bstudio.render_studio(scene, str(tmp_path / "cycles.png"))
    # the crystal's pixels (its silhouette on the picture), less their outline
    mask = cv2.erode(bstudio.stone_mask(scene, size).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    psnr = {}
    for steps in (None, 0, 8):  # on the picture; from the centre along the ray's direction; marched
        options = {"gemProbe": steps is not None, "gemProbeSteps": steps or 0, "flagNonFinite": True}
        rgb, _stats, log, errors = studio_picture(
            glb, {"environment": env, "view": view}, size, 3, msaa=0, page_options=options
        )
        assert not errors, errors
        assert magenta(rgb) == 0, steps
        mse = np.mean((rgb[mask].astype(float) - ref[mask]) ** 2) / 255**2
        psnr[steps] = 10 * math.log10(1 / mse)
        assert any("the parts behind it seen from its centre" in line for line in log) == (steps is not None), log
    assert psnr[0] >= psnr[None] + 0.5, psnr
    assert psnr[8] >= psnr[0], psnr
