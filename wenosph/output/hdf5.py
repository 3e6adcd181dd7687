"""One HDF5 file per run, in the H5MD layout (https://www.nongnu.org/h5md/h5md.html, 1.1).

Layout written by :func:`write_h5md` (readable with plain h5py; nothing here needs an H5MD
library)::

    /h5md                      attrs version = [1, 1]
    /h5md/author               attrs name
    /h5md/creator              attrs name = "wenosph", version = engine version
    /particles/<group>/box     attrs dimension = 2, boundary = [..]; dataset edges if periodic
    /particles/<group>/<field>/{step, time, value}   one element per snapshot field
    /particles/<group>/position/{step, time, value}  (frames, N, 2) from x, z
    /particles/<group>/velocity/{step, time, value}  (frames, N, 2) from vx, vz (when present)
    /observables/<name>/{step, time, value}           (frames,) per snapshot observable, and t_hat
    /observables/probes/<name>/{step, time, value}    (samples,) each probe's time series and t_hat
                               (problems with probes: a wave gauge, a pressure sensor)
    /parameters                attrs problem, spec (JSON), versions (JSON), summary (JSON),
                               timings (JSON); subgroups case/ and versions/ with one attribute
                               per key
    /xdmf/<group>/index        (N,) int32: 0 .. N-1, the particles as XDMF polyvertex cells
    /xdmf/<group>/<field>/<k>  (N[, 2]): frame k of particles/<group>/<field>/value, an HDF5
                               virtual dataset (a view, no copy) of position and each scalar field
    /xdmf/<group>/velocity3/<k>  (N, 3): frame k's velocity with a zero third component (a view
                               of velocity/value and of /xdmf/<group>/zero), for vector readers

:func:`write_xdmf` adds an XDMF view of the same file for ParaView and VisIt. It reads each
frame through the ``/xdmf`` views and gives the polyvertex topology its explicit index data
item and nodes per element: every ParaView XDMF reader opens it (the legacy "XDMF Reader" and
both Xdmf3 readers; the Xdmf3 readers of ParaView 5.11 crash on hyperslab data items and on a
polyvertex without an index), checked by ``tests/test_paraview.py`` where ParaView is installed.
Its time values are the problem's own output times (``t_hat``, as the case asked for them); each
frame carries the physical time in seconds as a grid attribute ``time`` (ParaView: field data),
and the velocity as a vector attribute ``velocity`` beside its components ``vx`` and ``vz``.

``<group>`` is ``fluid`` and, when a snapshot has a ``kind`` field (0 fluid, 1 boundary), also
``boundary``: the particles are split by kind, and ``kind`` itself is not stored. Within a group the
``step`` and ``time`` datasets are written once and hard-linked into every element, as H5MD
allows. Each field's ``value`` has shape (frames, N) (N the group's particle count); if a group's
count changes between snapshots, shorter frames are padded with NaN (or -1 for integers) and a
``count`` element records each frame's count.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from engine import problems as registry

H5MD_VERSION = (1, 1)
GROUPS = {0: "fluid", 1: "boundary"}
# vector elements the H5MD convention names, from scalar fields of the snapshots
VECTORS = {"position": ("x", "z"), "velocity": ("vx", "vz")}


def _box(case: Any) -> tuple[list[str], np.ndarray | None, np.ndarray]:
    """Boundary conditions of the box, its edges (periodic directions) and the particles' extent.

    From the problem's own description (:meth:`engine.problems.Problem.describe`); H5MD's
    ``edges`` is written when a direction is periodic (an open direction gets the extent's
    length there, as the standard asks for a box of dimension entries).
    """
    d = registry.get(case.problem).describe(case)
    lengths = (d.box.Lx, d.box.Lz)
    ext = np.array(d.extent, dtype=np.float64)
    boundary = ["periodic" if L > 0 else "none" for L in lengths]
    if not any(L > 0 for L in lengths):
        return boundary, None, ext
    span = (ext[2] - ext[0], ext[3] - ext[1])
    edges = np.array([L if L > 0 else s for L, s in zip(lengths, span, strict=True)])
    return boundary, edges, ext


def _groups(fields: Mapping[str, np.ndarray]) -> dict[str, dict[str, np.ndarray]]:
    """Split one snapshot's fields by particle kind."""
    fields = {k: np.asarray(v) for k, v in fields.items()}
    kind = fields.pop("kind", None)
    if kind is None:
        return {"fluid": fields}
    out: dict[str, dict[str, np.ndarray]] = {}
    for code in np.unique(kind):
        name = GROUPS.get(int(code), f"kind{int(code)}")
        sel = kind == code
        out[name] = {k: v[sel] if v.shape[:1] == kind.shape else v for k, v in fields.items()}
    return out


def _fill(dtype: np.dtype) -> Any:
    if np.issubdtype(dtype, np.floating) or np.issubdtype(dtype, np.complexfloating):
        return np.nan
    if np.issubdtype(dtype, np.bool_):
        return False
    return -1


def _stack(frames: list[np.ndarray | None]) -> tuple[np.ndarray, np.ndarray]:
    """Frames of one field as (frames, N, ...), padded; and each frame's count."""
    present = [f for f in frames if f is not None]
    dtype = np.result_type(*present)
    if np.issubdtype(dtype, np.bool_):
        dtype = np.dtype(np.uint8)
    counts = np.array([0 if f is None else f.shape[0] for f in frames], dtype=np.int64)
    trailing = present[0].shape[1:]
    out = np.full((len(frames), int(counts.max()), *trailing), _fill(dtype), dtype=dtype)
    for k, f in enumerate(frames):
        if f is not None:
            out[k, : f.shape[0]] = f
    return out, counts


def _element(
    parent: h5py.Group,
    name: str,
    value: np.ndarray,
    step: h5py.Dataset,
    time: h5py.Dataset,
) -> h5py.Group:
    """A time-dependent H5MD element: group with step, time (hard links) and value."""
    g = parent.create_group(name)
    g["step"] = step
    g["time"] = time
    big = value.size >= 4096
    g.create_dataset(
        "value",
        data=value,
        compression="gzip" if big else None,
        compression_opts=4 if big else None,
        shuffle=big,
    )
    return g


def _json(v: Any) -> str:
    return json.dumps(v, sort_keys=True, default=str)


def _attrs(g: h5py.Group, mapping: Mapping[str, Any]) -> None:
    for k, v in mapping.items():
        if isinstance(v, bool | int | float | str) and v is not None:
            g.attrs[k] = v
        else:
            g.attrs[k] = _json(v)


def write_h5md(result: Any, path: Path, *, author: str = "wenosph") -> None:
    """Write one run's snapshots, observables, spec and versions to ``path`` (H5MD 1.1).

    ``result`` is an :class:`engine.Result` of one run (not a study). The file is written at
    ``path`` directly; callers wanting atomicity write to a temporary name and rename.
    """
    from engine import __version__

    snaps = list(result.snapshots)
    spec = result.case.model_dump(mode="json")
    steps = np.array([s.step for s in snaps], dtype=np.int64)
    times = np.array([s.time for s in snaps], dtype=np.float64)
    with h5py.File(path, "w", track_order=True) as f:
        h5 = f.create_group("h5md")
        h5.attrs["version"] = np.array(H5MD_VERSION, dtype=np.int32)
        h5.create_group("author").attrs["name"] = author
        cr = h5.create_group("creator")
        cr.attrs["name"] = "wenosph"
        cr.attrs["version"] = __version__

        particles = f.create_group("particles", track_order=True)
        per_snap = [_groups(s.fields) for s in snaps]
        names = list(dict.fromkeys(g for gs in per_snap for g in gs))
        boundary, edges, extent = _box(result.case)
        field_docs = registry.get(result.case.problem).describe(result.case).fields
        for gname in names:
            grp = particles.create_group(gname, track_order=True)
            box = grp.create_group("box")
            box.attrs["dimension"] = np.int32(2)
            box.attrs["boundary"] = np.array(boundary, dtype=h5py.string_dtype())
            if edges is not None:
                box.create_dataset("edges", data=edges)
            box.attrs["extent"] = extent
            # step and time of this group's frames, shared by its elements
            hidden = grp.create_group("_time")
            step_ds = hidden.create_dataset("step", data=steps)
            time_ds = hidden.create_dataset("time", data=times)
            fields = list(dict.fromkeys(k for gs in per_snap for k in gs.get(gname, {})))
            counts = None
            stacked: dict[str, np.ndarray] = {}
            for k in fields:
                stacked[k], c = _stack([gs.get(gname, {}).get(k) for gs in per_snap])
                counts = c if counts is None else np.maximum(counts, c)
            for k, v in stacked.items():
                el = _element(grp, k, v, step_ds, time_ds)
                if k in field_docs:
                    el.attrs["description"] = field_docs[k]
            for vec, (a, b) in VECTORS.items():
                if a in stacked and b in stacked and vec not in stacked:
                    _element(
                        grp, vec, np.stack([stacked[a], stacked[b]], axis=-1), step_ds, time_ds
                    )
            if counts is not None and len(set(counts.tolist())) > 1:
                _element(grp, "count", counts, step_ds, time_ds)
            # the shared datasets stay reachable through the elements' hard links
            del grp["_time"]

        obs = f.create_group("observables", track_order=True)
        ostep = obs.create_dataset("_step", data=steps)
        otime = obs.create_dataset("_time", data=times)
        _element(obs, "t_hat", np.array([s.t_hat for s in snaps], dtype=np.float64), ostep, otime)
        onames = list(dict.fromkeys(k for s in snaps for k in s.observables))
        obs_docs = registry.get(result.case.problem).describe(result.case).observables
        for k in onames:
            vals = np.array(
                [
                    np.nan if s.observables.get(k) is None else float(s.observables[k])
                    for s in snaps
                ],
                dtype=np.float64,
            )
            el = _element(obs, k, vals, ostep, otime)
            if k in obs_docs:
                el.attrs["description"] = obs_docs[k]
        del obs["_step"], obs["_time"]
        hist = getattr(result, "history", None) or {}
        if hist:
            # the probes' time series: an observable group of its own, with its own steps and
            # times (H5MD allows groups of observables)
            pr = obs.create_group("probes", track_order=True)
            pstep = pr.create_dataset("_step", data=np.asarray(hist["step"], dtype=np.int64))
            ptime = pr.create_dataset("_time", data=np.asarray(hist["time"], dtype=np.float64))
            probe_docs = getattr(registry.get(result.case.problem), "probes", {})
            for k, vals in hist.items():
                if k in ("step", "time"):
                    continue
                el = _element(pr, k, np.asarray(vals, dtype=np.float64), pstep, ptime)
                if k in probe_docs:
                    el.attrs["description"] = probe_docs[k]
            del pr["_step"], pr["_time"]

        _frame_views(f)

        par = f.create_group("parameters")
        par.attrs["problem"] = result.case.problem
        par.attrs["spec"] = _json(spec)
        par.attrs["versions"] = _json(result.versions)
        par.attrs["summary"] = _json(result.summary)
        par.attrs["timings"] = _json(result.timings)
        _attrs(par.create_group("case"), spec)
        _attrs(par.create_group("versions"), result.versions)


def _xdmf_fields(grp: h5py.Group, n: int) -> list[str]:
    """The elements of a particle group that the XDMF view shows: position and every field of
    shape (frames, N)."""
    out = []
    for name, el in grp.items():
        if name == "box" or not isinstance(el, h5py.Group) or "value" not in el:
            continue
        v = el["value"]
        if (name == "position" and v.ndim == 3) or (v.ndim == 2 and v.shape[1] == n):
            out.append(name)
    return out


def _frame_views(f: h5py.File) -> None:
    """``/xdmf``: per-frame virtual datasets of the particle fields and each group's index.

    The sources are named relative to this file ('.'), so the views survive a rename."""
    root = f.create_group("xdmf")
    root.attrs["description"] = (
        "views for XDMF readers: index (polyvertex cells) and <field>/<frame> = "
        "particles/<group>/<field>/value[frame], virtual datasets (no copies)"
    )
    for gname, grp in f["particles"].items():
        if "position" not in grp:
            continue
        n = grp["position"]["value"].shape[1]
        g = root.create_group(gname)
        g.create_dataset("index", data=np.arange(n, dtype=np.int32))
        for name in _xdmf_fields(grp, n):
            v = grp[name]["value"]
            fg = g.create_group(name)
            for k in range(v.shape[0]):
                layout = h5py.VirtualLayout(shape=v.shape[1:], dtype=v.dtype)
                layout[...] = h5py.VirtualSource(".", v.name, shape=v.shape, dtype=v.dtype)[k]
                fg.create_virtual_dataset(str(k), layout)
        if "velocity" in grp and grp["velocity"]["value"].ndim == 3:
            # ParaView's vectors have three components: (vx, vz, 0), the zeros stored once
            v = grp["velocity"]["value"]
            zero = g.create_dataset("zero", data=np.zeros(n, dtype=v.dtype))
            fg = g.create_group("velocity3")
            for k in range(v.shape[0]):
                layout = h5py.VirtualLayout(shape=(n, 3), dtype=v.dtype)
                layout[:, 0:2] = h5py.VirtualSource(".", v.name, shape=v.shape, dtype=v.dtype)[k]
                layout[:, 2] = h5py.VirtualSource(".", zero.name, shape=(n,), dtype=v.dtype)
                fg.create_virtual_dataset(str(k), layout)


def read_h5md(path: Path) -> dict[str, Any]:
    """A plain-h5py reader for tests and users: {group: {field: (frames, N) array}}, ...

    Returns ``{"particles": {...}, "observables": {...}, "step": ..., "time": ..., "spec": ...,
    "versions": ...}``; shows that nothing beyond h5py is needed.
    """
    with h5py.File(path, "r") as f:
        particles = {
            g: {k: f["particles"][g][k]["value"][()] for k in f["particles"][g] if k != "box"}
            for g in f["particles"]
        }
        obs = f["observables"]
        observables = {k: obs[k]["value"][()] for k in obs if "value" in obs[k]}
        probes = {}
        if "probes" in obs:
            pr = obs["probes"]
            probes = {k: pr[k]["value"][()] for k in pr}
            if probes:
                first_probe = next(iter(pr.values()))
                probes["step"] = first_probe["step"][()]
                probes["time"] = first_probe["time"][()]
        first = obs["t_hat"]
        return {
            "particles": particles,
            "observables": observables,
            "probes": probes,
            "step": first["step"][()],
            "time": first["time"][()],
            "spec": json.loads(f["parameters"].attrs["spec"]),
            "versions": json.loads(f["parameters"].attrs["versions"]),
        }


def _number_type(dtype: np.dtype) -> tuple[str, int]:
    if np.issubdtype(dtype, np.floating):
        return "Float", dtype.itemsize
    if np.issubdtype(dtype, np.unsignedinteger):
        return ("UChar" if dtype.itemsize == 1 else "UInt"), dtype.itemsize
    return ("Char" if dtype.itemsize == 1 else "Int"), dtype.itemsize


def write_xdmf(h5_path: Path, xdmf_path: Path, *, h5_name: str | None = None) -> None:
    """An XDMF 3 view of an H5MD file written by :func:`write_h5md`, for ParaView or VisIt.

    A temporal collection with one spatial collection per output time, one polyvertex grid per
    particle group (one cell per particle: an explicit index data item, one node per element);
    geometry from ``position``, a scalar attribute per (frames, N) field and the velocity as a
    vector attribute, each frame read through the file's ``/xdmf`` views (nothing is copied).
    The collection's times are the problem's own (``/observables/t_hat``, the output times as
    the case gave them), and each frame's grids carry the physical time (seconds) as a grid
    attribute ``time``. The HDF5 file is referenced by its name (``h5_name``, default the
    file's own), so keep both files in one folder.
    """
    from xml.sax.saxutils import quoteattr

    h5_name = h5_name or Path(h5_path).name
    lines = [
        '<?xml version="1.0" ?>',
        '<Xdmf Version="3.0">',
        "<Domain>",
        '<Grid Name="particles" GridType="Collection" CollectionType="Temporal">',
    ]
    with h5py.File(h5_path, "r") as f:
        groups = {g: f["particles"][g] for g in f["particles"] if "position" in f["particles"][g]}
        views = f.get("xdmf")
        first = next(iter(groups.values()), None)
        seconds = first["position"]["time"][()] if first is not None else np.zeros(0)
        t_hat = f["observables/t_hat/value"][()] if "observables/t_hat" in f else seconds
        for k, t in enumerate(t_hat):
            lines.append(f'<Grid Name="frame{k}" GridType="Collection" CollectionType="Spatial">')
            lines.append(f'<Time Value="{float(t)!r}"/>')
            for gname, g in groups.items():
                _, n, _ = g["position"]["value"].shape
                view = views[gname] if views is not None and gname in views else None
                lines.append(f'<Grid Name="{gname}" GridType="Uniform">')
                if view is not None:
                    lines.append(
                        f'<Topology TopologyType="Polyvertex" NumberOfElements="{n}" '
                        f'NodesPerElement="1">'
                    )
                    lines.append(_item(h5_name, view["index"]))
                    lines.append("</Topology>")
                else:  # a file without views (older writers): legacy readers only
                    lines.append(f'<Topology TopologyType="Polyvertex" NumberOfElements="{n}"/>')
                lines.append('<Geometry GeometryType="XY">')
                lines.append(_frame(h5_name, g, view, "position", k))
                lines.append("</Geometry>")
                for name in _xdmf_fields(g, n):
                    if name == "position":
                        continue
                    lines.append(
                        f'<Attribute Name={quoteattr(name)} AttributeType="Scalar" Center="Node">'
                    )
                    lines.append(_frame(h5_name, g, view, name, k))
                    lines.append("</Attribute>")
                if view is not None and "velocity3" in view:
                    lines.append('<Attribute Name="velocity" AttributeType="Vector" Center="Node">')
                    lines.append(_item(h5_name, view["velocity3"][str(k)]))
                    lines.append("</Attribute>")
                lines.append('<Attribute Name="time" AttributeType="Scalar" Center="Grid">')
                lines.append(
                    f'<DataItem Dimensions="1" NumberType="Float" Precision="8" Format="XML">'
                    f"{float(seconds[k])!r}</DataItem>"
                )
                lines.append("</Attribute>")
                lines.append("</Grid>")
            lines.append("</Grid>")
    lines += ["</Grid>", "</Domain>", "</Xdmf>", ""]
    Path(xdmf_path).write_text("\n".join(lines))


def _dims(s: tuple[int, ...]) -> str:
    return " ".join(str(x) for x in s)


def _item(h5_name: str, ds: h5py.Dataset) -> str:
    """A DataItem reading a whole dataset."""
    kind, precision = _number_type(ds.dtype)
    return (
        f'<DataItem Dimensions="{_dims(ds.shape)}" NumberType="{kind}" Precision="{precision}" '
        f'Format="HDF">{h5_name}:{ds.name}</DataItem>'
    )


def _frame(h5_name: str, g: h5py.Group, view: h5py.Group | None, name: str, k: int) -> str:
    """Frame ``k`` of element ``name``: its view, else a hyperslab of its value."""
    if view is not None and name in view:
        return _item(h5_name, view[name][str(k)])
    return _slab(h5_name, g[name]["value"], k)


def _slab(h5_name: str, ds: h5py.Dataset, k: int) -> str:
    """A hyperslab DataItem selecting frame ``k`` of a (frames, N[, d]) dataset."""
    shape = ds.shape
    count = (1, *shape[1:])
    start = (k,) + (0,) * (len(shape) - 1)
    stride = (1,) * len(shape)
    kind, precision = _number_type(ds.dtype)
    return (
        f'<DataItem ItemType="HyperSlab" Dimensions="{_dims(count)}" Type="HyperSlab">'
        f'<DataItem Dimensions="3 {len(shape)}" Format="XML">'
        f"{_dims(start)} {_dims(stride)} {_dims(count)}</DataItem>"
        f'<DataItem Dimensions="{_dims(shape)}" NumberType="{kind}" Precision="{precision}" '
        f'Format="HDF">{h5_name}:{ds.name}</DataItem>'
        "</DataItem>"
    )
