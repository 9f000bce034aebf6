"""Result files, always written atomically (temporary file in the same folder, then rename).

Never called from kernels. A refused scene writes nothing: the output folder is created only
when the first result is written.
"""

import csv
import io
import json
import math
import os
import tempfile
from pathlib import Path

from ..errors import SceneError, did_you_mean

TRACK_COLUMNS = ("time", "name", "x", "y", "z", "vx", "vy", "vz", "n_contacts", "max_overlap")
SPIN_COLUMNS = ("wx", "wy", "wz")                # rad/s, with the rotation effect


def track_columns(has_rotation):
    return TRACK_COLUMNS + (SPIN_COLUMNS if has_rotation else ())


def check_output_file(flag, path, suffixes):
    """Refuse an output file before any work: a suffix not in `suffixes`, a folder in its place, a
    file where one of its folders should be, or a folder that cannot be written (read-only, no
    permission). Missing folders are fine (they are created)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in suffixes:
        raise SceneError(f"{flag} {str(path)!r} has an unknown suffix{did_you_mean(suffix, suffixes)}; "
                         f"use one of {', '.join(suffixes)}")
    if path.is_dir():
        raise SceneError(f"{flag} {str(path)!r} is a folder; give a file name ending in {', '.join(suffixes)}")
    for parent in path.parents:
        if parent.exists() and not parent.is_dir():
            raise SceneError(f"{flag} {str(path)!r}: '{parent}' is a file, not a folder; give another path")
    folder = _existing_folder(path.parent)
    if not os.access(folder, os.W_OK | os.X_OK):
        raise SceneError(f"{flag} {str(path)!r} cannot be written: the folder '{folder}' is not writable; give a "
                         f"path you can write to")


def _existing_folder(path):
    """`path`, or its nearest ancestor that exists (the folder where writing it starts)."""
    path = Path(path)
    while not os.path.lexists(path) and path.parent != path:
        path = path.parent
    return path


def write_output_file(flag, path, write):
    """Create the folders of an output file, then write(path); an OS failure is a one-line SceneError."""
    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        write(path)
    except OSError as exc:
        raise SceneError(f"{flag} {str(path)!r} cannot be written: {exc.strerror or exc}") from None


def file_mode():
    """The mode a plain new file gets under the user's umask (0666 & ~umask), as open() would give."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write_with(path, write):
    """Call write(temporary path) for a file beside `path` with the same suffix, then rename it.
    The file gets the user's umask (mkstemp's temporary files are 0600)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_bytes(path, data: bytes):
    def write(tmp):
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())

    atomic_write_with(path, write)


def atomic_write_text(path, text: str):
    atomic_write_bytes(path, text.encode())


def _clean(value):
    """JSON has no NaN/Inf: write them as null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


def summary_json(summary) -> str:
    return json.dumps(_clean(summary), indent=2) + "\n"


def write_summary(out_dir, summary):
    atomic_write_text(Path(out_dir) / "summary.json", summary_json(summary))


def csv_text(rows, header=None):
    """CSV lines (floats with 17 digits, so they read back exactly), with a header line if given."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    if header is not None:
        writer.writerow(header)
    for row in rows:
        writer.writerow([f"{v:.17g}" if isinstance(v, float) else v for v in row])
    return buffer.getvalue()




class SeriesFile:
    """A CSV time series written as a run goes: rows are appended to a hidden `.NAME.part` file (at
    checkpoints and at the end), which becomes NAME by an atomic rename when the run ends, so a
    reader never sees a partial NAME. A checkpoint records the part file's length; a resumed run
    cuts the series back to that length (from the part file, or from NAME of a run that ended) and
    goes on appending, so the rows of a resumed run are those of an uninterrupted one."""

    def __init__(self, out_dir, name, columns):
        self.path = Path(out_dir) / name
        self.part = Path(out_dir) / f".{name}.part"
        self.columns = tuple(columns)
        self.pending = []
        self.length = None            # bytes in the part file; None: not started

    def _start(self):
        header = csv_text([], self.columns).encode()
        atomic_write_bytes(self.part, header)
        self.length = len(header)

    def flush(self):
        """Append the pending rows; returns the part file's length."""
        if self.length is None:
            self._start()
        if self.pending:
            data = csv_text(self.pending).encode()
            with open(self.part, "r+b") as f:
                f.truncate(self.length)         # drop anything a killed append left beyond the last record
                f.seek(self.length)
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            self.length += len(data)
            self.pending = []
        return self.length

    def finish(self):
        self.flush()
        os.replace(self.part, self.path)
        self.length = None

    def state(self):
        return self.length

    def restored(self, length):
        """The series' first `length` bytes (a checkpoint's record), checked; nothing is written, so a
        resume can check every series before it changes any."""
        source = self.part if self.part.is_file() else self.path
        try:
            with open(source, "rb") as f:
                data = f.read(length)
        except OSError as exc:
            raise SceneError(f"cannot resume the series '{self.path}': {exc.strerror or exc}; its rows up to "
                             f"the checkpoint are needed") from None
        if len(data) != length or not data.startswith(csv_text([], self.columns).encode()):
            raise SceneError(f"'{source}' is shorter than its checkpoint records ({len(data)} of {length} bytes) or "
                             f"not this run's series; the run folder was changed since the checkpoint")
        return data

    def restore(self, data):
        """Continue the series from `data` (what restored() returned): the part file is cut back to it."""
        try:
            atomic_write_bytes(self.part, data)
        except OSError as exc:
            raise SceneError(f"cannot resume the series '{self.path}': {exc.strerror or exc}; make room (or make "
                             f"the folder writable) and resume again") from None
        self.length = len(data)
        self.pending = []


# what a run writes into its folder: another run's files there are refused unless --overwrite
RUN_FILES = ("summary.json", "tracks.csv", "energy.csv", "ejected_tracks.csv", ".tracks.csv.part", ".energy.csv.part",
             ".ejected_tracks.csv.part", "checkpoint.npz", "final.npz", "frames.pvd", "frames")


def run_files_in(out_dir):
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        return []
    return [name for name in RUN_FILES if os.path.lexists(out_dir / name)]


def clear_run_files(out_dir):
    """Remove a run's files from out_dir, never following links (a link is removed itself)."""
    import shutil

    for name in run_files_in(out_dir):
        path = Path(out_dir) / name
        if path.is_symlink() or not path.is_dir():
            path.unlink()
        else:
            shutil.rmtree(path)
    remove_stale_temporaries(out_dir)


def remove_stale_temporaries(out_dir):
    """Remove what the atomic writes of a killed run left: `.STEM.XXXXXXXX.SUFFIX` (atomic_write_with's
    temporary files) beside a run file or a frame. The file each was to replace is whole; they are not
    part of any result."""
    out_dir = Path(out_dir)
    places = [(out_dir, f".{Path(name).stem}.????????{Path(name).suffix}") for name in RUN_FILES if name != "frames"]
    places.append((out_dir / "frames", ".*.????????.vtu"))
    for folder, pattern in places:
        if folder.is_dir() and not folder.is_symlink():
            for path in folder.glob(pattern):
                if path.is_symlink() or path.is_file():
                    path.unlink()


def check_writable_dir(flag, out_dir):
    """Refuse an output folder that cannot be created or written, before any work (nothing is created)."""
    out_dir = Path(out_dir)
    probe = _existing_folder(out_dir)
    if not probe.is_dir():
        what = "is a file" if probe == out_dir else f"cannot be created: '{probe}' is a file, not a folder"
        raise SceneError(f"{flag} {str(out_dir)!r} {what}; give a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        where = "" if probe == out_dir else f" (its folder '{probe}' is not writable)"
        raise SceneError(f"{flag} {str(out_dir)!r} is not writable{where}; give a folder you can write to")
