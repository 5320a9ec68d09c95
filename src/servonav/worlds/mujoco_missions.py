"""Mission files of the MuJoCo experiments: the thesis bench (arm over a 1 m print) and the drone at
altitude over a large scene, written as ordinary TOML missions (plus their synthetic texture) so that
``servonav plan`` / ``servonav navigate``, :func:`servonav.pns.plan_mission` and
:func:`servonav.pns.navigate_mission` run them exactly as a user's mission.

The textures are :func:`servonav.synth.aerial_texture` (deterministic, seeded); every pose is a
nadir camera ``[X, Y, Z, π, 0, 0]`` (image top to the north), metres.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

PI = float(np.pi)


def _pose(p: Sequence[float]) -> str:
    x, y, z = (float(v) for v in p[:3])
    return f"[{x!r}, {y!r}, {z!r}, {PI!r}, 0.0, 0.0]"


def _write(directory: Path, name: str, texture: str, tex_px: int, seed: int, size_m: float,
           world: str, camera: tuple[int, int, float], servo: str, planning: str,
           goals: Sequence[Sequence[float]], start: Sequence[float] | None) -> Path:
    import cv2

    from ..synth import aerial_texture

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    if not (directory / texture).is_file():
        cv2.imwrite(str(directory / texture), aerial_texture(tex_px, tex_px, seed=seed))
    w, h, f = camera
    # the thesis profile: these missions name the thesis bench's constants (bench_mujoco's figures)
    lines = ['profile = "thesis"\n', f'[scene]\ntexture = "{texture}"\nsize_m = [{size_m!r}, {size_m!r}]\n',
             f"[world]\n{world}\n",
             f"[camera]\nwidth = {w}\nheight = {h}\nfx = {f!r}\nfy = {f!r}\n",
             f"[servo]\n{servo}\n", f"[planning]\n{planning}\n"]
    lines += [f"[[goals]]\npose = {_pose(g)}\n" for g in goals]
    if start is not None:
        lines.append(f"[start]\npose = {_pose(start)}\n")
    path = directory / name
    path.write_text("\n".join(lines))
    return path


def bench_mission(
    directory: str | Path,
    dof: int = 2,
    domain: str | float = "virtual",
    distance: float = 0.4,
    altitude: float = 0.15,
    size: tuple[int, int] = (160, 120),
    robot: str = "mujoco-arm",
    delta: float = 0.002,
    start_offset: Sequence[float] = (0.004, 0.003, 0.0),
    switching: str = "velocity",
    name: str | None = None,
) -> Path:
    """The thesis bench (ch. 6): a 1 m print (1000² px aerial texture), goals ``distance`` metres
    apart along +X at ``altitude`` above it, centred on the print, the robot starting ``start_offset``
    (m) from the first goal. Camera ``size`` px with f = 200 px per 160 px of width (at 15 cm: a
    12 x 9 cm view, 0.75 mm per pixel). ε_d = 0.5 mm (the reach tolerance is 10 ε_d = 5 mm),
    ε_o = 1e-4 rad (MuJoCo's texture sampling cannot reach the thesis' μrad), ε_t = 500.

    Returns the path of the mission file written in ``directory`` (with ``print.png``).
    """
    w, h = size
    a = np.array([-distance / 2, 0.0, altitude])
    b = np.array([distance / 2, 0.0, altitude])
    dom = f'"{domain}"' if isinstance(domain, str) else repr(float(domain))
    servo = (f'dof = {dof}\neps_d = 0.0005\neps_o = 1e-4\neps_t = 500\neps_v = 1e-4\n'
             f'switching = "{switching}"')
    name = name or f"bench_{dof}dof_{domain}.toml"
    return _write(directory, name, "print.png", 1000, 3, 1.0, f'robot = "{robot}"',
                  (w, h, 200.0 * w / 160), servo, f"graph_dim = 2\ndomain = {dom}\ndelta = {delta!r}",
                  [a, b], a + np.asarray(start_offset, dtype=float))


def drone_mission(
    directory: str | Path,
    scene_m: float = 500.0,
    altitude: float = 100.0,
    goals_xy: Sequence[Sequence[float]] = ((-20.0, 0.0), (20.0, 10.0)),
    size: tuple[int, int] = (160, 120),
    latency_s: float = 0.1,
    gimbal: bool = True,
    derotate: bool = False,
    delta: float = 1.0,
    start_offset: Sequence[float] = (1.0, 0.8, 1.0),
    name: str = "drone.toml",
) -> Path:
    """The quadrotor at ``altitude`` over a ``scene_m`` square scene (1024² px texture: 0.49 m per
    texel at 500 m, about the 0.5 m ground pixel at 100 m), 4 DoF, goals at ``goals_xy``. Servo
    period dt = 0.2 s, ε_v = 0.05 m/s, ε_d = 5 cm (reach tolerance 10 ε_d = 50 cm: 0.5 % of the
    altitude), ε_o = 1e-3 rad; planning δ = ``delta`` m.
    ``latency_s`` is the simulated image delay; ``gimbal`` the stabilized (True) or body-fixed camera,
    ``derotate`` the electronic stabilization of the body-fixed one.
    """
    w, h = size
    goals = [(x, y, altitude) for x, y in goals_xy]
    start = np.asarray(goals[0], dtype=float) + np.asarray(start_offset, dtype=float)
    world = (f'robot = "mujoco-drone"\nlatency_s = {latency_s!r}\n'
             f'gimbal = {str(gimbal).lower()}\nderotate = {str(derotate).lower()}')
    servo = 'dof = 4\ndt = 0.2\neps_v = 0.05\neps_d = 0.05\neps_o = 1e-3\neps_t = 300\nswitching = "velocity"'
    return _write(directory, name, "ground.png", 1024, 5, float(scene_m), world, (w, h, 200.0 * w / 160),
                  servo, f'graph_dim = 2\ndomain = "virtual"\ndelta = {delta!r}', goals, start)
