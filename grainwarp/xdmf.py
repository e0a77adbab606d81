"""XDMF sidecars: a run's HDF5 file opened by ParaView as a time series.

    grainwarp.xdmf.write("results/column_collapse.h5")   # -> results/column_collapse.xmf
    grainwarp xdmf results/column_collapse.h5             # the same from the command line

The sidecar (XDMF 2, read by ParaView's "Xdmf Reader" and VTK's vtkXdmfReader) holds
three temporal collections, one grid per frame, whose arrays are hyperslabs of the HDF5
file's datasets (nothing is copied; the sidecar names the file by its base name, so the
two move together):

- spheres: points at `frames/sphere_x` with radius, grain id, template id, the sphere's
  velocity `frames/sphere_v` and its grain's long axis;
- grains: points at `frames/centre3` with velocity, spin and long axis (for glyphs);
- walls: the walls present at the frame (`frames/wall_active`), planes as quads (2D:
  lines) clipped to the run's bounding box, boxes as hexahedra (2D: quads), inline;
- fluid (an immersed run): the fluid's cells as a regular grid (3DCoRectMesh) with the
  cell data eps, p, u and solid (the cells inside a wall's solid; `/fluid`).

In ParaView: open the .xmf, choose the Xdmf Reader, then Point Gaussian (radius) or
Glyph (sphere, scale by radius) on "spheres".
"""

from __future__ import annotations

import os
from xml.sax.saxutils import quoteattr

import numpy as np

from .checks import InputError

PLANE, BOX = 0, 1  # kernels.enums.Wall (not imported: reading a file needs no Warp)


def sidecar_path(h5_path: str) -> str:
    base = h5_path[:-len(".partial")] if h5_path.endswith(".partial") else h5_path
    root = os.path.splitext(base)[0]
    return root + (".partial.xmf" if h5_path.endswith(".partial") else ".xmf")


def _slab(h5name: str, dataset: str, k: int, shape: tuple, n_all: int, number: str = "Float",
          precision: int = 4) -> str:
    """A DataItem selecting frame k of a (n_all, *shape) dataset."""
    full = " ".join(str(x) for x in shape)
    rank = len(shape) + 1
    start = " ".join(["%d" % k] + ["0"] * (rank - 1))
    stride = " ".join(["1"] * rank)
    count = " ".join(["1"] + [str(x) for x in shape])
    dims = " ".join(str(x) for x in shape)
    return (f'<DataItem ItemType="HyperSlab" Dimensions="{dims}" Type="HyperSlab">'
            f'<DataItem Dimensions="3 {rank}" Format="XML">{start} {stride} {count}</DataItem>'
            f'<DataItem Dimensions="{n_all} {full}" NumberType="{number}" Precision="{precision}" Format="HDF">'
            f'{h5name}:/frames/{dataset}</DataItem></DataItem>')


def _fluid_slab(h5name: str, dataset: str, k: int, shape: tuple, n_all: int, number: str = "Float",
                precision: int = 4) -> str:
    """Frame k of /fluid/DATASET (`_slab` of the fluid group)."""
    return _slab(h5name, dataset, k, shape, n_all, number, precision).replace(f"{h5name}:/frames/{dataset}", f"{h5name}:/fluid/{dataset}")


def _whole(h5name: str, path: str, shape: tuple, number: str, precision: int) -> str:
    dims = " ".join(str(x) for x in shape)
    return (f'<DataItem Dimensions="{dims}" NumberType="{number}" Precision="{precision}" Format="HDF">'
            f'{h5name}:{path}</DataItem>')


def _attribute(name: str, center: str, kind: str, item: str) -> str:
    return f'<Attribute Name={quoteattr(name)} AttributeType="{kind}" Center="{center}">{item}</Attribute>'


def _plane_quad(n, offset, lo, hi, dim):
    """The plane n.x = offset clipped to the box [lo, hi]: 4 corners (2D: 2 ends)."""
    n = np.asarray(n, float)
    c = lo + 0.5 * (hi - lo)
    c = c - (n @ c - offset) * n  # the box centre projected on the plane
    span = float(np.linalg.norm(hi - lo))
    if dim == 2:
        t = np.array([-n[1], n[0], 0.0])
        return np.stack([c - 0.5 * span * t, c + 0.5 * span * t])
    a = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    h = 0.5 * span
    return np.stack([c - h * a - h * b, c + h * a - h * b, c + h * a + h * b, c - h * a + h * b])


def _box_cells(lo, hi, dim):
    if dim == 2:
        return np.array([[lo[0], lo[1], 0], [hi[0], lo[1], 0], [hi[0], hi[1], 0], [lo[0], hi[1], 0]], float)
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    return np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                     [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], float)


def _walls_grid(f, k: int, t: float, bounds, dim: int) -> str:
    active = f["frames/wall_active"][k].astype(bool)
    kinds = f["model/wall_kind"][()]
    pts, cells, used = [], [], 0
    for w in np.flatnonzero(active):
        if kinds[w] == PLANE:
            p = _plane_quad(f["model/wall_normal"][w], float(f["model/wall_offset"][w]), *bounds, dim)
        else:
            p = _box_cells(f["model/wall_lo"][w], f["model/wall_hi"][w], dim)
        cells.append((kinds[w], list(range(used, used + len(p)))))
        used += len(p)
        pts.append(p)
    head = f'<Grid Name="walls" GridType="Uniform"><Time Value="{t!r}"/>'
    if not pts:
        return head + ('<Topology TopologyType="Polyvertex" NumberOfElements="0"/><Geometry GeometryType="XYZ">'
                       '<DataItem Dimensions="0 3" Format="XML"></DataItem></Geometry></Grid>')
    xyz = np.concatenate(pts)
    # a mixed topology: each cell its type code, (for lines the count), then its nodes
    codes = {(PLANE, 2): [2, 2], (PLANE, 3): [5], (BOX, 2): [5], (BOX, 3): [9]}  # polyline 2 / quad / hexahedron
    mixed = []
    for kind, nodes in cells:
        mixed += codes[(int(kind), dim)] + nodes
    topo = (f'<Topology TopologyType="Mixed" NumberOfElements="{len(cells)}"><DataItem Dimensions="{len(mixed)}" '
            f'NumberType="Int" Format="XML">{" ".join(map(str, mixed))}</DataItem></Topology>')
    geo = (f'<Geometry GeometryType="XYZ"><DataItem Dimensions="{len(xyz)} 3" NumberType="Float" Precision="8" '
           f'Format="XML">{" ".join(repr(float(v)) for v in xyz.ravel())}</DataItem></Geometry>')
    return head + topo + geo + "</Grid>"


def write(h5_path: str, out: str | None = None) -> str:
    """Write the XDMF sidecar of a run's HDF5 file (complete, interrupted or killed);
    returns its path. out: another path for it (not a directory)."""
    from .runfile import open_run

    out = sidecar_path(h5_path) if out is None else os.fspath(out)
    if os.path.isdir(out):
        raise InputError(f"XDMF output {out!r} is a directory; give a file name such as "
                         f"{os.path.join(out, 'run.xmf')!r}")
    rel = os.path.relpath(os.path.abspath(h5_path), os.path.dirname(os.path.abspath(out)))
    with open_run(h5_path) as f:
        if "frames/sphere_v" not in f:
            raise InputError(f"{h5_path!r} has no ParaView fields (written before grainwarp's XDMF support); "
                             "run it again")
        nf = int(f["progress"][0]) if "progress" in f else f["frames/time"].shape[0]
        times = f["frames/time"][:nf]
        ns, nb = f["frames/sphere_x"].shape[1], f["frames/centre3"].shape[1]
        dim = int(f["model"].attrs["dim"])
        sx = f["frames/sphere_x"][:nf]
        r = f["model/sphere_radius"][()]
        lo = sx.min(axis=(0, 1)) - 2 * r.max() if nf else np.zeros(3)
        hi = sx.max(axis=(0, 1)) + 2 * r.max() if nf else np.ones(3)
        if dim == 2:
            lo[2], hi[2] = 0.0, 0.0
        bounds = (lo, hi)
        n_all = int(f["frames/time"].shape[0])  # a killed run's datasets can hold one frame past /progress
        grids = {"spheres": [], "grains": [], "walls": []}
        if "fluid" in f:
            grids["fluid"] = []
            fl = f["fluid"]
            nxyz = [int(x) for x in fl.attrs["shape"]]
            flo = [float(x) for x in fl.attrs["lo"]]
            hsp = float(fl.attrs["spacing"])
            cells = tuple(nxyz[::-1])
            n_fl = int(fl["eps"].shape[0])
        for k in range(nf):
            t = float(times[k])
            body = _whole(rel, "/model/sphere_body", (ns,), "Int", 4)
            grids["spheres"].append(
                f'<Grid Name="spheres" GridType="Uniform"><Time Value="{t!r}"/>'
                f'<Topology TopologyType="Polyvertex" NumberOfElements="{ns}" NodesPerElement="1"/>'
                f'<Geometry GeometryType="XYZ">{_slab(rel, "sphere_x", k, (ns, 3), n_all)}</Geometry>'
                + _attribute("radius", "Node", "Scalar", _whole(rel, "/model/sphere_radius", (ns,), "Float", 4))
                + _attribute("grain", "Node", "Scalar", body)
                + _attribute("velocity", "Node", "Vector", _slab(rel, "sphere_v", k, (ns, 3), n_all))
                + "</Grid>")
            grids["grains"].append(
                f'<Grid Name="grains" GridType="Uniform"><Time Value="{t!r}"/>'
                f'<Topology TopologyType="Polyvertex" NumberOfElements="{nb}" NodesPerElement="1"/>'
                f'<Geometry GeometryType="XYZ">{_slab(rel, "centre3", k, (nb, 3), n_all)}</Geometry>'
                + _attribute("template", "Node", "Scalar", _whole(rel, "/model/template", (nb,), "Int", 4))
                + _attribute("velocity", "Node", "Vector", _slab(rel, "velocity3", k, (nb, 3), n_all))
                + _attribute("spin", "Node", "Vector", _slab(rel, "spin3", k, (nb, 3), n_all))
                + _attribute("axis", "Node", "Vector", _slab(rel, "axis3", k, (nb, 3), n_all))
                + "</Grid>")
            grids["walls"].append(_walls_grid(f, k, t, bounds, dim))
            if "fluid" in grids and k < n_fl:
                # dimensions, origin and spacing slowest first (z y x), as XDMF's CoRectMesh reads them
                grids["fluid"].append(
                    f'<Grid Name="fluid" GridType="Uniform"><Time Value="{t!r}"/>'
                    f'<Topology TopologyType="3DCoRectMesh" Dimensions="{nxyz[2] + 1} {nxyz[1] + 1} {nxyz[0] + 1}"/>'
                    f'<Geometry GeometryType="ORIGIN_DXDYDZ">'
                    f'<DataItem Dimensions="3" NumberType="Float" Precision="8" Format="XML">{flo[2]!r} {flo[1]!r} '
                    f'{flo[0]!r}</DataItem>'
                    f'<DataItem Dimensions="3" NumberType="Float" Precision="8" Format="XML">{hsp!r} {hsp!r} '
                    f'{hsp!r}</DataItem></Geometry>'
                    + _attribute("porosity", "Cell", "Scalar", _fluid_slab(rel, "eps", k, cells, n_fl))
                    + _attribute("pressure", "Cell", "Scalar", _fluid_slab(rel, "p", k, cells, n_fl))
                    + _attribute("velocity", "Cell", "Vector", _fluid_slab(rel, "u", k, cells + (3,), n_fl))
                    + (_attribute("solid", "Cell", "Scalar", _fluid_slab(rel, "solid", k, cells, n_fl, "UChar", 1))
                       if "solid" in fl else "")
                    + "</Grid>")
    parts = ['<?xml version="1.0" ?>', '<Xdmf Version="2.0">', "<Domain>"]
    for name, gs in grids.items():
        parts.append(f'<Grid Name="{name}" GridType="Collection" CollectionType="Temporal">')
        parts += gs
        parts.append("</Grid>")
    parts += ["</Domain>", "</Xdmf>"]
    tmp = out + ".tmp"
    with open(tmp, "w") as fh:
        fh.write("\n".join(parts) + "\n")
    os.replace(tmp, out)
    return out
