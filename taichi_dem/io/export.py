"""`taichi-dem export INPUT OUT`: a checkpoint or a bed file as a mesh for ParaView.

INPUT is a run folder (its final state, final.npz, written when the run ended; else its last
checkpoint, checkpoint.npz), a final.npz or checkpoint.npz, or a bed saved by `taichi-dem pack` or
`prepare` (.npz, .vtu, .xdmf). An .npz is told by its entries, not its name, so a renamed checkpoint
is still one; only an .npz too damaged to tell goes by its name. OUT, by extension: for a checkpoint
.vtu, .vtk or .xdmf (meshio; .xdmf needs h5py), for a bed the bed formats .npz, .vtu or .xdmf.
Points carry `radius` (and for checkpoints `velocity`, `force`, `n_contacts`, `id`, `ejected`).
Both files are checked before anything is written.
"""

import zipfile
import zlib
from pathlib import Path

import numpy as np

from ..errors import SceneError
from .output import check_output_file, write_output_file

CHECKPOINT_TARGETS = (".vtu", ".vtk", ".xdmf")


FINAL_NAME = "final.npz"


def _state_file(source):
    """(file, what) of the state a run folder's export writes: its final state, else its last checkpoint."""
    from . import checkpoint

    if not source.is_dir():
        return source, "the final state" if source.name == FINAL_NAME else "the checkpoint"
    if (source / FINAL_NAME).is_file():
        return source / FINAL_NAME, "the final state"
    if (source / checkpoint.CHECKPOINT_NAME).is_file():
        return source / checkpoint.CHECKPOINT_NAME, "the last checkpoint (the run has not ended: no final.npz)"
    raise SceneError(f"export: {str(source)!r} holds neither {FINAL_NAME} nor {checkpoint.CHECKPOINT_NAME}; give a "
                     f"folder written by taichi-dem run, or a bed file")


def _npz_entries(path):
    """The entry names of an .npz (its index alone), or None when it cannot be read as an archive."""
    try:
        with np.load(path, allow_pickle=False) as data:
            return set(data.files) if hasattr(data, "files") else None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error):
        return None


def _is_run_state(source):
    """Whether INPUT is a run's state (a run folder, a checkpoint or final state) rather than a bed: an
    .npz by its entries; one whose entries say neither by its name, so that the loader it was meant
    for says what is wrong with it."""
    import packing

    from . import checkpoint

    if source.is_dir():
        return True
    if source.suffix.lower() != ".npz":
        return False
    entries = _npz_entries(source) or set()
    if checkpoint.META_ENTRY in entries:
        return True
    if entries & set(packing.io.NPZ_ENTRIES):
        return False
    return source.name in (checkpoint.CHECKPOINT_NAME, FINAL_NAME)


def _checkpoint_mesh(path):
    from . import checkpoint
    from .frames import frame_mesh

    arrays, meta = checkpoint.load(path)
    n = len(arrays["state.radius"])
    ejected = np.zeros(n, dtype=np.int32)
    if meta.get("outcome"):
        ejected[[int(k) for k in meta["outcome"]["ejected"]]] = 1
    position = arrays["state.position"]
    period = checkpoint.period_of(meta)
    if period is not None:                    # as the frames show them: in the periodic box
        position = period.wrap(position)[0]
    mesh = frame_mesh(position, arrays["state.radius"], arrays["state.velocity"],
                      arrays["state.force"], arrays["state.n_contacts"], ejected, arrays.get("state.angular_velocity"))
    step = int(arrays["step"])
    return mesh, step, step * float(arrays["dt"])


def export(source, target):
    """Write INPUT as OUT; returns a line saying what was written."""
    from .frames import write_mesh_atomically

    source, target = Path(source), Path(target)
    if not source.exists():
        raise SceneError(f"export: {str(source)!r} does not exist; give a run folder, a checkpoint.npz or a bed file")
    if _is_run_state(source):
        check_output_file("export: OUT", target, CHECKPOINT_TARGETS)
        if target.suffix.lower() == ".xdmf":
            try:
                import h5py  # noqa: F401  (meshio writes XDMF data to HDF5)
            except ImportError:
                raise SceneError(f"export: OUT {str(target)!r}: meshio writes .xdmf through h5py, which is not "
                                 f"installed; pip install h5py, or write .vtu") from None
        state, what = _state_file(source)
        mesh, step, time = _checkpoint_mesh(state)
        write_output_file("export: OUT", target, lambda path: write_mesh_atomically(path, mesh))
        return f"wrote {target}: {what}, step {step:,} (t = {time:.4g} s), {len(mesh.points)} particles"
    import packing

    check_output_file("export: OUT", target, packing.io.BED_SUFFIXES)
    try:
        bed = packing.load_bed(source)
    except packing.PackingError as exc:
        raise SceneError(f"export: {exc} (INPUT is a run folder, a checkpoint.npz or a bed file)") from None
    write_output_file("export: OUT", target, lambda path: packing.save_bed(bed, path))
    return f"wrote {target}: the bed, {len(bed.radii)} particles"


def cmd_export(args):
    print(export(args.input, args.output))
    return 0


def add_parser(sub):
    p = sub.add_parser("export", help="write a checkpoint or bed as a mesh file (meshio)")
    p.add_argument("input", help="run folder, checkpoint.npz, or bed file")
    p.add_argument("output", help="mesh file: .vtu, .xdmf, ...")
    p.set_defaults(func=cmd_export)
