"""Parameter sweeps of the sampled loop: a grid or a random sample, in worker processes, one CSV
row per run written as results arrive, resumable.

A parameter is named ``namespace.field``:

``gains.<field>``
    a :class:`~fjrobots.control.gains.Gains` field (``gains.k1``...); ``gains.tau`` sets tau2 =
    tau3 = tau4.
``loop.<option>``
    an option of :class:`~fjrobots.simulation.loop.RealisticLoop`, by its declared name
    (``loop.rate``, ``loop.controller``, ``loop.noise_q``, ``loop.torque_limit``,
    ``loop.payload``, ``loop.Km_scale``...; ``loop.noise`` sets noise_q and noise_qm).
``loop``
    ``sampled`` (default) or ``ideal``: the paper's continuous-time loop, which takes no
    ``loop.*`` parameter.
``robot.<J|B|Km|F>``
    the plant's and the nominal model's flexible-joint parameter (both: no mismatch).
``scenario.t_final``, ``scenario.observer``, ``scenario.soft_start``
    the horizon [s], the observer start and the soft start [s] (either loop).

Each run goes through :func:`fjrobots.run`: the design for its loop, the pre-run check, the
warnings (in the row's message) and the verdict (its ``status``) are those of a single run.

Values (text, as on the command line): a comma list ``100,130,160``; ``lo:hi:N`` for N values
evenly spaced; ``lo:hi:Nlog`` for N values evenly spaced in log. For a random sample,
``lo:hi`` (uniform), ``lo:hi:log`` (log-uniform) or a comma list (uniform choice).

Every row is keyed by its parameters (canonical JSON, column ``key``). A sweep that finds its
CSV already there skips the keys it holds and appends the rest: an interrupted sweep resumes
without redoing finished runs, and loses none (each row is flushed and fsynced when its run
ends; a row cut short by a kill is dropped when the sweep resumes).

One sweep at a time writes a table: the CSV itself is locked (``fcntl.flock``, which belongs
to the file, not to its name: a hard link or another path to it is the same table) for the
whole sweep, and a second sweep on the same CSV is refused with one line,
so no key is run twice and no header or row is torn. Worker processes exit with their sweep:
on Ctrl-C or SIGTERM the pool is shut down and its workers terminated, and each worker asks
the kernel to kill it when its parent dies (Linux ``PR_SET_PDEATHSIG``) and also watches its
parent, so a SIGKILLed sweep leaves no worker computing for nobody.

Runs go to local worker processes (``workers``), or to a Dask distributed cluster
(``dask=``: a scheduler address such as ``tcp://10.0.0.5:8786``, or a ready
``distributed.Client``/``LocalCluster``; needs the optional extra ``fjrobots[cluster]``). The
CSV is written here, by the submitting process, as results arrive: the same table, the same
resume, wherever the runs go.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import functools
import io
import itertools
import json
import math
import os
import warnings
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import FIRST_COMPLETED, wait
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fjrobots.exceptions import CheckFailedError, FJRobotsError, InvalidParameterError
from fjrobots.options import MAX_RUNS

__all__ = [
    "METRIC_COLUMNS",
    "SweepSpec",
    "apply_parameters",
    "parse_parameter",
    "run_one",
    "run_sweep",
]

#: Metric columns of the CSV, after ``key`` and the parameters.
METRIC_COLUMNS = (
    "success", "status", "rms_tracking_error", "max_abs_tracking_error",
    "max_abs_tracking_error_all", "peak_abs_torque", "rms_torque",
    "time_saturated_max", "rms_tracking_error_joint", "wall_time", "message", "warnings",
)  # fmt: skip

#: The parameter ``loop``: which loop a run is in.
LOOP_KINDS = ("sampled", "ideal")


def _loop_option(name: str):
    """The declared :class:`~fjrobots.simulation.loop.RealisticLoop` option of ``loop.NAME``."""
    from fjrobots.options import declared
    from fjrobots.simulation.loop import RealisticLoop

    options = {n: o for n, o, _ in declared(RealisticLoop)}
    field_name = name.partition(".")[2]
    return options.get("noise_q" if field_name == "noise" else field_name), sorted(options)


def _kind(name: str) -> type:
    if name == "loop" or name == "scenario.observer":
        return str
    if name.startswith("loop."):
        opt = _loop_option(name)[0]
        return {"int": int, "bool": bool, "str": str}.get(opt.kind, float)
    return float


def _check_name(name: str) -> None:
    from fjrobots.control.gains import Gains

    if name == "loop":
        return
    ns, _, f = name.partition(".")
    allowed = {
        "gains": [x.name for x in dataclasses.fields(Gains)] + ["tau"],
        "loop": _loop_option(name)[1] + ["noise"],
        "robot": ["J", "B", "Km", "F"],
        "scenario": ["t_final", "observer", "soft_start"],
    }
    if ns not in allowed:
        raise InvalidParameterError(
            f"parameter {name!r}: unknown namespace {ns!r}; use gains., loop., robot., "
            "scenario. or loop (ideal or sampled), e.g. gains.k1=100,130."
        )
    if f not in allowed[ns]:
        raise InvalidParameterError(
            f"parameter {name!r}: {ns} has no field {f!r}; choose one of {', '.join(allowed[ns])}."
        )


def _convert(name: str, text: str):
    if name == "loop":
        if text not in LOOP_KINDS:
            raise InvalidParameterError(
                f"parameter loop: {text!r} is not one of {', '.join(LOOP_KINDS)}."
            )
        return text
    if name.startswith("loop."):
        from fjrobots.options import parse_text

        return parse_text(name, _loop_option(name)[0], text)
    if _kind(name) is str:
        return text
    try:
        return float(text)
    except ValueError:
        raise InvalidParameterError(f"parameter {name!r}: {text!r} is not a number.") from None


@dataclass(frozen=True)
class Axis:
    """One swept parameter: its name and either grid ``values`` or a random ``sampler``."""

    name: str
    values: tuple | None = None
    low: float | None = None
    high: float | None = None
    log: bool = False

    def sample(self, rng: np.random.Generator):
        if self.values is not None:
            return self.values[int(rng.integers(len(self.values)))]
        if self.log:
            x = math.exp(rng.uniform(math.log(self.low), math.log(self.high)))
        else:
            x = rng.uniform(self.low, self.high)
        return round(x) if _kind(self.name) is int else float(x)


def _check_run_count(count: int, what: str, max_runs: int) -> None:
    if count > max_runs:
        raise InvalidParameterError(f"{what} gives {count:,} runs, more than {max_runs:,}; "
                                    "give fewer points, or raise --max-runs.")  # fmt: skip


def parse_parameter(text: str, max_runs: int = MAX_RUNS) -> Axis:
    """``name=values`` (module docstring) -> :class:`Axis` of at most ``max_runs`` values."""
    name, eq, spec = text.partition("=")
    name, spec = name.strip(), spec.strip()
    if not eq or not name or not spec:
        raise InvalidParameterError(
            f"parameter {text!r} is not NAME=VALUES (e.g. gains.k1=100,130,160 or "
            "loop.rate=500:2000:4log)."
        )
    _check_name(name)
    if ":" in spec and _kind(name) in (int, float):
        parts = spec.split(":")
        try:
            lo, hi = float(parts[0]), float(parts[1])
        except (ValueError, IndexError):
            raise InvalidParameterError(
                f"parameter {name!r}: range {spec!r} is not LO:HI[:N]."
            ) from None
        for end in (parts[0], parts[1]):  # the option's own bounds, before any run
            _convert(name, end.strip())
        if len(parts) == 2:
            return Axis(name, low=lo, high=hi)
        tail = parts[2]
        if tail == "log":
            if lo <= 0 or hi <= 0:
                raise InvalidParameterError(f"parameter {name!r}: a log range needs LO, HI > 0.")
            return Axis(name, low=lo, high=hi, log=True)
        log = tail.endswith("log")
        try:
            num = int(tail[:-3] if log else tail)
        except ValueError:
            raise InvalidParameterError(
                f"parameter {name!r}: {spec!r}: the third part must be N or Nlog."
            ) from None
        if num < 1 or (log and (lo <= 0 or hi <= 0)):
            raise InvalidParameterError(f"parameter {name!r}: bad range {spec!r}.")
        _check_run_count(num, f"parameter {name!r}: {spec!r}", max_runs)
        vals = np.geomspace(lo, hi, num) if log else np.linspace(lo, hi, num)
        vals = [round(float(v)) if _kind(name) is int else float(v) for v in vals]
        return Axis(name, values=tuple(vals))
    _check_run_count(spec.count(",") + 1, f"parameter {name!r}", max_runs)
    vals = tuple(_convert(name, v.strip()) for v in spec.split(",") if v.strip())
    if not vals:
        raise InvalidParameterError(f"parameter {name!r} has no values.")
    return Axis(name, values=vals)


@dataclass(frozen=True, kw_only=True)
class SweepSpec:
    """What a sweep runs.

    Attributes:
        scenario: Scenario name (``fjrobots.cli.compare.SCENARIOS``) or a
            :class:`~fjrobots.simulation.scenario.Scenario` (sent to the workers by pickle).
        t_final: Default horizon [s] (``scenario.t_final`` overrides); replaces the
            scenario's own.
        settle: Errors are measured after this time [s].
        axes: The swept parameters.
        fixed: Parameters held at one value for every run, ``{name: value}``.
        random: Number of random runs (0: the full grid).
        seed: Seed of the random sample.
        options: Keyword arguments of :func:`fjrobots.run` for every run (``force``,
            ``max_error``).
        max_runs: Most runs the grid or the sample may have (checked before they are made).
    """

    scenario: object = "paper"
    t_final: float = 4.0
    settle: float = 2.0
    axes: tuple[Axis, ...] = ()
    fixed: Mapping[str, object] = field(default_factory=dict)
    random: int = 0
    seed: int = 0
    options: Mapping[str, object] = field(default_factory=dict)
    max_runs: int = MAX_RUNS

    def runs(self) -> list[dict]:
        """The parameter sets, in order (grid: last axis fastest)."""
        names = [a.name for a in self.axes]
        if len(set(names)) != len(names):
            raise InvalidParameterError(f"a parameter is given twice: {names}.")
        count = self.random or math.prod(len(a.values or ()) for a in self.axes)
        _check_run_count(count, "--random" if self.random else "the grid", self.max_runs)
        if self.random:
            rng = np.random.default_rng(self.seed)
            sets = [{a.name: a.sample(rng) for a in self.axes} for _ in range(self.random)]
        else:
            for a in self.axes:
                if a.values is None:
                    raise InvalidParameterError(
                        f"parameter {a.name!r} is a range LO:HI, which needs --random N; "
                        "for a grid give LO:HI:N or a comma list."
                    )
            sets = [dict(zip(names, combo)) for combo in
                    itertools.product(*(a.values for a in self.axes))]  # fmt: skip
        return [{**self.fixed, **s} for s in sets]

    @property
    def columns(self) -> list[str]:
        return ["key", *sorted({*self.fixed, *(a.name for a in self.axes)}), *METRIC_COLUMNS]


def run_key(params: Mapping[str, object]) -> str:
    """Canonical key of a run: sorted JSON of its parameters (floats by repr)."""
    return json.dumps({k: params[k] for k in sorted(params)}, sort_keys=True)


def apply_parameters(scenario, params: Mapping[str, object]):
    """``scenario`` with ``params`` applied: its gains, robot, horizon, observer start and
    loop (``loop`` = ``ideal`` runs the continuous loop, which takes no ``loop.*``)."""
    from fjrobots.options import replace_flat
    from fjrobots.simulation.loop import RealisticLoop

    g, lp, rb, sc = {}, {}, {}, {}
    kind = str(params.get("loop", "sampled"))
    for name, value in params.items():
        ns, _, f = name.partition(".")
        if name == "loop":
            continue
        if ns == "gains":
            g.update(dict.fromkeys(("tau2", "tau3", "tau4"), value) if f == "tau" else {f: value})
        elif ns == "loop":
            lp.update({"noise_q": value, "noise_qm": value} if f == "noise" else {f: value})
        elif ns == "robot":
            rb[f] = value
        elif ns == "scenario":
            sc[f] = value
        else:
            raise InvalidParameterError(f"parameter {name!r} is unknown.")
    if kind == "ideal" and lp:
        raise InvalidParameterError(
            "loop = ideal is the continuous-time loop: it takes no loop.* parameter "
            f"(given: {', '.join(sorted(lp))})."
        )
    if g:  # over the rule (designed for the run's loop), or over fixed gains
        rule = scenario.rule
        scenario = scenario.replace(gains=scenario.gains.replace(**g) if rule is None else
                                    dataclasses.replace(rule, overrides={**dict(rule.overrides),
                                                                         **g}))  # fmt: skip
    if rb:
        scenario = scenario.replace(robot=scenario.robot.replace(**rb))
    if "observer" in sc:
        scenario = scenario.replace(
            initial=dataclasses.replace(scenario.initial, observer=sc["observer"])
        )
    if "soft_start" in sc:
        scenario = scenario.replace(start=scenario.start.replace(soft_start=sc["soft_start"]))
    loop = None if kind == "ideal" else replace_flat(scenario.loop or RealisticLoop(), lp)
    t_final = float(sc.get("t_final", scenario.t_final))
    return dataclasses.replace(scenario, t_final=t_final, loop=loop)


def run_one(spec_scenario, t_final: float, settle: float, params: dict,
            options: Mapping[str, object] | None = None) -> dict:  # fmt: skip
    """Run one parameter set on a scenario name or object through :func:`fjrobots.run`;
    returns its CSV row (never raises for a user-level failure: a refused or failed run is a
    row with that status)."""
    import time

    from fjrobots.simulation.metrics import summary_metrics
    from fjrobots.simulation.presets import scenario_by_name
    from fjrobots.simulation.runner import run

    t0 = time.perf_counter()
    row: dict[str, object] = {"key": run_key(params), **params}
    try:
        if isinstance(spec_scenario, str):
            sc = scenario_by_name(spec_scenario, t_final=t_final)
        else:
            sc = spec_scenario.replace(t_final=t_final)
        with warnings.catch_warnings():  # kept in the result; a row has no room for them
            warnings.simplefilter("ignore")
            res = run(apply_parameters(sc, params), throw=False, settle=settle,
                      **dict(options or {}))  # fmt: skip
        m = summary_metrics(res, settle=settle)
        row.update({k: m[k] for k in METRIC_COLUMNS if k in m})
        row["rms_tracking_error_joint"] = ";".join(
            f"{x:.6g}" for x in (m["rms_tracking_error_joint"] or []))
        row["message"] = res.message
        row["warnings"] = " | ".join(res.warnings)  # the run's one-line warnings, all of them
    except CheckFailedError as e:
        row.update(success=False, status="refused", message=str(e))
    except FJRobotsError as e:
        row.update(success=False, status="error", message=f"error: {e}")
    row["wall_time"] = time.perf_counter() - t0
    row["message"] = " ".join(str(row.get("message", "")).split())[:300]
    return row


def _read_done(path: Path, columns: list[str]) -> set[str]:
    """Keys already in ``path``; drops a last row cut short by a kill; checks the header."""
    if not path.exists() or path.stat().st_size == 0:
        return set()
    data = path.read_bytes()
    if not data.endswith(b"\n"):  # a row cut short: keep everything up to the last newline
        cut = data.rfind(b"\n") + 1
        with open(path, "r+b") as f:
            f.truncate(cut)
        data = data[:cut]
    reader = csv.reader(io.StringIO(data.decode()))
    header = next(reader, None)
    if header is None:
        return set()
    if header != columns:
        raise InvalidParameterError(
            f"{path} holds a sweep with other columns "
            f"({', '.join(header[1 : -len(METRIC_COLUMNS)])}"
            f"); this one has {', '.join(columns[1 : -len(METRIC_COLUMNS)])}. Use another --out, "
            "or delete the file to start again."
        )
    return {r[0] for r in reader if r and len(r) == len(columns)}


def run_sweep(
    spec: SweepSpec,
    out: str | os.PathLike,
    *,
    workers: int = 2,
    progress: bool = True,
    on_row: Callable[[dict], None] | None = None,
    dask: object | None = None,
) -> dict[str, int]:
    """Run ``spec``, appending rows to the CSV ``out``; return counts (total, skipped, ran,
    diverged: rows of this spec, old or new, whose ``status`` is "diverged").

    Args:
        workers: Worker processes (``ProcessPoolExecutor``); 0 runs in this process. Ignored
            with ``dask``.
        dask: Run on a Dask distributed cluster instead: its scheduler address (str), or a
            ``distributed.Client`` or cluster object. Needs ``pip install 'fjrobots[cluster]'``.
        progress: Show a tqdm bar on stderr (only when it is a terminal).
        on_row: Called with each row after it is written (for tests and front ends).
    """
    from fjrobots._io import check_output_file
    from fjrobots._process import check_workers

    if dask is None:
        check_workers(workers, 0)

    out = check_output_file(out, "--out")  # a folder, a read-only place: before any run
    runs = spec.runs()
    out.parent.mkdir(parents=True, exist_ok=True)
    with _table_lock(out):  # one writer per table, however named or linked
        client = None if dask is None else _dask_client(dask)
        return _sweep_locked(spec, out, runs, workers, progress, on_row, client, dask)


def _sweep_locked(spec, out: Path, runs, workers, progress, on_row, client, dask) -> dict:
    columns = spec.columns
    done = _read_done(out, columns)
    todo, seen = [], set(done)
    for p in runs:
        k = run_key(p)
        if k not in seen:
            todo.append(p)
            seen.add(k)
    new_file = not out.exists() or out.stat().st_size == 0
    from tqdm import tqdm

    bar = tqdm(total=len(seen), initial=len(done), unit="run", leave=False,
               disable=None if progress else True)  # fmt: skip
    with open(out, "a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        if new_file:
            writer.writeheader()
            _sync(f)

        def write(row: dict) -> None:
            writer.writerow({k: _cell(row.get(k, "")) for k in columns})
            _sync(f)
            bar.update(1)
            if on_row is not None:
                on_row(row)

        job = functools.partial(run_one, spec.scenario, spec.t_final, spec.settle,
                                options=dict(spec.options))  # fmt: skip
        try:
            if client is not None:
                _run_dask(client, job, todo, write)
            elif workers == 0:
                for p in todo:
                    write(job(p))
            else:
                _run_pool(job, todo, workers, write)
        finally:
            bar.close()
            if client is not None and client is not dask:
                client.close()
    diverged = _count_status(out, "diverged", seen)
    return {"total": len(seen), "skipped": len(done), "ran": len(todo), "diverged": diverged}


def _count_status(path: Path, status: str, keys: set[str]) -> int:
    """Rows of ``path`` among ``keys`` whose ``status`` column is ``status``."""
    with open(path, newline="") as f:
        return sum(1 for r in csv.DictReader(f)
                   if r.get("key") in keys and r.get("status") == status)


@contextlib.contextmanager
def _table_lock(out: Path):
    """Hold an exclusive ``flock`` on the CSV ``out`` itself (created if need be), so that the
    lock belongs to the file (its device and inode), whatever name or hard link a sweep is
    given; refuse with one line if another sweep holds it. A CSV created here and left empty
    is removed at the end."""
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock (documented)
        yield
        return
    created = not os.path.lexists(out)
    fd = os.open(out, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        raise InvalidParameterError(
            f"{out} is being written by another sweep (it holds the file's lock); wait for it "
            "to finish (then run again to resume), or use another --out.") from None  # fmt: skip
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            if created and os.fstat(fd).st_size == 0:
                os.unlink(out)
        os.close(fd)


def _run_pool(job, todo: Iterable[dict], workers: int, write) -> None:
    from fjrobots._process import process_pool, stop_pool

    pool = process_pool(workers)
    try:
        pending = {pool.submit(job, p) for p in todo}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                write(fut.result())
    except BaseException:
        stop_pool(pool)
        raise
    pool.shutdown(wait=True)


#: What to install for ``dask=`` / ``--dask``.
DASK_HINT = "pip install 'fjrobots[cluster]' (or: pip install 'dask[distributed]')"


def _dask_client(dask):
    """A ``distributed.Client`` for an address, a cluster or a client (returned as is)."""
    try:
        import distributed
    except ImportError:
        raise InvalidParameterError(
            f"running a sweep on a Dask cluster needs Dask's distributed scheduler, which is "
            f"not installed; install it with {DASK_HINT}."
        ) from None
    if isinstance(dask, distributed.Client):
        return dask
    if isinstance(dask, str) and not dask.strip():
        raise InvalidParameterError("the Dask scheduler address is empty; give e.g. "
                                    "tcp://HOST:8786.")  # fmt: skip
    try:
        return distributed.Client(dask, timeout=10)
    except (OSError, TimeoutError, ValueError) as e:
        raise InvalidParameterError(
            f"cannot reach the Dask scheduler at {dask!r}: {e}. Start one (dask scheduler; "
            "dask worker ADDRESS) or check the address."
        ) from None


def _run_dask(client, job, todo: list[dict], write) -> None:
    """Submit every run to the cluster; write each row as its run finishes."""
    from distributed import as_completed

    futures = [client.submit(job, p, pure=False) for p in todo]
    try:
        for fut in as_completed(futures):
            write(fut.result())
    except BaseException:
        client.cancel(futures)
        raise


def _sync(f) -> None:
    f.flush()
    os.fsync(f.fileno())


def _cell(v):
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, bool | np.bool_):
        return str(bool(v))
    return v
