"""Plug-in controllers: the protocol a user's class implements, and how it is found.

A scenario's ``controller`` is one of the built-in inner loops (``bsmc``, ``bfsmc``, ``pi``,
the adaptive ``absmc``, ``abfsmc``),
a path ``package.module:Class``, or the name of an entry point in the group
``twmr_mj.controllers`` that an installed package declares::

    # the plug-in package's pyproject.toml
    [project.entry-points."twmr_mj.controllers"]
    pure_pursuit = "twmr_pure_pursuit:PurePursuit"

The class is constructed once per run with keyword arguments::

    Class(dt=control_dt, model=RobotParams(), **gains)

``model`` is the nominal robot (the controllers' model; the plant may differ), ``gains`` the
scenario's ``[gains.<key>]`` table (``gains_key``: the entry-point name, or the class name for a
``package.module:Class`` path); parameters the table leaves out take the class's defaults.

The instance is an **inner loop** (``InnerLoop``): the loop calls, every control step,

    ``torque(v_c, w_c, v_c_dot, w_c_dot, v, w) -> (tau_R, tau_L)`` [N m]
        wheel torques for the body-velocity command (v_c [m/s], w_c [rad/s] and their rates)
        of the backstepping outer loop (eq 4.18), given the wheel odometry (v, w);
    ``notify_saturation(saturated: bool)``
        after the actuator: True when the step's torque (or voltage) was clipped.

and, optionally, to replace the outer loop too (a **whole controller**, ``OuterLoop``):

    ``command(x_r, y_r, theta_r, v_r, w_r, v_r_dot, w_r_dot, x, y, theta, v, w)``
        ``-> (v_c, w_c, v_c_dot, w_c_dot)``: the reference sample, the pose the scenario's
        estimator gives (EKF, raw measurement or truth) and the odometry, to a body-velocity
        command, which then goes to the instance's own ``torque``.

Optional float attributes ``s1, s2, u1, u2`` appear in the frames (sliding surfaces and
switching terms of the built-in loops); they read 0 when absent. Errors (a path that does not
import, a class without the methods) are ``PluginError``: one line naming what and where.
"""

from __future__ import annotations

import functools
import importlib
import inspect
from collections.abc import Mapping
from importlib import metadata
from typing import Any, Protocol, runtime_checkable

ENTRY_POINT_GROUP = "twmr_mj.controllers"
BUILTIN = ("bsmc", "bfsmc", "pi", "absmc", "abfsmc")
ADAPTIVE = ("absmc", "abfsmc")
"""The adaptive loops (issue 17): ``compare`` runs them only when named (``--controller``)."""
BATCH_ENGINE = ("bsmc", "bfsmc", "pi", "absmc", "abfsmc")
"""The built-ins the lockstep batch engine has compiled copies of (all of them, the adaptive
loops of issue 17 included); plug-ins run on the scalar loop in ``tune`` / ``sweep`` /
``study``."""


class PluginError(ValueError):
    """A controller that cannot be used: one line naming what and where."""


@runtime_checkable
class InnerLoop(Protocol):
    """Wheel torques from a body-velocity command (see the module docstring)."""

    def torque(self, v_c: float, w_c: float, v_c_dot: float, w_c_dot: float, v: float,
               w: float) -> tuple[float, float]: ...

    def notify_saturation(self, saturated: bool) -> None: ...


@runtime_checkable
class OuterLoop(Protocol):
    """A body-velocity command from the reference, the pose and the odometry."""

    def command(self, x_r: float, y_r: float, theta_r: float, v_r: float, w_r: float,
                v_r_dot: float, w_r_dot: float, x: float, y: float, theta: float, v: float,
                w: float) -> tuple[float, ...]: ...


def is_builtin(name: str) -> bool:
    return name in BUILTIN


def on_batch_engine(name: str) -> bool:
    """Whether the lockstep batch engine runs this controller (else: the scalar loop)."""
    return name in BATCH_ENGINE


def entry_points() -> dict[str, str]:
    """Installed plug-in controllers: entry-point name -> ``module:attr`` (read once per
    process; ``refresh`` reads again, e.g. after installing a package)."""
    return dict(_entry_points())


@functools.cache
def _entry_points() -> tuple[tuple[str, str], ...]:
    return tuple(sorted((ep.name, ep.value)
                        for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)))


def refresh() -> None:
    """Forget the cached entry points and resolved classes."""
    _entry_points.cache_clear()
    _resolve.cache_clear()


def gains_key(name: str) -> str:
    """The ``[gains.<key>]`` table of a controller: its name, or a path's class name."""
    return name.rpartition(":")[2] if ":" in name else name


def available() -> list[str]:
    """Every controller usable by name: the built-ins, then the installed plug-ins."""
    return [*BUILTIN, *sorted(set(entry_points()) - set(BUILTIN))]


def resolve(name: str) -> type:
    """The class of a plug-in controller (a ``package.module:Class`` path or an entry-point
    name). Checks that it implements ``InnerLoop``.

    Raises:
        PluginError: unknown name, a module that does not import, no such attribute, or a
            class without ``torque`` / ``notify_saturation``.
    """
    return _resolve(name)


@functools.lru_cache(maxsize=64)
def _resolve(name: str) -> type:
    if ":" in name:
        target, where = name, "path"
    else:
        installed = _entry_points()
        found = dict(installed).get(name)
        if found is None:
            plugins = ", ".join(n for n, _ in installed) or "none installed"
            raise PluginError(f"controller {name!r}: not a built-in ({', '.join(BUILTIN)}), "
                              f"not an installed plug-in ({ENTRY_POINT_GROUP}: {plugins}) "
                              "and not a package.module:Class path")
        target, where = found, f"entry point {ENTRY_POINT_GROUP}:{name}"
    module_name, _, attr = target.partition(":")
    if not module_name or not attr:
        raise PluginError(f"controller {name!r} ({where}): expected package.module:Class")
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:  # ImportError, or whatever the module raised at import
        raise PluginError(f"controller {name!r} ({where}): cannot import {module_name!r}: "
                          f"{type(exc).__name__}: {exc}".splitlines()[0]) from None
    obj: Any = module
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise PluginError(f"controller {name!r} ({where}): module {module_name!r} has no "
                              f"attribute {attr!r}") from None
    if not inspect.isclass(obj):
        raise PluginError(f"controller {name!r} ({where}): {target} is not a class")
    missing = [m for m in ("torque", "notify_saturation") if not callable(getattr(obj, m, None))]
    if missing:
        raise PluginError(f"controller {name!r} ({where}): {target} does not implement the "
                          f"controller protocol: no {' or '.join(missing)} method "
                          "(see twmr_mj.plugins.InnerLoop)")
    return obj


def check_gains(name: str, gains: Mapping[str, float]) -> None:
    """Check that ``Class(dt=..., model=..., **gains)`` binds (no unknown gain, none missing).

    Raises:
        PluginError: the signature does not take them.
    """
    cls = resolve(name)
    try:
        inspect.signature(cls).bind(dt=0.001, model=None, **gains)
    except TypeError as exc:
        raise PluginError(f"controller {name!r}: [gains.{gains_key(name)}] does not fit "
                          f"{cls.__module__}.{cls.__qualname__}: {exc}") from None


def make(name: str, gains: Mapping[str, float], dt: float, model: Any) -> Any:
    """An instance of a plug-in controller for one run."""
    cls = resolve(name)
    return cls(dt=dt, model=model, **dict(gains))
