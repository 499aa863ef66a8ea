"""Memory and time until fjrobots refuses a hostile input (results/hostile_inputs.md).

Each case is built in a temporary folder from a short paper run, then its command runs in a
fresh process under ``/usr/bin/time -v`` (Linux): the table gives the exit status, the peak
resident memory, the wall time and the one line printed. Run: ``python
benchmarks/hostile_inputs.py`` (about a minute, most of it writing the 3 GB zip member).
"""

from __future__ import annotations

import io
import json
import os
import re
import struct
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
HEADER = ("# Hostile inputs: memory and time until the refusal\n\n"
          "`python benchmarks/hostile_inputs.py` (each command a fresh process under "
          "`/usr/bin/time -v`; the machine of benchmarks/README.md). Exit 2 is the refusal; "
          "the two exit-0 rows run correctly (a zero-length run; the page drawn without the "
          "mesh, with a warning).\n")


def _npy(a) -> bytes:
    b = io.BytesIO()
    np.save(b, a)
    return b.getvalue()


def _zip(path: Path, members: dict, big: tuple[str, int] | None = None) -> str:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for k, v in members.items():
            z.writestr(k, v)
        if big:  # a member of `rows` x 3 zeros, streamed (never held in memory)
            name, rows = big
            with z.open(name, "w", force_zip64=True) as f:
                np.lib.format.write_array_header_1_0(
                    f, {"descr": "<f8", "fortran_order": False, "shape": (rows, 3)})
                chunk, left = bytes(2**24), rows * 24
                while left > 0:
                    f.write(chunk[: min(left, len(chunk))])
                    left -= len(chunk)
    return str(path)


def _record(n_joints: int, n_visuals: int, axis=(0.0, 0.0, 1.0)) -> dict:
    j = {"name": "", "parent": 0, "type": "JointModelRevoluteUnaligned", "axis": list(axis),
         "placement": np.eye(4).tolist(), "inertia": [1.0, [0, 0, 0], np.eye(3).tolist()]}
    joints = [{**j, "name": f"joint{k + 1}", "parent": k} for k in range(n_joints)]
    v = {"name": "v", "joint": 1, "frame": 0, "placement": np.eye(4).tolist(),
         "shape": {"type": "sphere", "radius": 0.1}, "mesh": "", "scale": [1, 1, 1],
         "color": [1, 1, 1, 1], "override_material": False}
    return {"kinematics": {"name": "x", "joints": joints, "frames": []},
            "visuals": [v] * n_visuals}


def cases(d: Path) -> dict[str, list[str]]:
    py = [sys.executable, "-m", "fjrobots"]
    subprocess.run([*py, "simulate", "paper", "--t-final", "0.2", "--no-figures", "--no-html",
                    "--quiet", "--out", str(d / "good")], check=True, capture_output=True)
    good = d / "good" / "result.npz"
    with zipfile.ZipFile(good) as z:
        m = {i.filename: z.read(i) for i in z.infolist()}
    meta = json.loads(str(np.load(io.BytesIO(m["metadata.npy"]))))
    t = np.load(io.BytesIO(m["t.npy"]))
    head = io.BytesIO()
    np.lib.format.write_array_header_1_0(head, {"descr": "<f8", "fortran_order": False,
                                                "shape": (2**38,)})

    def with_meta(**md) -> dict:
        return {**m, "metadata.npy": _npy(np.array(json.dumps(
            {**meta, "metadata": {**meta["metadata"], **md}})))}

    files = {
        "header claims 2 TiB": _zip(d / "a.npz", {**m, "t.npy": head.getvalue() + bytes(64)}),
        "3 GB zip member": _zip(d / "b.npz", {k: v for k, v in m.items() if k != "q.npy"},
                                big=("q.npy", 2**27)),
        "10 000 joints": _zip(d / "c.npz", {**m, "t.npy": _npy(np.zeros(1)), **{
            f"{k}.npy": _npy(np.zeros((1, w * 10_000))) for k, w in
            dict(q=1, v=1, qm=1, vm=1, v_hat=1, vm_hat=1, q_d=1, v_d=1, u=1, z=4, xf=3).items()}}),
        "record of 10 000 joints": _zip(d / "d.npz", with_meta(
            pinocchio_robot=_record(10_000, 1), robot_spec=None, source=None)),
        "record of 100 000 visuals": _zip(d / "e.npz", with_meta(
            pinocchio_robot=_record(3, 100_000), robot_spec=None, source=None)),
        "record with a zero axis": _zip(d / "f.npz", with_meta(
            pinocchio_robot=_record(3, 1, (0, 0, 0)), robot_spec=None, source=None)),
        "NaN in a series": _zip(d / "g.npz", {**m, "q.npy": _npy(np.full((t.size, 3), np.nan))}),
        "metadata 200 000 deep": _zip(d / "h.npz", {**m, "metadata.npy": _npy(np.array(
            "[" * 200_000 + "]" * 200_000))}),
        "span of 1e9 s": _zip(d / "i.npz", {**m, "t.npy": _npy(np.r_[t[:-1], 1e9])}),
    }
    out = {f"result: {k}": [*py, "play", f, "--html", str(d / "p.html")]
           for k, f in files.items()}
    toml = {"TOML 5000 deep": "x = " + "[" * 5000 + "]" * 5000,
            "TOML 5000-digit integer": "t_final = " + "9" * 5000,
            "TOML gain 1e308": "[gains]\nk1 = 1e308", "TOML t_final = 1e-300": "t_final = 1e-300"}
    for k, text in toml.items():
        p = d / f"{len(out)}.toml"
        top, _, rest = text.partition("[")
        body = text if text.startswith("[") else text + "\n"
        p.write_text(('[robot]\nsource = "ur5"\n' + body) if text.startswith("[") else
                     (body + '[robot]\nsource = "ur5"\n'))
        out[k] = [*py, "simulate", str(p), "--no-figures", "--no-html", "--out", str(d / "o")]
    (d / "deep.urdf").write_text('<robot name="x">' + "<a>" * 200_000 + "</a>" * 200_000
                                 + "</robot>")
    out["URDF 200 000 deep"] = [*py, "inspect", str(d / "deep.urdf")]
    stl = d / "big.stl"
    with open(stl, "wb") as f:  # 2 million triangles, 100 MB
        f.write(b"\0" * 80 + struct.pack("<I", 2_000_000))
        f.write(struct.pack("<12fH", *[0.0] * 12, 0) * 2_000_000)
    urdf = (HERE.parent / "fjrobots" / "data" / "three_link_arm.urdf").read_text()
    (d / "big.urdf").write_text(urdf.replace("<cylinder", '<mesh filename="big.stl"/><!--', 1)
                                .replace("/></geometry>", "--></geometry>", 1))
    out["mesh of 2 million triangles"] = [*py, "play", str(good), "--urdf",
                                          str(d / "big.urdf"), "--html", str(d / "p.html")]
    out["sweep of 10^8 grid points"] = [*py, "sweep", "-p", "gains.k1=100:200:100000000",
                                        "--out", str(d / "s.csv")]
    out["sweep --workers 12"] = [*py, "sweep", "-p", "gains.k1=100,200", "--workers", "12",
                                 "--out", str(d / "s.csv")]
    out["tune --workers 12"] = [*py, "tune", "paper", "--workers", "12", "--out",
                                str(d / "t.toml")]
    out["play --fps 1e7"] = [*py, "play", str(good), "--fps", "1e7"]
    out["play --host unresolvable"] = [*py, "play", str(good), "--host", "no-such-host.invalid"]
    (d / "fold" / "playback.html").mkdir(parents=True)
    out["--out holding a folder playback.html"] = [*py, "paper", "--t-final", "0.2", "--out",
                                                   str(d / "fold")]
    return out


def measure(argv: list[str]) -> tuple[int, float, float, str]:
    """(exit status, peak RSS [MB], wall time [s], last stderr line) of ``argv``."""
    with tempfile.NamedTemporaryFile("r", suffix=".time") as tf:
        p = subprocess.run(["/usr/bin/time", "-v", "-o", tf.name, "timeout", "120", *argv],
                           capture_output=True, text=True, stdin=subprocess.DEVNULL)
        report = Path(tf.name).read_text()
    rss = float(re.search(r"Maximum resident set size \(kbytes\): (\d+)", report)[1]) / 1024
    h, m, s = ([0.0] + [float(x) for x in re.search(
        r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): ([\d:.]+)", report)[1].split(":")])[-3:]
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    return p.returncode, rss, 3600 * h + 60 * m + s, (lines[-1] if lines else "")


def main() -> None:
    env_dir = tempfile.mkdtemp(prefix="fjrobots-hostile-")
    d = Path(env_dir)
    rows = [HEADER, "| input | command | exit | peak memory | time | the last stderr line |",
            "|---|---|---|---|---|---|"]
    for name, argv in cases(d).items():
        rc, rss, wall, last = measure(argv)
        last = last.replace(str(d), "DIR").replace("|", "\\|")
        last = last if len(last) <= 150 else last[:147] + "..."
        rows.append(f"| {name} | `{argv[3]}` | {rc} | {rss:.0f} MB | {wall:.2f} s | {last} |")
        print(rows[-1], flush=True)
    (HERE / "results" / "hostile_inputs.md").write_text("\n".join(rows) + "\n")
    subprocess.run(["rm", "-rf", env_dir], check=False)


if __name__ == "__main__":
    sys.exit(main())
