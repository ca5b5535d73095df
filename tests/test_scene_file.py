"""TOML scene files: the format builds what the Python API builds, round-trips exactly, and rejects bad input."""

from pathlib import Path

import jax
import numpy as np
import pytest

import corojax as cj
from corojax import scene_file

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _same_models(a, b, atol=0.0):
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    assert jax.tree.structure(a) == jax.tree.structure(b)
    for x, y in zip(la, lb):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=0, atol=atol)


def test_arc_file_is_the_45_degree_bend():
    scene = cj.Scene.from_toml(EXAMPLES / "arc_cantilever.toml")
    assert scene.analysis == {"type": "static", "steps": 4, "report": 8, "title": "45-degree bend"}
    _same_models(scene.build(), cj.scenes.bend_45(n=8).build(), atol=1e-12)  # arc points by Rodrigues vs cos/sin


def test_round_trip_is_exact(tmp_path):
    scene = cj.Scene.from_toml(EXAMPLES / "space_frame.toml")
    scene.add_gravity((0.0, 0.0, -9.81))
    scene.add_mass(5, 12.5, inertia=(1.0, 2.0, 3.0))
    scene.set_velocity(7, v=(0.1, 0.0, 0.0), w=(0.0, 0.2, 0.0))
    scene.fix(9, "y rz")
    scene.add_node([1.0, 2.0, 3.0], q=[np.cos(0.3), np.sin(0.3), 0.0, 0.0])
    scene.add_beam(29, 30, section=cj.BeamSection.circle(E=1e9, nu=0.25, radius=0.05, density=100.0), up=(0.0, 1.0, 0.0))
    scene.add_node([2.0, 2.0, 3.0])  # a section whose inertia is given apart from density (two of the four)
    scene.add_beam(30, 31, section=cj.BeamSection.circle(E=1e9, nu=0.25, radius=0.05).with_inertia(rho_A=3.0, rho_Ix=0.5))
    path = tmp_path / "frame.toml"
    scene.to_toml(path)
    again = cj.Scene.from_toml(path)
    assert again.analysis == scene.analysis
    _same_models(again.build(), scene.build())
    text = path.read_text()
    assert "rho_A = 3.0" in text and "rho_Ix = 0.5" in text and "rho_Iy" not in text  # unset ones are not written
    assert not list(tmp_path.glob("*.tmp*"))  # written atomically: no temporary file left


def test_named_references_polylines_and_blocks():
    text = """
[sections.s]
E = 1.0e7
G = 5.0e6
A = 1.0
Iy = 0.1
Iz = 0.1
J = 0.2
[[nodes]]
name = "o"
x = [0.0, 0.0, 0.0]
[[polylines]]
name = "p"
points = ["o", [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]
section = "s"
[[beams]]
connectivity = [["p[-1]", "o"]]
section = "s"
up = [0.0, 1.0, 0.0]
[[supports]]
nodes = ["o", "p[1]"]
dofs = "x y z"
"""
    scene, analysis = scene_file.read(text)
    assert analysis == {"type": "static"}
    model = scene.build()
    assert model.n_nodes == 3 and model.beams.count == 3
    np.testing.assert_array_equal(model.beams.nodes.array, [[0, 1], [1, 2], [2, 0]])
    assert model.dofs.n_free == 18 - 6


def _post_in_block_by_api():
    """examples/post_in_block.toml written with the Python API."""
    sc = cj.Scene()
    g = np.array([[x, y, z] for z in (-0.5, 0.0) for y in (-0.5, 0.0, 0.5) for x in (-0.5, 0.0, 0.5)])
    grid = sc.add_points(g)
    post = sc.add_beam_line([0.0, 0.0, 0.0], [0.0, 0.0, 3.0], n=6, up=(1.0, 0.0, 0.0),
                            section=cj.BeamSection.tube(E=2.1e11, nu=0.3, outer_radius=0.1, thickness=0.01, density=7850.0))
    concrete = cj.Material(E=3.0e10, nu=0.2, density=2400.0)
    for i, j in [(0, 0), (1, 0), (0, 1), (1, 1)]:
        c = i + 3 * j
        corners = [c, c + 1, c + 4, c + 3]
        sc.add_hexa8([grid[k] for k in corners + [k + 9 for k in corners]], material=concrete)
    sc.tie(post[0], [grid[k] for k in (13, 10, 12, 14, 16)])
    for k in range(9):
        sc.fix(grid[k])
    sc.add_load(post[-1], force=(2.0e4, 0.0, 0.0))
    return sc, post


def test_solids_and_ties_file_builds_what_the_api_builds(tmp_path):
    scene = cj.Scene.from_toml(EXAMPLES / "post_in_block.toml")
    api, post = _post_in_block_by_api()
    assert scene.analysis["report"] == post[-1] == 24
    model = scene.build()
    assert [g.count for g in model.solids] == [4] and model.ties.nodes.array.shape == (5, 2)
    _same_models(model, api.build())
    # round trip with more kinds: a Tetra4 block of another material, a tie with its own stiffnesses, rotated nodes
    nodes = scene.add_points([[2.0, 0.0, 0.0], [3.0, 0.0, 0.0], [2.0, 1.0, 0.0], [2.0, 0.0, 1.0]])
    scene.add_tetra4(nodes, material=cj.Material(E=1e9, nu=0.35))
    hub = scene.add_node([2.2, 0.2, 0.2], q=[np.cos(0.2), 0.0, np.sin(0.2), 0.0])
    scene.add_beam(hub, post[-1], section=cj.BeamSection.circle(E=1e9, nu=0.3, radius=0.01))
    scene.tie(hub, nodes[:3], stiffness=[1e9, 2e9, 3e9])
    path = tmp_path / "again.toml"
    scene.to_toml(path, scene.analysis)
    again = cj.Scene.from_toml(path)
    assert again.analysis == scene.analysis
    _same_models(again.build(), scene.build())


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("[[nodes]]\npoint = true\nx = [0.0, 0.0, 0.0]\nq = [1.0, 0.0, 0.0, 0.0]\n", "point nodes have no orientation"),
        ("[[nodes]]\nx = [[0.0, 0.0, 0.0], [1.0, 0.0]]\n", "a list of 3-number lists"),
        ("[materials.m]\nE = 1.0\n", r"missing key\(s\) nu"),
        ("[[nodes]]\nname = 'b'\npoint = true\nx = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\n"
         "[materials.m]\nE = 1.0\nnu = 0.3\n[[solids]]\nelement = 'tetra4'\nmaterial = 'm'\nnodes = [0, 1, 2]\n",
         "must list 4 node references"),
        ("[[solids]]\nelement = 'wedge6'\nmaterial = 'm'\nnodes = [0]\n", "element must be one of tetra4"),
        ("[[nodes]]\nname = 'b'\npoint = true\nx = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\n"
         "[[solids]]\nelement = 'tetra4'\nmaterial = 'steel'\nnodes = ['b[0]', 'b[1]', 'b[2]', 'b[3]']\n",
         "unknown material 'steel'"),
        ("[[nodes]]\nx = [0.0, 0.0, 0.0]\n[[ties]]\nnode = 0\npoints = ['nope']\n", "ties.*point 0: unknown node reference 'nope'"),
        ("[[nodes]]\nx = [0.0, 0.0, 0.0]\n[[ties]]\nnode = 0\npoints = []\n", "points must be a non-empty list"),
        ("[[nodes]]\nx = [0.0, 0.0, 0.0]\n[[ties]]\nnode = 0\npoints = [0]\n", "ties.*rotational node"),
    ],
)
def test_bad_solid_and_tie_entries_raise_value_errors(body, message):
    with pytest.raises(ValueError, match=message):
        _read_and_build("\n" + body)


def _read_and_build(text):
    scene, _ = scene_file.read(text)
    return scene.build()


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("[[nodes]]\nx = [0.0, 0.0]\n", "position of node 0 must have shape (3,)"),
        ("[[nodes]]\nx = [0.0, 0.0, 0.0]\nname = 'a'\n[[nodes]]\nx = [1.0, 0.0, 0.0]\nname = 'a'\n", "used twice"),
        ("[[lines]]\nstart = [0.0, 0.0, 0.0]\nend = [1.0, 0.0, 0.0]\nsection = 'steel'\n", "unknown section 'steel'"),
        ("[[supports]]\nnode = 'tip'\n", "unknown node reference 'tip'"),
        ("[[supports]]\nnode = 3\n", "unknown node id 3"),
        ("[sections.a]\nshape = 'hexagon'\nE = 1.0\n", "unknown shape 'hexagon'"),
        ("[sections.a]\nshape = 'circle'\nE = 1.0\nnu = 0.3\n", "missing key(s) radius"),
        ("[sections.a]\nshape = 'circle'\nE = 1.0\nnu = 0.3\nradius = 0.1\nrho_B = 1.0\n", "unknown key(s) rho_B"),
        ("title = 'x'\nmesh = 3\n", "unknown top-level key(s) mesh"),
        ("[analysis]\ntype = 'modal'\n", "type must be one of static, arc_length, dynamic"),
        ("[analysis]\ntype = 'dynamic'\ndt = 0.1\n", "missing key(s) t_end"),
        ("[analysis]\nsteps = 4\nstep = 3\n", "unknown key(s) step"),
        ("[analysis]\nsecond_order = 'yes'\n", "second_order must be true or false, got 'yes'"),
        ("[analysis]\ntype = 'arc_length'\nds = 0.1\nsteps = 3\n", "unknown key(s) steps"),
        ("nodes = 3\n", "nodes must be an array of tables"),
        ("x = [1, 2\n", "malformed TOML"),
    ],
)
def test_bad_files_raise_value_errors_naming_the_problem(body, message):
    with pytest.raises(ValueError, match="<text>: .*" + message.replace("(", r"\(").replace(")", r"\)")):
        scene_file.read("\n" + body)


def test_static_analysis_settings_are_read_as_given():
    _, analysis = scene_file.read("\n[analysis]\nsteps = 2\nmax_cutbacks = 0\nsecond_order = true\n")
    assert analysis == {"type": "static", "steps": 2, "max_cutbacks": 0, "second_order": True}
    _, analysis = scene_file.read("\n[analysis]\ntype = 'arc_length'\nds = 0.1\nsecond_order = true\n")
    assert analysis == {"type": "arc_length", "ds": 0.1, "second_order": True}


def test_missing_file_and_traced_values():
    with pytest.raises(FileNotFoundError):
        cj.Scene.from_toml("no/such/file.toml")

    def write_traced(E):
        sc = cj.scenes.cantilever_tip_load(n=2, section=cj.BeamSection.rectangle(E=E, nu=0.3, width=1.0, height=1.0))
        return scene_file.dumps(sc)

    with pytest.raises(ValueError, match="traced value"):
        jax.jit(write_traced)(1e7)


# a three-beam girder of section "s" (the head of the load and support tests' files)
_GIRDER = """
[sections.s]
shape = "rectangle"
E = 1.0e7
nu = 0.3
width = 0.1
height = 0.2
[[lines]]
name = "girder"
start = [0.0, 0.0, 0.0]
end = [3.0, 0.0, 1.0]
n = 3
section = "s"
"""


def test_line_loads_build_what_add_line_load_builds():
    """``[[line_loads]]`` on a named line or on listed nodes gives the nodal forces of ``Scene.add_line_load``;
    an unknown line and a pair of nodes without a beam are refused, naming the entry."""
    head = _GIRDER
    by_name = head + "[[line_loads]]\nline = 'girder'\nforce_per_length = [0.0, 2.0, -10.0]\n"
    by_nodes = head + "[[line_loads]]\nnodes = ['girder[0]', 'girder[1]']\nforce_per_length = [0.0, 0.0, -4.0]\n"
    sec = cj.BeamSection.rectangle(E=1.0e7, nu=0.3, width=0.1, height=0.2)
    for text, nodes, w in ((by_name, slice(None), (0.0, 2.0, -10.0)), (by_nodes, slice(0, 2), (0.0, 0.0, -4.0))):
        sc = cj.Scene()
        ids = sc.add_beam_line([0.0, 0.0, 0.0], [3.0, 0.0, 1.0], n=3, section=sec)
        sc.add_line_load(ids[nodes], force_per_length=w)
        model = scene_file.read(text)[0].build()
        _same_models(model, sc.build())
        total = np.asarray(model.force).sum(axis=0)  # the lumped loads sum to w times the loaded length
        np.testing.assert_allclose(total, np.asarray(w) * np.sqrt(10.0) * (1.0 if nodes == slice(None) else 1 / 3))
    with pytest.raises(ValueError, match=r"\[\[line_loads\]\] #1: unknown line 'beam'"):
        scene_file.read(head + "[[line_loads]]\nline = 'beam'\nforce_per_length = [0.0, 0.0, -1.0]\n")
    with pytest.raises(ValueError, match=r"\[\[line_loads\]\] #1: add_line_load: nodes 0 and 2 are not joined"):
        scene_file.read(head + "[[line_loads]]\nnodes = [0, 2]\nforce_per_length = [0.0, 0.0, -1.0]\n")


def test_support_motion_in_scene_files():
    """``[[supports]]`` with ``displacement`` and ``rotation`` builds what ``Scene.fix(..., displacement=,
    rotation=)`` builds, and writes back (``to_toml`` then ``read``) to the same model; a bad entry is refused with
    its name."""
    text = _GIRDER + """[[supports]]
node = "girder[0]"
[[supports]]
node = "girder[-1]"
dofs = "z rx ry rz"
displacement = [0.0, 0.0, -0.01]
rotation = [0.0, 0.1, 0.0]
"""
    sec = cj.BeamSection.rectangle(E=1.0e7, nu=0.3, width=0.1, height=0.2)
    sc = cj.Scene()
    ids = sc.add_beam_line([0.0, 0.0, 0.0], [3.0, 0.0, 1.0], n=3, section=sec)
    sc.fix(ids[0])
    sc.fix(ids[-1], "z rx ry rz", displacement=(0.0, 0.0, -0.01), rotation=(0.0, 0.1, 0.0))
    read = scene_file.read(text)[0]
    model = read.build()
    _same_models(model, sc.build())
    assert model.supports is not None and model.supports.nodes.array.tolist() == [3]
    _same_models(scene_file.read(scene_file.dumps(read))[0].build(), model)
    with pytest.raises(ValueError, match=r"\[\[supports\]\] #2: support rotation of node 3 must have shape"):
        scene_file.read(text.replace("rotation = [0.0, 0.1, 0.0]", "rotation = [0.1]"))
