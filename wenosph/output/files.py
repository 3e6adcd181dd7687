"""Result files of a run or a study, written atomically; usable without the service.

:func:`write_result` is what the worker and the ``wenosph run`` command call. Into one folder it
writes

* ``result.json`` - :meth:`engine.Result.to_dict` (error norms, table, timings, versions,
  outputs); for a study also ``runs``: each run's case, summary, timings, outputs and file;
* ``table.csv`` and ``table.json`` - the same rows (the error table);
* ``probes.csv`` - a run's probe time series, where its problem has probes (a wave gauge);
* ``<stem>.png`` - every figure of :func:`wenosph.output.plots.figures_for` (a run's at every
  output time: ``<stem>_t<k>.png`` for the earlier ones);
* HDF5 in H5MD layout (:mod:`wenosph.output.hdf5`): ``result.h5`` for one run, ``<run name>.h5`` for
  each run of a study; beside each an XDMF view (``.xdmf``) that ParaView opens.

Each file is written to a temporary name in the same folder and moved into place with
:func:`os.replace`, so a reader never sees a half-written file.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

MEDIA_TYPES = {
    ".json": "application/json",
    ".csv": "text/csv",
    ".png": "image/png",
    ".h5": "application/x-hdf5",
    ".xdmf": "application/xml",
}


def umask() -> int:
    """The process's umask, read without changing it (Linux), else by setting it back at once."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextmanager
def atomic_path(final: Path) -> Iterator[Path]:
    """A temporary path beside ``final``; moved onto ``final`` if the block succeeds.

    The file gets the mode a plain ``open`` would give it (0666 less the umask), not the 0600
    of a temporary file: result files are for whoever may read the folder.
    """
    final = Path(final)
    fd, tmp = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~umask())
        os.replace(tmp, final)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json(path: Path, data: Any) -> Path:
    with atomic_path(path) as tmp:
        # allow_nan=False: the data are already JSON-safe (non-finite floats are null)
        tmp.write_text(json.dumps(data, indent=1, allow_nan=False) + "\n")
    return path


def _cell(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)  # round-trips exactly
    if isinstance(v, dict | list):
        return json.dumps(v)
    return v


def write_csv(path: Path, rows: list[dict[str, Any]]) -> Path:
    """Rows as CSV; columns in order of first appearance, empty cells for missing or null."""
    columns = list(dict.fromkeys(k for r in rows for k in r))
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=columns, restval="", lineterminator="\n")
            w.writeheader()
            for r in rows:
                w.writerow({k: _cell(v) for k, v in r.items()})
    return path


def write_figures(result: Any, folder: Path) -> dict[str, Path]:
    from .plots import iter_figures

    out = {}
    for stem, fig in iter_figures(result):
        final = folder / f"{stem}.png"
        with atomic_path(final) as tmp:
            fig.savefig(tmp, format="png")
        out[final.name] = final
    return out


def write_hdf5(result: Any, path: Path) -> dict[str, Path]:
    """One run's H5MD file and its XDMF view beside it (``<stem>.h5``, ``<stem>.xdmf``)."""
    from .hdf5 import write_h5md, write_xdmf

    path = Path(path)
    xdmf = path.with_suffix(".xdmf")
    with atomic_path(path) as tmp:
        write_h5md(result, tmp)
    with atomic_path(xdmf) as tmp:
        # the view names the HDF5 file it reads: the final name, written once that file exists
        write_xdmf(path, tmp, h5_name=path.name)
    return {path.name: path, xdmf.name: xdmf}


def _run_entry(label: str, value: int, r: Any, parameter: str, file: str) -> dict[str, Any]:
    d = r.to_dict()
    d.pop("versions", None)
    return {"series": label, parameter: value, "file": file, **d}


def write_result(result: Any, folder: Path) -> dict[str, Path]:
    """Write every file of ``result`` (an :class:`engine.Result`) into ``folder``.

    Returns {file name: path}. The folder is created if needed; existing files of the same names
    are replaced.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    data = result.to_dict()

    if result.case.problem == "study":
        parameter = result.case.parameter
        data["runs"] = []
        for label, value, r in result.runs:
            name = f"{r.case.name}.h5"
            files.update(write_hdf5(r, folder / name))
            data["runs"].append(_run_entry(label, value, r, parameter, name))
    else:
        files.update(write_hdf5(result, folder / "result.h5"))
        if result.history:
            rows = [
                dict(zip(result.history, vals, strict=True))
                for vals in zip(*result.history.values(), strict=True)
            ]
            files["probes.csv"] = write_csv(folder / "probes.csv", rows)

    files.update(write_figures(result, folder))
    files["table.json"] = write_json(folder / "table.json", data["table"])
    files["table.csv"] = write_csv(folder / "table.csv", data["table"])
    # result.json last: its presence marks a complete folder
    files["result.json"] = write_json(folder / "result.json", data)
    return dict(sorted(files.items()))


def list_files(folder: Path) -> list[Path]:
    """The result files of a folder (regular files, no hidden or temporary ones), sorted."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    return sorted(
        p
        for p in folder.iterdir()
        if p.is_file() and not p.is_symlink() and not p.name.startswith(".")
    )


def sha256_file(path: Path) -> str:
    """SHA-256 of a file's bytes, read in chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def manifest(folder: Path) -> dict[str, dict[str, Any]]:
    """{name: {"size", "sha256"}} of a finished result folder's files (recorded at finish)."""
    return {
        p.name: {"size": p.stat().st_size, "sha256": sha256_file(p)} for p in list_files(folder)
    }


def check_manifest(
    folder: Path, recorded: dict[str, dict[str, Any]], digest: tuple[str, ...] | str = ()
) -> list[str]:
    """What differs between ``folder`` and its recorded manifest: every file there with its
    size, and the SHA-256 of the names in ``digest`` (``"all"``: every file). [] if whole."""
    folder = Path(folder)
    problems = []
    for name, want in sorted(recorded.items()):
        p = folder / name
        try:
            size = p.stat().st_size
        except OSError:
            problems.append(f"{name} is missing")
            continue
        if size != want["size"]:
            problems.append(f"{name} has {size} bytes, {want['size']} were written")
        elif (digest == "all" or name in digest) and sha256_file(p) != want["sha256"]:
            problems.append(f"{name} has changed since it was written (SHA-256 differs)")
    return problems


def clone_folder(src: Path, dst: Path) -> None:
    """Copy a finished result folder to ``dst`` (hard links where possible), atomically.

    The copy is assembled in a temporary sibling of ``dst`` and renamed into place; raises
    FileNotFoundError if ``src`` disappears meanwhile (the temporary folder is then removed).
    """
    src, dst = Path(src), Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dst.name}.", dir=dst.parent))
    try:
        os.chmod(tmp, 0o777 & ~umask())  # a folder as mkdir makes it, not mkdtemp's 0700
        names = list_files(src)
        if not (src / "result.json").is_file():
            raise FileNotFoundError(src / "result.json")
        for p in names:
            try:
                os.link(p, tmp / p.name)
            except OSError:
                shutil.copy2(p, tmp / p.name)
        os.replace(tmp, dst)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def remove_folder(folder: Path) -> None:
    shutil.rmtree(folder, ignore_errors=True)
