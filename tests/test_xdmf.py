"""XDMF sidecars: every dataset the sidecar names exists with the shape it declares, and
VTK's Xdmf reader (ParaView's) loads the frames with the right points, arrays and walls."""

import os
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest
from conftest import DIMS

from grainwarp import collapse, xdmf
from grainwarp.checks import InputError
from grainwarp.cli import main as cli


def run(tmp_path, dim):
    out = str(tmp_path / f"col{dim}.h5")
    args = ["--dim", str(dim), "--grains", "20", "--settle-max", "0.1", "--run-max", "0.05", "--frame-every", "0.01",
            "--out", out, "--quiet"]
    if dim == 2:
        args += ["--L0", "0.05"]
    collapse.main(args)
    return out


def check_items(xmf: str):
    """Every HDF DataItem: the dataset exists and has the declared shape; every hyperslab
    selects inside it and yields the declared result. Returns the temporal grids."""
    root = ET.parse(xmf).getroot()
    here = os.path.dirname(xmf)
    items = 0
    for item in root.iter("DataItem"):
        if item.get("Format") == "HDF":
            name, path = item.text.strip().split(":")
            with h5py.File(os.path.join(here, name), "r") as f:
                assert path in f, path
                assert tuple(int(x) for x in item.get("Dimensions").split()) == f[path].shape, path
            items += 1
    for slab in root.iter("DataItem"):
        if slab.get("ItemType") == "HyperSlab":
            sel, ref = list(slab)
            start, stride, count = np.array(sel.text.split(), int).reshape(3, -1)
            full = np.array(ref.get("Dimensions").split(), int)
            assert np.all(start + (count - 1) * stride < full) and np.all(stride == 1)
            assert np.prod(count) == np.prod([int(x) for x in slab.get("Dimensions").split()])
    assert items > 0
    return {g.get("Name"): [c for c in g if c.tag == "Grid"] for g in root.find("Domain")}


@DIMS
def test_the_sidecar_names_existing_datasets_with_their_shapes(dim, tmp_path):
    out = run(tmp_path, dim)
    xmf = out[:-3] + ".xmf"
    assert os.path.exists(xmf)
    grids = check_items(xmf)
    with h5py.File(out) as f:
        n = f["frames/time"].shape[0]
        active = f["frames/wall_active"][()]
    assert sorted(grids) == ["grains", "spheres", "walls"] and all(len(g) == n for g in grids.values())
    assert active[0].sum() == active[-1].sum() + 1  # the gate, gone after the release


@DIMS
def test_vtk_xdmf_reader_loads_the_frames(dim, tmp_path):
    pytest.importorskip("vtkmodules.vtkIOXdmf2")
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as SDDP
    from vtkmodules.vtkIOXdmf2 import vtkXdmfReader

    out = run(tmp_path, dim)
    with h5py.File(out) as f:
        sx, t = f["frames/sphere_x"][()], f["frames/time"][()]
        sv, ax = f["frames/sphere_v"][()], f["frames/axis3"][()]
        radius, active = f["model/sphere_radius"][()], f["frames/wall_active"][()]
    r = vtkXdmfReader()
    r.SetFileName(out[:-3] + ".xmf")
    r.UpdateInformation()
    info = r.GetOutputInformation(0)
    steps = [info.Get(SDDP.TIME_STEPS(), i) for i in range(info.Length(SDDP.TIME_STEPS()))]
    np.testing.assert_allclose(steps, t, rtol=1e-12)
    for k in (0, len(t) - 1):
        r.UpdateTimeStep(steps[k])
        blocks = r.GetOutputDataObject(0)
        got = {blocks.GetMetaData(i).Get(blocks.NAME()): blocks.GetBlock(i) for i in range(blocks.GetNumberOfBlocks())}
        spheres, grains, walls = got["spheres"], got["grains"], got["walls"]
        assert spheres.GetNumberOfPoints() == sx.shape[1] and grains.GetNumberOfPoints() == ax.shape[1]
        np.testing.assert_array_equal(vtk_to_numpy(spheres.GetPoints().GetData()), sx[k])
        np.testing.assert_array_equal(vtk_to_numpy(spheres.GetPointData().GetArray("velocity")), sv[k])
        np.testing.assert_array_equal(vtk_to_numpy(spheres.GetPointData().GetArray("radius")), radius)
        np.testing.assert_array_equal(vtk_to_numpy(grains.GetPointData().GetArray("axis")), ax[k])
        assert walls.GetNumberOfCells() == active[k].sum()


def test_sidecar_of_a_killed_run_and_bad_paths(tmp_path, capsys):
    """`grainwarp xdmf` writes the sidecar of any run file (a killed run's partial file
    too); a directory as output is refused and nothing is written."""
    out = run(tmp_path, 3)
    os.remove(out[:-3] + ".xmf")
    assert cli(["xdmf", out]) == 0 and os.path.exists(out[:-3] + ".xmf")
    os.mkdir(tmp_path / "dir.xmf")
    with pytest.raises(InputError, match="is a directory"):
        xdmf.write(out, str(tmp_path / "dir.xmf"))
    assert cli(["xdmf", out, "--out", str(tmp_path / "dir.xmf")]) == 2
    assert "is a directory" in capsys.readouterr().err
    assert cli(["xdmf", str(tmp_path / "missing.h5")]) == 2
