"""The tetrahedralize stage: the deterministic mesher and fTetWild on constructed surfaces,
boundary distances on analytic shapes, determinism across processes, pass-through, CLI, errors."""

import hashlib
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull
from typer.testing import CliRunner

from conftest import box_mesh
from physcomp.mesh import io as mesh_io
from physcomp.mesh import surface
from physcomp.errors import ConfigError, InputError, MeshingError
from physcomp.mesh.components import cell_components
from physcomp.mesh.quality import directed_hausdorff, hausdorff_distance
from physcomp.mesh.tetrahedralize import (PROFILES, TetrahedralizeSettings, load_profile, run_mesher,
                                          tetrahedralize_surface)
from physcomp_cli.app import app
from pipelines.tetrahedralize import tetrahedralize_file

FAST = load_profile("fast")
FTETWILD = load_profile("fast", {"mesher": "ftetwild"})
TOL = 1e-9
ROOT = Path(__file__).resolve().parents[2]


def assert_normalized(mesh, size=1.0):
    extent = np.ptp(mesh.vertices, axis=0)
    assert abs(extent.max() - size) < TOL
    assert abs(mesh.vertices[:, 2].min()) < TOL
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    np.testing.assert_allclose((lo + hi)[:2], 0.0, atol=TOL)
    assert np.all(mesh.volumes() > 0)


def sphere_with_hole():
    s = trimesh.creation.icosphere(3)
    keep = np.asarray(s.triangles_center)[:, 2] < 0.8  # a hole of radius 0.6 at the top
    return np.asarray(s.vertices), np.asarray(s.faces)[keep]


def test_profiles_load_and_validate():
    for name in PROFILES:
        assert isinstance(load_profile(name), TetrahedralizeSettings)
    assert load_profile("paper") == TetrahedralizeSettings()  # the defaults are the paper profile
    with pytest.raises(ConfigError, match="unknown resolution profile"):
        load_profile("ultra")
    with pytest.raises(ConfigError, match="unknown setting"):
        load_profile("fast", {"envelope": 1})
    assert load_profile("fast", {"time_limit_s": 5.0}).time_limit_s == 5.0


@pytest.mark.parametrize("settings", [FAST, FTETWILD], ids=["gmsh", "ftetwild"])
def test_open_sphere_is_capped(settings):
    v, f = sphere_with_hole()
    mesh, info = tetrahedralize_surface(v, f, settings, size_m=1.0)
    assert_normalized(mesh)
    assert info["name"] == settings.mesher and info["fallback_reason"] is None
    assert info["num_threads"] >= 1
    assert info["n_sheet_faces"] < 0.02 * len(f)  # at most the rim of the hole is sheet-like
    # a unit-diameter ball: 4/3 pi 0.5^3 = 0.524 m^3, the polyhedron a little less
    assert mesh.volumes().sum() == pytest.approx(0.52, rel=0.05)


@pytest.mark.parametrize("settings", [FAST, FTETWILD], ids=["gmsh", "ftetwild"])
def test_two_pieces_kept_or_largest(settings):
    a = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    b = trimesh.creation.icosphere(2, radius=0.3)
    v = np.concatenate([a.vertices, np.asarray(b.vertices) + [3.0, 0, 0]])
    f = np.concatenate([a.faces, np.asarray(b.faces) + len(a.vertices)])
    both, _ = tetrahedralize_surface(v, f, settings, keep_all_components=True, size_m=1.0)
    assert cell_components(both.tets, both.n_vertices)[0] == 2
    assert_normalized(both)
    one, _ = tetrahedralize_surface(v, f, settings, size_m=1.0)
    assert cell_components(one.tets, one.n_vertices)[0] == 1
    assert one.volumes().sum() == pytest.approx(1.0, rel=1e-3)  # the cube, already 1 m


def test_zero_thickness_sheet_becomes_a_thin_solid():
    x, y = np.meshgrid(np.linspace(0, 1, 9), np.linspace(0, 1, 9), indexing="ij")
    v = np.column_stack([x.ravel(), y.ravel(), 0.2 * x.ravel() ** 2])  # a bent leaf
    idx = np.arange(81).reshape(9, 9)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    f = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    mesh, info = tetrahedralize_surface(v, f, FAST, size_m=1.0)
    assert info["n_sheet_faces"] == len(f)
    assert_normalized(mesh)
    area = trimesh.Trimesh(v, f).area / np.ptp(v, axis=0).max() ** 2
    volume = mesh.volumes().sum()
    assert 0.5 * area * FAST.min_thickness < volume < 2 * area * FAST.min_thickness
    v[:, 2] = 0.0  # flat and not thickened, fTetWild keeps nothing: an error, not a silent drop
    with pytest.raises(MeshingError, match="no tets"):
        tetrahedralize_surface(v, f, load_profile("fast", {"min_thickness": 0.0,
                                                           "mesher": "ftetwild"}), size_m=1.0)


def test_time_limit_fails_the_input_only():
    v, f = sphere_with_hole()
    for mesher in ("gmsh", "ftetwild"):
        with pytest.raises(MeshingError, match="time limit"):
            run_mesher(mesher, v, f, load_profile("fast", {"time_limit_s": 0.05}), 1)


def test_flatten_base_gives_a_flat_bottom():
    s = trimesh.creation.icosphere(3)
    paper = load_profile("paper")  # the fast profile may round the rim by 1 % of the size
    mesh, _ = tetrahedralize_surface(np.asarray(s.vertices), np.asarray(s.faces), paper,
                                     flatten_base=0.15, size_m=1.0)
    assert_normalized(mesh)
    # a unit sphere cut 0.15 above its bottom: a flat disc of radius sqrt(0.15 (1 - 0.15)); the
    # bottom vertices (within the envelope of z = 0) span it
    base = mesh.vertices[mesh.vertices[:, 2] < paper.epsilon * np.sqrt(3)]
    r = np.sqrt(0.15 * 0.85)
    # the remeshed rim (a 46 degree edge) may be chamfered by about epsilon
    assert ConvexHull(base[:, :2]).volume == pytest.approx(np.pi * r**2, rel=0.1)
    assert np.linalg.norm(base[:, :2], axis=1).max() == pytest.approx(r, rel=0.05)


def test_tet_mesh_is_passed_through_with_its_vertex_order(tmp_path):
    box = box_mesh(2, 1, 1, size=(2.0, 1.0, 1.0))
    moved = box.with_vertices(box.vertices * 0.01 + [5.0, 5.0, 5.0])
    mesh_io.write_veg(tmp_path / "in.veg", moved)
    rec = tetrahedralize_file(tmp_path / "in.veg", tmp_path / "out.vtu", FAST, size_m=1.0)
    out = mesh_io.read_tetmesh(tmp_path / "out.vtu")
    assert rec["mesher"]["remeshed"] is False
    np.testing.assert_array_equal(out.tets, box.tets)
    expected = box.vertices / 2.0 - [0.5, 0.25, 0.0]
    np.testing.assert_allclose(out.vertices, expected, atol=1e-12)
    assert_normalized(out)


def test_stage_writes_vtu_and_sidecar(tmp_path):
    v, f = sphere_with_hole()
    src = tmp_path / "open.obj"
    mesh_io.write_surface(src, v * 3.0, f[:, ::-1])  # inside-out and 3 units wide: no matter
    rec = tetrahedralize_file(src, tmp_path / "o.vtu", FAST, up="y", size_m=0.5)
    side = json.loads((tmp_path / "o.json").read_text())
    assert side == json.loads(json.dumps(rec))
    made = side["provenance"]
    assert side["n_components"] == 1
    assert made["inputs"]["input"] == {"file": str(src),
                                       "sha256": hashlib.sha256(src.read_bytes()).hexdigest()}
    assert made["settings"]["tetrahedralize"]["epsilon"] == FAST.epsilon
    assert made["settings"]["options"]["up"] == "y" and made["versions"]["pytetwild"]
    out = mesh_io.read_tetmesh(tmp_path / "o.vtu")
    assert (out.n_vertices, out.n_tets) == (side["n_vertices"], side["n_tets"])
    assert_normalized(out, size=0.5)
    assert side["min_dihedral_deg"] > 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o.json", "o.vtu", "open.obj"]


# -- errors through the function and the CLI ---------------------------------------------------

def bad_inputs(tmp_path):
    (tmp_path / "empty.obj").write_text("# no faces\n")
    (tmp_path / "nan.obj").write_text("v 0 0 0\nv 1 0 inf\nv 0 1 0\nf 1 2 3\n")
    (tmp_path / "shape.xyz").write_text("0 0 0\n")
    (tmp_path / "garbage.stl").write_bytes(b"\x00\x01garbage")
    # all vertices on one line: named as such before the mesher (fTetWild crashes on it)
    (tmp_path / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nv 3 0 0\nf 1 2 3\nf 2 3 4\n")
    return {
        "missing.obj": (InputError, "no such file"),
        "empty.obj": (InputError, "no triangles"),
        "nan.obj": (InputError, "not all finite"),
        "shape.xyz": (InputError, "unknown mesh format"),
        "garbage.stl": (InputError, "no triangles"),
        "flat.obj": (InputError, "all vertices lie on one line"),
    }


def test_errors_through_the_function(tmp_path):
    for name, (kind, text) in bad_inputs(tmp_path).items():
        with pytest.raises(kind, match=text) as err:
            tetrahedralize_file(tmp_path / name, tmp_path / "o.vtu", FAST)
        assert str(err.value).startswith(str(tmp_path / name))
        assert not (tmp_path / "o.vtu").exists()


def test_errors_through_the_cli(tmp_path):
    runner = CliRunner()
    for name, (_, text) in bad_inputs(tmp_path).items():
        result = runner.invoke(app, ["tetrahedralize", str(tmp_path / name), "-o",
                                     str(tmp_path / "o.vtu"), "--resolution", "fast"])
        assert result.exit_code == 1, name
        lines = result.output.strip().splitlines()
        assert len(lines) == 1 and name in lines[0], result.output
        assert re.search(text, lines[0]), result.output
        assert "Traceback" not in result.output
    result = runner.invoke(app, ["--debug", "tetrahedralize", str(tmp_path / "missing.obj"),
                                 "-o", str(tmp_path / "o.vtu")])
    assert isinstance(result.exception, InputError)
    result = runner.invoke(app, ["tetrahedralize", str(tmp_path / "empty.obj"), "-o",
                                 str(tmp_path / "o.vtu"), "--up", "w"])
    assert result.exit_code == 1 and "up: 'w' is not one of z, -z" in result.output


def test_cli_success(tmp_path):
    v, f = sphere_with_hole()
    mesh_io.write_surface(tmp_path / "s.stl", v, f)
    result = CliRunner().invoke(app, ["tetrahedralize", str(tmp_path / "s.stl"), "-o",
                                      str(tmp_path / "s.vtu"), "-r", "fast"])
    assert result.exit_code == 0, result.output
    side = json.loads((tmp_path / "s.json").read_text())
    assert f"{side['n_tets']} tets" in result.output


# -- real meshes (bounded: small ones at the fast profile) ---------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("name", ["spot.obj", "BeanFlower_open_white.obj", "octopus-low.mesh"])
def test_real_meshes_fast_profile(shared_data, tmp_path, name):
    rec = tetrahedralize_file(shared_data / "meshes" / name, tmp_path / "o.vtu", FAST, size_m=1.0)
    out = mesh_io.read_tetmesh(tmp_path / "o.vtu")
    assert_normalized(out)
    # .mesh: its own tets; the flower's largest piece is a closed petal 0.6 % of its size
    # thick, meshed from its own 64 triangles (thin slab tets)
    assert rec["min_dihedral_deg"] > {"spot.obj": 5.0}.get(name, 0.2)
    expected = {"spot.obj": 1, "BeanFlower_open_white.obj": 8, "octopus-low.mesh": 1}[name]
    assert rec["n_components"] == expected
    if name == "octopus-low.mesh":  # passed through: same vertices (order kept) and tets
        src = mesh_io.read_tetmesh(shared_data / "meshes" / name)
        np.testing.assert_array_equal(out.tets, src.tets)
        np.testing.assert_allclose(out.vertices, surface.normalize(src.vertices, 1.0), atol=1e-12)


# -- the deterministic mesher: boundary distances on analytic shapes, determinism ----------------

def boundary_distances(mesh, v, f):
    """(output -> input, input -> output) sampled Hausdorff distances over the output's bbox
    diagonal; v, f the input normalized like the output (size 1)."""
    diag = float(np.linalg.norm(np.ptp(mesh.vertices, axis=0)))
    bf = mesh.boundary_faces()
    return (directed_hausdorff(mesh.vertices, bf, v, f, 20_000) / diag,
            directed_hausdorff(v, f, mesh.vertices, bf, 20_000) / diag)


def thin_rod(radius=0.02, length=1.0):
    m = trimesh.creation.cylinder(radius=radius, height=length, sections=16)
    return np.asarray(m.vertices) @ surface.up_rotation("x").T, np.asarray(m.faces)


ANALYTIC = {
    "sphere": lambda: (np.asarray(trimesh.creation.icosphere(3).vertices),
                       np.asarray(trimesh.creation.icosphere(3).faces)),
    "box": lambda: (np.asarray(trimesh.creation.box(extents=(1.0, 0.6, 0.4)).vertices),
                    np.asarray(trimesh.creation.box(extents=(1.0, 0.6, 0.4)).faces)),
    "thin plate": lambda: (np.asarray(trimesh.creation.box(extents=(1.0, 0.8, 0.02)).vertices),
                           np.asarray(trimesh.creation.box(extents=(1.0, 0.8, 0.02)).faces)),
    "thin rod": thin_rod,
}


@pytest.mark.parametrize("name", list(ANALYTIC))
def test_boundary_of_closed_analytic_shapes_within_one_percent(name):
    v, f = ANALYTIC[name]()
    mesh, info = tetrahedralize_surface(v, f, FAST, size_m=1.0)
    assert info["name"] == "gmsh" and info["route"] == "direct"
    assert_normalized(mesh)
    out_in, in_out = boundary_distances(mesh, surface.normalize(v, 1.0), f)
    assert max(out_in, in_out) < 0.01, (out_in, in_out)
    volume = abs(float(trimesh.Trimesh(surface.normalize(v, 1.0), f).volume))
    # a rod 4 % of the diagonal wide keeps a polygonal cross-section within the Hausdorff bound
    assert mesh.volumes().sum() == pytest.approx(volume, rel=0.15 if name == "thin rod" else 0.03)


def test_open_and_self_overlapping_input_takes_the_isosurface_and_keeps_a_thin_rod():
    """A closed box with a thin open tube standing on one face: not a manifold, so the
    winding-number isosurface repairs it; the tube (thinner than a fast-profile cell) is kept."""
    bv, bf = ANALYTIC["box"]()
    rv, rf = thin_rod(radius=0.004, length=0.6)
    keep = np.abs(rv[rf].mean(axis=1)[:, 0]) < 0.29  # no end caps: an open tube
    v = np.concatenate([bv, rv + [0.8, 0.0, 0.0]])  # from the box's face x = 0.5 to x = 1.1
    f = np.concatenate([bf, rf[keep] + len(bv)])
    settings = load_profile("fast", {"grid_cells": 256})  # the paper profile's grid
    mesh, info = tetrahedralize_surface(v, f, settings, keep_all_components=True, size_m=1.0)
    assert info["route"] == "isosurface"
    assert_normalized(mesh)
    _, in_out = boundary_distances(mesh, surface.normalize(v, 1.0), f)
    assert in_out < 0.01
    assert np.ptp(mesh.vertices[:, 0]) == pytest.approx(1.0, abs=1e-9)  # the rod sets the length
    assert cell_components(mesh.tets, mesh.n_vertices)[0] == 1


def test_open_sphere_one_sided_distance_and_capped_hole():
    v, f = sphere_with_hole()
    mesh, info = tetrahedralize_surface(v, f, FAST, size_m=1.0)
    assert info["holes_capped"] == 1
    out_in, in_out = boundary_distances(mesh, surface.normalize(v, 1.0), f)
    assert in_out < 0.01
    assert out_in > 0.01  # the cap: far from any input face, allowed for open inputs


def test_no_inverted_tets_and_gmsh_settings_change_the_mesh():
    v, f = ANALYTIC["sphere"]()
    coarse, _ = tetrahedralize_surface(v, f, FAST, size_m=1.0)
    fine, _ = tetrahedralize_surface(v, f, load_profile("paper"), size_m=1.0)
    for mesh in (coarse, fine):
        assert np.all(mesh.volumes() > 0)
    assert fine.n_tets > 2 * coarse.n_tets


DETERMINISM = """
import hashlib, sys, numpy as np, trimesh
from physcomp.mesh.tetrahedralize import load_profile, tetrahedralize_surface
s = trimesh.creation.icosphere(3)
keep = np.asarray(s.triangles_center)[:, 2] < 0.8
v = np.concatenate([np.asarray(s.vertices), np.asarray(s.vertices) * 0.3 + [1.2, 0, 0]])
f = np.concatenate([np.asarray(s.faces)[keep], np.asarray(s.faces) + len(s.vertices)])
mesh, info = tetrahedralize_surface(v, f, load_profile("fast", {"num_threads": int(sys.argv[1])}),
                                    keep_all_components=True, size_m=1.0)
print(info["name"], info["route"], hashlib.sha256(mesh.vertices.tobytes() + mesh.tets.tobytes()).hexdigest())
"""


def test_same_input_gives_byte_identical_meshes_in_fresh_processes():
    """An open sphere plus a separate small ball (isosurface route): the same bytes in
    fresh processes, with one thread and with two."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("IGL_NUM_THREADS", None)
    runs = [subprocess.run([sys.executable, "-c", DETERMINISM, str(n)], capture_output=True,
                           text=True, env=env, cwd=ROOT, check=True).stdout.split()
            for n in (1, 1, 2)]
    assert runs[0][:2] == ["gmsh", "isosurface"]
    assert runs[0] == runs[1] == runs[2]


def test_a_mesh_split_by_the_repair_keeps_its_largest_piece_and_says_so():
    """A repair can split a part joined only by a thin neck (wheat_spike: 3 pieces, 1.8 % of
    the volume, left floating with nothing to hold them): the largest piece by volume is
    kept, and the count and volume share of the others are returned for the sidecar."""
    from physcomp.mesh.tetmesh import TetMesh
    from physcomp.mesh.tetrahedralize import largest_piece

    big, small = box_mesh(2, 2, 2, size=(1.0, 1.0, 1.0)), box_mesh(1, 1, 1, size=(0.5, 0.5, 0.5))
    mesh = TetMesh(np.concatenate([big.vertices, small.vertices + 3.0]),
                   np.concatenate([big.tets, small.tets + big.n_vertices]))
    tets, dropped, share = largest_piece(mesh)
    assert dropped == 1 and share == pytest.approx(0.125 / 1.125)
    assert np.array_equal(tets, big.tets)
    assert largest_piece(big) == (big.tets, 0, 0.0)


def test_a_default_mesher_that_makes_no_tet_hands_over_to_the_fallback(monkeypatch):
    """gmsh can return an empty mesh without an error (the stanford bunny at the fast
    profile): that is a failure of the default, so fTetWild gets its turn, recorded."""
    from physcomp.mesh import tetrahedralize as tz
    from physcomp.mesh.child import ChildResult

    real = tz.run_task

    def empty_gmsh(task, arrays, options, **kw):
        if task == "gmsh":
            return ChildResult({"vertices": np.zeros((0, 3)), "tets": np.zeros((0, 4), int)},
                               {}, 0.0, 0.0)
        return real(task, arrays, options, **kw)

    monkeypatch.setattr(tz, "run_task", empty_gmsh)
    box = trimesh.creation.box((1.0, 1.0, 1.0))
    mesh, info = tetrahedralize_surface(np.asarray(box.vertices), np.asarray(box.faces),
                                        load_profile("fast"), size_m=0.05)
    assert info["name"] == "ftetwild" and "gmsh produced no tets" in info["fallback_reason"]
    assert mesh.n_tets > 0
    with pytest.raises(MeshingError, match="produced no tets"):
        tetrahedralize_surface(np.asarray(box.vertices), np.asarray(box.faces),
                               TetrahedralizeSettings(fallback=False), size_m=0.05)
