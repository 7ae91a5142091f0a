"""kapka export: each format read back by an independent reader matches the recording."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

import kapka

pxr = pytest.importorskip("pxr", reason="the export extra (usd-core) is not installed")
plyfile = pytest.importorskip("plyfile", reason="plyfile (test extra) is not installed")
pytest.importorskip("vtkmodules", reason="the export extra (vtk) is not installed")

from helpers import assert_one_line_error, kapka_cli  # noqa: E402

from kapka.export.frames import ExportError, select_frames  # noqa: E402
from kapka.files import atomic_output  # noqa: E402
from kapka.recording import Recording  # noqa: E402


@pytest.fixture(scope="module")
def cube_nk(tmp_path_factory):
    """The cube scene, 6^3 particles, 0.1 s: 7 frames of a falling block."""
    path = tmp_path_factory.mktemp("cube") / "cube.nk"
    scene = kapka.load_scene("cube", {"simulation.duration": 0.1, "blocks.0.count": [6, 6, 6]})
    kapka.simulate(scene, path)
    return path


@pytest.fixture(scope="module")
def flat_nk(tmp_path_factory):
    """A short 2D dam break: exports put its particles at z = 0."""
    path = tmp_path_factory.mktemp("flat") / "flat.nk"
    scene = kapka.load_scene(
        "dam_break_2d", {"simulation.duration": 0.05, "fluid.particle_radius": 0.02}
    )
    kapka.simulate(scene, path)
    return path


def recorded(path):
    """(times, [(ids, position, velocity, density)] per frame) straight from the .nk file."""
    with Recording.open(path) as rec:
        frames = [rec.frame(i) for i in range(len(rec))]
        return rec.times.copy(), frames


def as_3d(values):
    out = np.zeros((len(values), 3), np.float32)
    out[:, : values.shape[1]] = values
    return out


def test_usd_stage_holds_every_frame_time_sampled(tmp_path, cube_nk):
    from pxr import Usd, UsdGeom

    times, frames = recorded(cube_nk)
    out = tmp_path / "cube.usdc"
    run = kapka_cli("export", str(cube_nk), "--format", "usd", "-o", str(out), "--quiet")
    assert run.returncode == 0, run.stderr
    stage = Usd.Stage.Open(str(out))
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    rate = stage.GetTimeCodesPerSecond()
    assert rate == 60.0  # the cube scene's output rate
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0, len(frames) - 1)
    points = UsdGeom.Points(stage.GetPrimAtPath("/kapka/fluid"))
    codes = points.GetPointsAttr().GetTimeSamples()
    assert len(codes) == len(frames)
    np.testing.assert_allclose(np.array(codes) / rate, times, atol=1e-9)
    for code, frame in zip(codes, frames, strict=True):
        position = np.array(points.GetPointsAttr().Get(code), np.float32)
        velocity = np.array(points.GetVelocitiesAttr().Get(code), np.float32)
        widths = np.array(points.GetWidthsAttr().Get(code))
        np.testing.assert_array_equal(position, frame.position)  # float32 exactly
        np.testing.assert_array_equal(velocity, frame.velocity)
        np.testing.assert_allclose(widths, 0.02)  # the particles' spacing, 2 r
        assert list(points.GetIdsAttr().Get(code)) == list(frame.ids)
        primvars = UsdGeom.PrimvarsAPI(points)
        for name in ("density", "pressure"):
            values = np.array(primvars.GetPrimvar(name).Get(code), np.float32)
            np.testing.assert_array_equal(values, frame.particles[name])


def test_usd_frame_selection_keeps_the_recording_time_codes(tmp_path, cube_nk):
    from pxr import Usd, UsdGeom

    out = tmp_path / "part.usda"
    run = kapka_cli("export", str(cube_nk), "--format", "usd", "-o", str(out), "--frames", "1:6:2")
    assert run.returncode == 0, run.stderr
    assert "3 frames" in run.stdout
    stage = Usd.Stage.Open(str(out))
    points = UsdGeom.Points(stage.GetPrimAtPath("/kapka/fluid"))
    assert points.GetPointsAttr().GetTimeSamples() == [1.0, 3.0, 5.0]
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (1, 5)
    assert out.read_text().startswith("#usda")  # .usda is the text form


def test_ply_sequence_has_position_velocity_density_and_pressure(tmp_path, cube_nk):
    _, frames = recorded(cube_nk)
    run = kapka_cli("export", str(cube_nk), "--format", "ply", "--quiet", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    folder = cube_nk.parent / "cube_ply"  # default: next to the recording
    files = sorted(folder.glob("cube_*.ply"))
    assert [f.name for f in files] == [f"cube_{i:04d}.ply" for i in range(len(frames))]
    for path, frame in zip(files, frames, strict=True):
        vertex = plyfile.PlyData.read(str(path))["vertex"]
        position = np.stack([vertex["x"], vertex["y"], vertex["z"]], axis=1)
        velocity = np.stack([vertex["vx"], vertex["vy"], vertex["vz"]], axis=1)
        np.testing.assert_array_equal(position, frame.position)
        np.testing.assert_array_equal(velocity, frame.velocity)
        np.testing.assert_array_equal(vertex["density"], frame.density)
        np.testing.assert_array_equal(vertex["pressure"], frame.pressure)
        np.testing.assert_array_equal(vertex["id"], frame.ids)


def test_vtk_series_opens_with_times_and_point_data(tmp_path, cube_nk):
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOXML import vtkXMLPolyDataReader

    times, frames = recorded(cube_nk)
    out = tmp_path / "series"
    run = kapka_cli("export", str(cube_nk), "--format", "vtk", "-o", str(out), "--quiet")
    assert run.returncode == 0, run.stderr
    datasets = ET.parse(out / "cube.pvd").getroot().find("Collection").findall("DataSet")
    assert len(datasets) == len(frames)
    np.testing.assert_allclose([float(d.get("timestep")) for d in datasets], times, rtol=1e-8)
    for entry, frame in zip(datasets, frames, strict=True):
        reader = vtkXMLPolyDataReader()
        reader.SetFileName(str(out / entry.get("file")))
        reader.Update()
        poly = reader.GetOutput()
        assert poly.GetNumberOfVerts() == len(frame.ids)  # drawable in every representation
        np.testing.assert_array_equal(vtk_to_numpy(poly.GetPoints().GetData()), frame.position)
        data = poly.GetPointData()
        np.testing.assert_array_equal(vtk_to_numpy(data.GetArray("velocity")), frame.velocity)
        np.testing.assert_allclose(
            vtk_to_numpy(data.GetArray("speed")), np.linalg.norm(frame.velocity, axis=1), rtol=1e-6
        )
        np.testing.assert_array_equal(vtk_to_numpy(data.GetArray("density")), frame.density)
        np.testing.assert_array_equal(vtk_to_numpy(data.GetArray("pressure")), frame.pressure)


def test_2d_recordings_export_at_z_zero(tmp_path, flat_nk):
    _, frames = recorded(flat_nk)
    run = kapka_cli("export", str(flat_nk), "--format", "ply", "-o", str(tmp_path), "--quiet")
    assert run.returncode == 0, run.stderr
    vertex = plyfile.PlyData.read(str(tmp_path / "flat_0000.ply"))["vertex"]
    position = np.stack([vertex["x"], vertex["y"], vertex["z"]], axis=1)
    np.testing.assert_array_equal(position, as_3d(frames[0].position))
    assert np.all(vertex["z"] == 0.0)


def test_existing_output_is_kept_without_force(tmp_path, cube_nk):
    out = tmp_path / "cube.usdc"
    assert kapka_cli("export", str(cube_nk), "--format", "usd", "-o", str(out)).returncode == 0
    before = out.read_bytes()
    again = kapka_cli("export", str(cube_nk), "--format", "usd", "-o", str(out), "--frames", "0")
    assert again.returncode == 2
    assert again.stderr.strip().splitlines() == [
        f"kapka: error: {out} exists; use --force to overwrite it"
    ]
    assert out.read_bytes() == before
    forced = kapka_cli(
        "export", str(cube_nk), "--format", "usd", "-o", str(out), "--frames", "0", "--force"
    )
    assert forced.returncode == 0 and out.read_bytes() != before

    folder = tmp_path / "seq"
    assert kapka_cli("export", str(cube_nk), "--format", "ply", "-o", str(folder)).returncode == 0
    refused = kapka_cli("export", str(cube_nk), "--format", "ply", "-o", str(folder))
    assert refused.returncode == 2 and "--force" in refused.stderr
    shorter = kapka_cli(
        "export", str(cube_nk), "--format", "ply", "-o", str(folder), "--frames", ":2", "--force"
    )
    assert shorter.returncode == 0
    assert sorted(p.name for p in folder.iterdir()) == ["cube_0000.ply", "cube_0001.ply"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--format", "usd", "--frames", "7"], "--frames 7: the recording has frames 0 to 6"),
        (["--format", "usd", "--frames", "a:b"], "expected N or START:STOP:STEP"),
        (["--format", "usd", "--frames", "::0"], "STEP must be a positive"),
        (["--format", "usd", "-o", "x.abc"], "x.abc: a USD file name ends in .usdc"),
        (["--format", "stl"], "invalid choice: 'stl'"),
    ],
)
def test_bad_requests_are_one_line_errors(tmp_path, cube_nk, args, message):
    run = kapka_cli("export", str(cube_nk), *args, cwd=tmp_path)
    assert run.returncode == 2
    assert_one_line_error(run, message)
    assert list(tmp_path.iterdir()) == []


def test_missing_recording_is_one_line_error(tmp_path):
    run = kapka_cli("export", "none.nk", "--format", "ply", cwd=tmp_path)
    assert run.returncode == 2
    assert run.stderr.strip() == "kapka: error: none.nk: no such recording"


@pytest.mark.parametrize("spec", ["0", "-1", "2:", ":3", "1:6:2", "::3", "-3:", "5:100"])
def test_frame_selection_follows_python_slices(spec):
    count = 7
    selected = select_frames(spec, count)
    if ":" in spec:
        assert list(selected) == list(
            range(count)[slice(*(int(p) if p else None for p in spec.split(":")))]
        )
    else:
        assert list(selected) == [int(spec) % count]


def test_interrupted_write_leaves_no_file_under_the_final_name(tmp_path):
    target = tmp_path / "out.ply"
    with pytest.raises(KeyboardInterrupt), atomic_output(target) as temp:
        temp.write_bytes(b"half a file")
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_an_empty_selection_is_refused():
    with pytest.raises(ExportError, match="selects no frame"):
        select_frames("3:3", 7)
