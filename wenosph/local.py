"""``wenosph run``: one case or study in this process, with a progress bar, files to a folder."""

from __future__ import annotations

import sys
from pathlib import Path

from tqdm import tqdm

import engine


def run_case_file(
    path: Path, out: Path | None = None, quiet: bool = False, dask: str | None = None
) -> int:
    """Validate ``path``, run it, write table, plots and HDF5 into ``out`` (default out/<name>).

    With ``dask`` (a scheduler address) a study's runs go to that Dask cluster, one task each.
    """
    from .output.files import write_result

    try:
        case = engine.load_case(path)
    except FileNotFoundError:
        print(f"wenosph: no such case file: {path}", file=sys.stderr)
        return 2
    except engine.CaseError as e:
        print(f"wenosph: invalid case {path}:", file=sys.stderr)
        for key, msg in e.errors:
            print(f"  {key}: {msg}", file=sys.stderr)
        return 2
    # a validated name starts with a letter or a digit: out/<name> never climbs out of out/
    folder = out if out is not None else Path("out") / case.name
    if out is None and folder.resolve().parent != Path("out").resolve():
        print(f"wenosph: the case name {case.name!r} does not name a folder", file=sys.stderr)
        return 2
    executor = None
    if dask:
        if case.problem != "study":
            print("wenosph: --dask runs studies only; running this case here", file=sys.stderr)
        else:
            from distributed import Client

            executor = engine.DaskExecutor(Client(dask, timeout="30s"))
    folder.mkdir(parents=True, exist_ok=True)
    from .kernels import compile_notice

    with (
        compile_notice(lambda m: None if quiet else tqdm.write(m)) as notice,
        tqdm(
            total=1000,
            disable=quiet,
            desc=case.name,
            unit="‰",
            bar_format="{l_bar}{bar}| {elapsed}<{remaining} {postfix}",
        ) as bar,
    ):

        def progress(p: engine.Progress) -> None:
            # tqdm throttles the redraw (mininterval), so this is cheap at every step
            bar.set_postfix_str(p.message[-70:], refresh=False)
            bar.update(int(1000 * p.fraction) - bar.n)

        try:
            if executor is not None:
                result = engine.run_study(case, progress, executor)
            else:
                result = engine.run(case, progress)
        except engine.RunFailed as e:
            print(f"wenosph: run failed: {e}", file=sys.stderr)
            return 1
        finally:
            if executor is not None:
                executor.client.close()
        bar.update(1000 - bar.n)
        notice.report()
    files = write_result(result, folder)
    if not quiet:
        print(format_table(result))
        print(
            f"wrote {len(files)} files to {folder}/ (table.csv, table.json, result.json, "
            f"plots, HDF5)"
        )
    return 0


def format_table(result: engine.Result) -> str:
    """The error table as aligned text (what a person reads in the terminal)."""
    rows = result.table
    if not rows:
        return ""
    keys = [k for k in rows[0] if not isinstance(rows[0][k], dict | list)]
    prefer = [
        "series",
        "n",
        "resolution",
        "t_hat",
        "dx",
        "l2",
        "linf",
        "p_l2_rms",
        "p_l2_integral",
        "p_linf",
        "order",
        "seconds",
    ]
    keys = [k for k in prefer if k in keys] or keys

    def cell(v):
        if isinstance(v, float):
            return f"{v:.4g}"
        return "" if v is None else str(v)

    table = [keys] + [[cell(r.get(k)) for k in keys] for r in rows]
    widths = [max(len(row[c]) for row in table) for c in range(len(keys))]
    return "\n".join(
        "  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True)) for row in table
    )
