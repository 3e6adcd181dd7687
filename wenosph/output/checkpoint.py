"""Checkpoints of a running job in HDF5, written atomically (engine.checkpoint holds the data).

One folder per job::

    state.h5       attrs format, case_hash, done (finished runs), meta (JSON);
                   current/ (the flow run in progress, if any): attrs t, step, outputs_done,
                   lists_version, fallbacks, rows and timings (JSON); arrays/<name> (the
                   scheme's state), lists/x, lists/z (the neighbour lists' build positions),
                   snapshots/<k>/ (the output times done: attrs step, time, t_hat, observables;
                   fields/<name>)
    run-0000.h5    a study's finished run k: attrs case, summary, table, timings, versions
    ...            (JSON) and snapshots/<k>/ as above; written once, when the run finished

Every file is written under a temporary name and moved into place (:func:`files.atomic_path`);
``state.h5`` last, so that it never names a finished run whose file is not there. Floats are
stored as they are (float64 datasets, JSON with ``repr`` precision, NaN and infinities kept), so
a resumed run continues from the very numbers it stopped at.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from engine import load_case
from engine.checkpoint import Checkpoint, FlowState
from engine.result import Result, Snapshot

from .files import atomic_path

FORMAT = 1
STATE = "state.h5"


class CheckpointUnreadable(ValueError):
    """A checkpoint folder that cannot be read back (missing, truncated, another format)."""


def _default(v: Any) -> Any:
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating):
        return float(v)
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, np.ndarray):
        return v.tolist()
    raise TypeError(f"not JSON: {type(v).__name__}")


def _dumps(v: Any) -> str:
    return json.dumps(v, default=_default, allow_nan=True)


def _write_snapshots(group: h5py.Group, snaps: list[Snapshot]) -> None:
    for k, s in enumerate(snaps):
        g = group.create_group(f"{k:04d}")
        g.attrs["step"] = int(s.step)
        g.attrs["time"] = float(s.time)
        g.attrs["t_hat"] = float(s.t_hat)
        g.attrs["observables"] = _dumps(s.observables)
        f = g.create_group("fields")
        for name, arr in s.fields.items():
            f.create_dataset(name, data=np.asarray(arr))


def _read_snapshots(group: h5py.Group) -> list[Snapshot]:
    out = []
    for key in sorted(group):
        g = group[key]
        out.append(
            Snapshot(
                step=int(g.attrs["step"]),
                time=float(g.attrs["time"]),
                t_hat=float(g.attrs["t_hat"]),
                fields={n: g["fields"][n][()] for n in g["fields"]},
                observables=json.loads(g.attrs["observables"]),
            )
        )
    return out


def _write_history(group: h5py.Group, history: dict) -> None:
    for name, values in history.items():
        group.create_dataset(name, data=np.asarray(values, dtype=np.float64))


def _read_history(f: h5py.Group) -> dict[str, np.ndarray]:
    g = f.get("history")
    return {} if g is None else {n: g[n][()] for n in g}


def _write_result(r: Result, path: Path) -> None:
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"] = FORMAT
        f.attrs["case"] = _dumps(r.case.model_dump(mode="json"))
        for name in ("summary", "table", "timings", "versions"):
            f.attrs[name] = _dumps(getattr(r, name))
        _write_snapshots(f.create_group("snapshots"), r.snapshots)
        _write_history(f.create_group("history"), r.history)


def _read_result(path: Path) -> Result:
    with h5py.File(path, "r") as f:
        return Result(
            case=load_case(json.loads(f.attrs["case"])),
            summary=json.loads(f.attrs["summary"]),
            table=json.loads(f.attrs["table"]),
            snapshots=_read_snapshots(f["snapshots"]),
            timings=json.loads(f.attrs["timings"]),
            versions=json.loads(f.attrs["versions"]),
            history=_read_history(f),
        )


def run_file(folder: Path, k: int) -> Path:
    return Path(folder) / f"run-{k:04d}.h5"


def write_checkpoint(ckpt: Checkpoint, folder: Path) -> Path:
    """Write ``ckpt`` into ``folder`` (created): finished runs not yet there, then the state."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for k, r in enumerate(ckpt.done):
        if not run_file(folder, k).is_file():
            _write_result(r, run_file(folder, k))
    path = folder / STATE
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"] = FORMAT
        f.attrs["case_hash"] = ckpt.case_hash
        f.attrs["done"] = len(ckpt.done)
        f.attrs["meta"] = _dumps(ckpt.meta)
        s = ckpt.current
        if s is not None:
            g = f.create_group("current")
            g.attrs["case_hash"] = s.case_hash
            g.attrs["t"] = float(s.t)
            g.attrs["step"] = int(s.step)
            g.attrs["outputs_done"] = int(s.outputs_done)
            g.attrs["lists_version"] = int(s.lists_version)
            g.attrs["fallbacks"] = int(s.fallbacks)
            g.attrs["rows"] = _dumps(s.rows)
            g.attrs["timings"] = _dumps(s.timings)
            a = g.create_group("arrays")
            for name, arr in s.arrays.items():
                a.create_dataset(name, data=np.asarray(arr, dtype=np.float64))
            if s.lists_x is not None:
                lists = g.create_group("lists")
                lists.create_dataset("x", data=s.lists_x)
                lists.create_dataset("z", data=s.lists_z)
            _write_snapshots(g.create_group("snapshots"), s.snapshots)
            _write_history(g.create_group("history"), s.history)
    return path


def read_checkpoint(folder: Path) -> Checkpoint:
    """The checkpoint in ``folder``; CheckpointUnreadable if there is none or it is damaged."""
    folder = Path(folder)
    path = folder / STATE
    if not path.is_file():
        raise CheckpointUnreadable(f"no checkpoint in {folder}")
    try:
        with h5py.File(path, "r") as f:
            if int(f.attrs["format"]) != FORMAT:
                raise CheckpointUnreadable(f"{path}: format {f.attrs['format']}, not {FORMAT}")
            current = None
            if "current" in f:
                g = f["current"]
                lists = g.get("lists")
                current = FlowState(
                    case_hash=str(g.attrs["case_hash"]),
                    t=float(g.attrs["t"]),
                    step=int(g.attrs["step"]),
                    outputs_done=int(g.attrs["outputs_done"]),
                    arrays={n: g["arrays"][n][()] for n in g["arrays"]},
                    lists_version=int(g.attrs["lists_version"]),
                    lists_x=lists["x"][()] if lists is not None else None,
                    lists_z=lists["z"][()] if lists is not None else None,
                    fallbacks=int(g.attrs["fallbacks"]),
                    snapshots=_read_snapshots(g["snapshots"]),
                    rows=json.loads(g.attrs["rows"]),
                    timings=json.loads(g.attrs["timings"]),
                    history={k: list(v) for k, v in _read_history(g).items()},
                )
            ckpt = Checkpoint(
                case_hash=str(f.attrs["case_hash"]),
                current=current,
                meta=json.loads(f.attrs["meta"]),
            )
            done = int(f.attrs["done"])
        ckpt.done = [_read_result(run_file(folder, k)) for k in range(done)]
    except CheckpointUnreadable:
        raise
    except Exception as e:  # truncated, not HDF5, a missing run file, a bad key ...
        raise CheckpointUnreadable(f"{folder}: {type(e).__name__}: {e}") from None
    return ckpt


__all__ = ["CheckpointUnreadable", "read_checkpoint", "write_checkpoint"]
