"""Saving and loading beds: .npz, and .vtu / .xdmf point clouds.

.npz: arrays ``positions`` (N, 3), ``radii`` (N,), ``box_min``, ``box_max``
(3,), ``periodic`` (bool), and ``seed`` and ``params`` as JSON strings.

.vtu (through meshio, binary so float64 is kept bit for bit): the centres as
points with vertex cells and point data ``radius`` and ``diameter``; the
container and parameters in VTK field data (``box_min``, ``box_max``,
``periodic`` and ``metadata_json``, the UTF-8 bytes of a JSON document),
which meshio reads back into ``mesh.field_data``.

.xdmf: written here as a single self-contained XDMF 3 file with XML data
items (17 significant digits, so float64 round-trips exactly), a Polyvertex
topology and the same point data, so ParaView needs no companion .h5 file.
The container and parameters sit in an ``Information`` element.  meshio reads
it (meshio's XDMF reader needs h5py); ``load_bed`` does not need h5py.

Every file is written to a temporary file in the target directory and moved
into place with ``os.replace``, so a failed write never leaves a partial file.
"""

import io
import json
import os
import pathlib
import tempfile
import zipfile
import zlib
from xml.etree import ElementTree

import meshio
import numpy as np

from packing.bed import Bed
from packing.errors import PackingError

BED_SUFFIXES = (".npz", ".vtu", ".xdmf")
# the arrays of an .npz bed (a bed prepared by taichi-dem adds its own)
NPZ_ENTRIES = ("positions", "radii", "box_min", "box_max", "periodic", "seed", "params")
_XDMF_INFORMATION_NAME = "taichi_dem.packing.bed"
SAVED_FILE_MODE = 0o644


def _metadata(bed):
    return {
        "box_min": bed.box_min.tolist(),
        "box_max": bed.box_max.tolist(),
        "periodic": bed.periodic,
        "seed": bed.seed,
        "params": bed.params,
    }


def _bed_from_metadata(positions, radii, metadata):
    return Bed(
        positions=positions,
        radii=radii,
        box_min=np.array(metadata["box_min"], dtype=np.float64),
        box_max=np.array(metadata["box_max"], dtype=np.float64),
        periodic=bool(metadata["periodic"]),
        seed=metadata["seed"],
        params=metadata["params"],
    )


def _suffix(path):
    suffix = pathlib.Path(path).suffix.lower()
    if suffix not in BED_SUFFIXES:
        raise PackingError(f"path = {str(path)!r} has an unknown suffix; use one of {', '.join(BED_SUFFIXES)}")
    return suffix


def write_atomically(path, write):
    """Call ``write(temporary_path)`` and move the result to ``path``; remove it if anything fails."""
    path = pathlib.Path(path)
    descriptor, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(descriptor)
    try:
        write(temporary)
        # mkstemp creates the file private (0600); a saved bed is an ordinary file.
        os.chmod(temporary, SAVED_FILE_MODE)
        os.replace(temporary, path)
    except BaseException:
        if os.path.exists(temporary):
            os.remove(temporary)
        raise


def _write_npz(bed, path):
    with open(path, "wb") as stream:
        np.savez(
            stream,
            positions=bed.positions,
            radii=bed.radii,
            box_min=bed.box_min,
            box_max=bed.box_max,
            periodic=np.array(bed.periodic),
            seed=np.array(json.dumps(bed.seed)),
            params=np.array(json.dumps(bed.params)),
        )


def _read_npz(path):
    with np.load(path, allow_pickle=False) as data:
        metadata = {
            "box_min": data["box_min"],
            "box_max": data["box_max"],
            "periodic": bool(data["periodic"]),
            "seed": json.loads(str(data["seed"])),
            "params": json.loads(str(data["params"])),
        }
        return _bed_from_metadata(data["positions"], data["radii"], metadata)


def _point_cloud(bed):
    return meshio.Mesh(
        points=bed.positions,
        cells=[("vertex", np.arange(bed.n, dtype=np.int64).reshape(-1, 1))],
        point_data={"radius": bed.radii, "diameter": bed.diameters},
    )


def _write_vtu(bed, path):
    meshio.write(path, _point_cloud(bed), file_format="vtu", binary=True)
    # meshio reads VTU field data but does not write it: add it as ASCII arrays
    # (17 significant digits keep float64 exact).
    tree = ElementTree.parse(path)
    field_data = ElementTree.Element("FieldData")
    arrays = {
        "box_min": ("Float64", [f"{value:.17g}" for value in bed.box_min]),
        "box_max": ("Float64", [f"{value:.17g}" for value in bed.box_max]),
        "periodic": ("Int64", [str(int(bed.periodic))]),
        "metadata_json": ("UInt8", [str(byte) for byte in json.dumps(_metadata(bed)).encode("utf-8")]),
    }
    for name, (vtk_type, values) in arrays.items():
        array = ElementTree.SubElement(
            field_data, "DataArray", type=vtk_type, Name=name, NumberOfTuples=str(len(values)), format="ascii"
        )
        array.text = " ".join(values)
    tree.getroot().find("UnstructuredGrid").insert(0, field_data)
    tree.write(path, encoding="utf-8", xml_declaration=True)


def _read_vtu(path):
    # meshio's VTU reader itself: meshio.read prints and exits the interpreter on a file it cannot parse
    mesh = meshio.vtu.read(str(path))
    if "metadata_json" not in mesh.field_data:
        raise PackingError(f"path = {str(path)!r} has no bed metadata; it was not written by packing.save_bed")
    metadata = json.loads(mesh.field_data["metadata_json"].astype(np.uint8).tobytes().decode("utf-8"))
    return _bed_from_metadata(mesh.points, mesh.point_data["radius"], metadata)


def _xdmf_data_item(parent, array):
    dimensions = " ".join(str(size) for size in array.shape)
    if array.dtype.kind == "f":
        attributes, number_format = {"DataType": "Float", "Precision": "8"}, "%.17g"
    else:
        attributes, number_format = {"DataType": "Int", "Precision": "8"}, "%d"
    text = io.StringIO()
    np.savetxt(text, array.reshape(array.shape[0], -1), fmt=number_format)
    item = ElementTree.SubElement(parent, "DataItem", Dimensions=dimensions, Format="XML", **attributes)
    item.text = "\n" + text.getvalue()


def _write_xdmf(bed, path):
    root = ElementTree.Element("Xdmf", Version="3.0")
    grid = ElementTree.SubElement(ElementTree.SubElement(root, "Domain"), "Grid", Name="bed")
    # meshio parses the text of an Information element as XML and reads its
    # children as integer tags: an empty element there keeps meshio.read working.
    information = ElementTree.SubElement(
        grid, "Information", Name=_XDMF_INFORMATION_NAME, Value=json.dumps(_metadata(bed))
    )
    information.text = "<metadata/>"
    geometry = ElementTree.SubElement(grid, "Geometry", GeometryType="XYZ")
    _xdmf_data_item(geometry, bed.positions)
    topology = ElementTree.SubElement(grid, "Topology", TopologyType="Polyvertex", NumberOfElements=str(bed.n))
    _xdmf_data_item(topology, np.arange(bed.n, dtype=np.int64).reshape(-1, 1))
    for name, values in (("radius", bed.radii), ("diameter", bed.diameters)):
        attribute = ElementTree.SubElement(grid, "Attribute", Name=name, AttributeType="Scalar", Center="Node")
        _xdmf_data_item(attribute, values)
    ElementTree.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)


def _read_xdmf(path):
    grid = ElementTree.parse(path).getroot().find("Domain/Grid")
    information = None if grid is None else grid.find(f"Information[@Name='{_XDMF_INFORMATION_NAME}']")
    if information is None:
        raise PackingError(f"path = {str(path)!r} has no bed metadata; it was not written by packing.save_bed")

    def values(element):
        shape = tuple(int(size) for size in element.find("DataItem").attrib["Dimensions"].split())
        return np.array(element.find("DataItem").text.split(), dtype=np.float64).reshape(shape)

    radius = next(a for a in grid.findall("Attribute") if a.attrib["Name"] == "radius")
    return _bed_from_metadata(
        values(grid.find("Geometry")), values(radius).ravel(), json.loads(information.attrib["Value"])
    )


_WRITERS = {".npz": _write_npz, ".vtu": _write_vtu, ".xdmf": _write_xdmf}
_READERS = {".npz": _read_npz, ".vtu": _read_vtu, ".xdmf": _read_xdmf}


def save_bed(bed, path):
    """Write ``bed`` to ``path`` (.npz, .vtu or .xdmf, chosen by the suffix), atomically."""
    writer = _WRITERS[_suffix(path)]
    write_atomically(path, lambda temporary: writer(bed, temporary))


# What reading a truncated, damaged or foreign file can raise, besides PackingError.
_READ_ERRORS = (OSError, ValueError, KeyError, TypeError, IndexError, AttributeError, StopIteration, EOFError,
                RecursionError, zipfile.BadZipFile, zlib.error, ElementTree.ParseError, meshio.ReadError)


def load_bed(path):
    """Read a bed written by ``save_bed``.

    Every key is checked for presence, the arrays for shape ((N, 3) positions, (N,) radii,
    (3,) box corners), finite values, positive radii and N >= 1 (``Bed``); a truncated, damaged
    or foreign file raises ``PackingError`` with one line naming it."""
    reader = _READERS[_suffix(path)]
    if not pathlib.Path(path).is_file():
        raise PackingError(f"path = {str(path)!r} does not exist; give the path of a saved bed")
    try:
        return reader(path)
    except PackingError as exc:
        if str(path) in str(exc):
            raise
        raise PackingError(f"path = {str(path)!r} is not a valid bed file: {exc}") from None
    except _READ_ERRORS as exc:
        detail = " ".join(str(exc).split())[:200] or type(exc).__name__
        if "pickled" in detail:
            detail = "not an .npz archive"
        raise PackingError(f"path = {str(path)!r} is not a readable bed file (truncated, damaged or not written by "
                           f"taichi-dem pack): {detail}") from None
