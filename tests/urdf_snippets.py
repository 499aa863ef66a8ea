"""Small URDFs written by the tests (bad inputs, branches, floating bases)."""

from __future__ import annotations

from pathlib import Path


def inertial(mass: float = 1.0, z: float = 0.1, i: float = 0.01) -> str:
    return (
        f'<inertial><origin xyz="0 0 {z}"/><mass value="{mass}"/>'
        f'<inertia ixx="{i}" iyy="{i}" izz="{i}" ixy="0" ixz="0" iyz="0"/></inertial>'
    )


def link(name: str, body: str | None = None) -> str:
    return f'<link name="{name}">{inertial() if body is None else body}</link>'


def joint(name, parent, child, jtype="revolute", axis="0 1 0", z=0.2, extra="") -> str:
    lim = '<limit lower="-2" upper="2" effort="50" velocity="3"/>'
    return (
        f'<joint name="{name}" type="{jtype}"><parent link="{parent}"/>'
        f'<child link="{child}"/><origin xyz="0 0 {z}"/><axis xyz="{axis}"/>'
        f"{lim if jtype in ('revolute', 'prismatic') else ''}{extra}</joint>"
    )


def robot(*parts: str, name: str = "t") -> str:
    return f'<?xml version="1.0"?><robot name="{name}">' + "".join(parts) + "</robot>"


def two_link(link2_body: str | None = None) -> str:
    return robot(
        '<link name="base"/>', link("l1"), link("l2", link2_body),
        joint("j1", "base", "l1", z=0.0), joint("j2", "l1", "l2"),
    )  # fmt: skip


def branching() -> str:
    """base - j1 - torso, which carries two arms: (ja1, ja2) -> hand_a and jb1 -> hand_b."""
    return robot(
        '<link name="base"/>', link("torso"), link("a1"), link("hand_a"), link("hand_b"),
        joint("j1", "base", "torso", axis="0 0 1", z=0.0),
        joint("ja1", "torso", "a1", axis="0 1 0"), joint("ja2", "a1", "hand_a", axis="1 0 0"),
        joint("jb1", "torso", "hand_b", axis="0 1 0"),
    )  # fmt: skip


def gripper(dynamics: str = "") -> str:
    """base - j1 - palm, which carries finger a (leader ja) and finger b (jb mimics ja,
    multiplier -2, offset 0.1)."""
    mimic = '<mimic joint="ja" multiplier="-2" offset="0.1"/>'
    return robot(
        '<link name="base"/>', link("palm"), link("fa"), link("fb"),
        joint("j1", "base", "palm", axis="0 0 1", z=0.0, extra=dynamics),
        joint("ja", "palm", "fa", jtype="prismatic", axis="0 1 0", extra=dynamics),
        joint("jb", "palm", "fb", jtype="prismatic", axis="0 -1 0", extra=mimic),
    )  # fmt: skip


def floating() -> str:
    return robot(
        '<link name="world"/>', link("body"), link("l1"),
        joint("free", "world", "body", jtype="floating", z=0.0),
        joint("j1", "body", "l1"),
    )  # fmt: skip


def write(tmp_path: Path, text: str, name: str = "robot.urdf") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p
