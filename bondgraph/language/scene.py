"""A scene's integration settings for the rhs a run computes with: SCENE's own, or SCENE["c_kernel"]'s.

The fastest settings within a scene's error bound depend on the rhs: on the numpy rhs each step pays Python's
overhead, which favours few costly steps (RosenbrockW); on the C kernel RK45's and RKC's steps run in C,
which favours many cheap ones. The work-precision report measures both and a scene records the C kernel's
choice as ``SCENE["c_kernel"]``: on the C kernel its keys replace all of SCENE's integration settings.

>>> scene = {"t_end": 3.0, "method": "RosenbrockW", "rtol": 7e-4, "atol": 7e-7, "scale_atol": False,
...          "c_kernel": {"method": "RKC", "rtol": 3e-2, "atol": 3e-5, "max_step": 2e-4}}
>>> scene_settings(scene, c_kernel=False)["method"]
'RosenbrockW'
>>> sorted(scene_settings(scene, c_kernel=True).items())
[('atol', 3e-05), ('max_step', 0.0002), ('method', 'RKC'), ('rtol', 0.03), ('t_end', 3.0)]
"""

from __future__ import annotations

from typing import Any

from .errors import ModelError

KERNEL_KEY = "c_kernel"
#: The keys SCENE["c_kernel"] may give; on the C kernel the ones it leaves out take simulate's defaults.
INTEGRATION_KEYS = ("method", "rtol", "atol", "max_step", "scale_atol", "accuracy")
REQUIRED = ("method", "rtol", "atol")


class SceneError(ModelError):
    """SCENE["c_kernel"] is malformed; the message names the key at fault."""


def scene_settings(scene: dict[str, Any] | None, c_kernel: bool) -> dict[str, Any]:
    """SCENE as a run takes it: without ``c_kernel`` (the numpy rhs) SCENE's own settings, with it those of
    SCENE["c_kernel"] where the scene gives them, over SCENE's other keys (horizon, outputs, units, plot)."""
    scene = dict(scene or {})
    chosen = scene.pop(KERNEL_KEY, None)
    if not c_kernel or chosen is None:
        return scene
    return {**{k: v for k, v in scene.items() if k not in INTEGRATION_KEYS}, **chosen}


def check_scene_kernel(scene: dict[str, Any] | None) -> None:
    """Refuse a SCENE["c_kernel"] that is not a dict of integration settings with a method and tolerances
    (the values themselves are checked as SCENE's own are, when a run takes them)."""
    chosen = (scene or {}).get(KERNEL_KEY)
    if chosen is None:
        return
    where = f"SCENE[{KERNEL_KEY!r}]"
    if not isinstance(chosen, dict):
        raise SceneError(f"{where} must be a dict of integration settings, got {type(chosen).__name__}")
    unknown = sorted(str(k) for k in chosen if k not in INTEGRATION_KEYS)
    if unknown:
        raise SceneError(f"{where}: unknown key {unknown[0]!r} (it may give {', '.join(INTEGRATION_KEYS)})")
    missing = [k for k in REQUIRED if k not in chosen]
    if missing:
        raise SceneError(f"{where}: gives no {missing[0]!r} (it needs {', '.join(REQUIRED)})")
