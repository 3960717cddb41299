"""The FMU build configuration: its schema, parsing and type/range checks.

:class:`FmuConfig` is the validated content of the configuration file that
:func:`gearmodel.fmu_build.build_fmu` (and ``gearmodel build-fmu --config``) takes;
:func:`as_config` turns None (the paper case), a path, a dict of sections or an
:class:`FmuConfig` into one. The checks use the gear set (:class:`gearmodel.geometry.GearPair`),
the mesh-table options (:class:`gearmodel.load_sharing.MeshOptions`) and the FMU's variable
contract (:data:`gearmodel.fmu_contract.HELICAL_GEAR_PAIR`, whose ranges a start value must
respect). Moved out of :mod:`gearmodel.fmu_build`, which re-exports every name here.

Configuration file
------------------
TOML (``.toml``) or JSON (any other suffix); every section and key is optional and
all values are SI::

    [gear]          # gearmodel.geometry.GearPair fields (z1, z2, normal_module [m], ...)
    [table]         # the mesh table: torque [N m] (nominal pinion torque) and the
                    # gearmodel.load_sharing.MeshOptions fields (n_slices, n_phase, mu_grid, ...)
    [parameters]    # start values of the FMU parameters (mu, c_mesh [N s/m], ...)
    [inputs]        # start values of the inputs T1, T2 [N m]
    [experiment]    # default experiment: start_time, stop_time, step_size [s]
    [limits]        # torque_factor: |T1| <= factor * torque, |T2| <= factor * torque * rb2/rb1

A bad file raises :class:`FmuConfigError` whose message names the offending key.
"""
from __future__ import annotations

import inspect
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

from gearmodel.fmu_contract import HELICAL_GEAR_PAIR
from gearmodel.geometry import GearPair

DEFAULT_EXPERIMENT = MappingProxyType({"start_time": 0.0, "stop_time": 0.1, "step_size": 1e-3})
DEFAULT_TORQUE_FACTOR = 10.0
FMU_PARAMETERS = tuple(v.name for v in HELICAL_GEAR_PAIR.parameters)
SECTIONS = ("gear", "table", "parameters", "inputs", "experiment", "limits")


class FmuConfigError(ValueError):
    """A bad FMU build configuration; the message names the offending key."""


@dataclass(frozen=True)
class FmuConfig:
    """Validated content of an FMU build configuration (SI units)."""

    gear: dict = field(default_factory=dict)
    table: dict = field(default_factory=dict)
    parameters: dict = field(default_factory=dict)
    inputs: dict = field(default_factory=dict)
    experiment: dict = field(default_factory=dict)
    limits: dict = field(default_factory=dict)
    source: str = "<defaults>"

    def __post_init__(self) -> None:
        src = self.source
        try:
            gear = GearPair.from_dict(self.gear)
        except (TypeError, ValueError) as exc:
            raise FmuConfigError(f"{src}: [gear] {exc}") from None
        _check_table(self.table, src, gear)
        variables = {v.name: v for v in HELICAL_GEAR_PAIR.parameters}
        for key, value in self.parameters.items():
            if key not in FMU_PARAMETERS:
                raise FmuConfigError(f"{src}: unknown key parameters.{key}; allowed: {', '.join(FMU_PARAMETERS)}")
            _check_number(f"parameters.{key}", value, src)
            # the contract's range: a start value outside it could never initialise the FMU
            problem = variables[key].problem(value)
            if problem:
                raise FmuConfigError(f"{src}: parameters.{key}={value!r} is outside the allowed range "
                                     f"{variables[key].range_text()} (the FMU could not initialise)")
        if "mu" in self.parameters:
            from gearmodel.load_sharing import MeshOptions
            mu_max = max(self.table.get("mu_grid", MeshOptions().mu_grid))
            if self.parameters["mu"] > mu_max:
                raise FmuConfigError(f"{src}: parameters.mu={self.parameters['mu']!r} is outside the mesh table's "
                                     f"range [0, {mu_max:g}] (table.mu_grid)")
        for key, value in self.inputs.items():
            if key not in ("T1", "T2"):
                raise FmuConfigError(f"{src}: unknown key inputs.{key}; allowed: T1, T2")
            _check_number(f"inputs.{key}", value, src)
        for key, value in self.experiment.items():
            if key not in DEFAULT_EXPERIMENT:
                raise FmuConfigError(f"{src}: unknown key experiment.{key}; "
                                     f"allowed: {', '.join(DEFAULT_EXPERIMENT)}")
            _check_number(f"experiment.{key}", value, src)
        exp = {**DEFAULT_EXPERIMENT, **self.experiment}
        if not exp["stop_time"] > exp["start_time"]:
            raise FmuConfigError(f"{src}: experiment.stop_time={exp['stop_time']!r} must be > start_time")
        if not exp["step_size"] > 0:
            raise FmuConfigError(f"{src}: experiment.step_size={exp['step_size']!r} s must be > 0")
        for key, value in self.limits.items():
            if key != "torque_factor":
                raise FmuConfigError(f"{src}: unknown key limits.{key}; allowed: torque_factor")
            _check_number("limits.torque_factor", value, src)
            if value <= 0:
                raise FmuConfigError(f"{src}: limits.torque_factor={value!r} must be > 0")

    @classmethod
    def from_dict(cls, data: dict, source: str = "<dict>") -> "FmuConfig":
        if not isinstance(data, dict):
            raise FmuConfigError(f"{source}: the configuration must be a table/object of sections")
        unknown = sorted(set(data) - set(SECTIONS))
        if unknown:
            raise FmuConfigError(f"{source}: unknown key {unknown[0]}; allowed sections: {', '.join(SECTIONS)}")
        for name in data:
            if not isinstance(data[name], dict):
                raise FmuConfigError(f"{source}: key {name} must be a section (table/object)")
        return cls(source=source, **{k: dict(v) for k, v in data.items()})

    @classmethod
    def from_file(cls, path) -> "FmuConfig":
        path = Path(path)
        try:
            raw = path.read_bytes()
        except OSError as exc:
            raise FmuConfigError(f"{path}: cannot be read: {exc.strerror}") from None
        kind = "TOML" if path.suffix.lower() == ".toml" else "JSON"
        try:
            if kind == "TOML":
                import tomllib
                data = tomllib.loads(raw.decode("utf-8"))
            else:
                data = json.loads(raw.decode("utf-8"))
        except RecursionError:
            raise FmuConfigError(f"{path}: not valid {kind}: nested too deeply (expected sections of "
                                 "numbers, strings and booleans)") from None
        except (UnicodeDecodeError, ValueError) as exc:
            raise FmuConfigError(f"{path}: not valid {kind}: {exc}") from None
        return cls.from_dict(data, source=str(path))

    def gear_pair(self) -> GearPair:
        return GearPair.from_dict(self.gear)

    def to_dict(self) -> dict:
        return {name: getattr(self, name) for name in SECTIONS}


def _check_number(key, value, src) -> None:
    from gearmodel.geometry import short_repr

    try:
        ok = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
    except OverflowError:  # an integer beyond the float range
        ok = False
    if not ok:
        raise FmuConfigError(f"{src}: {key}={short_repr(value)} must be a finite number")


def _check_table(table: dict, src: str, gear: GearPair | None = None) -> None:
    from gearmodel.geometry import short_repr
    from gearmodel.load_sharing import MeshOptions, check_table_size

    allowed = ["torque"] + [p for p in inspect.signature(MeshOptions).parameters]
    for key in table:
        if key not in allowed:
            raise FmuConfigError(f"{src}: unknown key table.{key}; allowed: {', '.join(allowed)}")
    if "torque" in table:
        _check_number("table.torque", table["torque"], src)
        if table["torque"] <= 0:
            raise FmuConfigError(f"{src}: table.torque={table['torque']!r} N m must be > 0")
    # the types first, naming the key: a string "false" would be a true plane_strain
    defaults = MeshOptions()
    for key, value in table.items():
        if key == "torque":
            continue
        default = getattr(defaults, key)
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise FmuConfigError(f"{src}: table.{key}={short_repr(value)} must be true or false (a boolean)")
        elif isinstance(default, str):
            if not isinstance(value, str):
                raise FmuConfigError(f"{src}: table.{key}={short_repr(value)} must be a string")
        elif isinstance(default, tuple):
            if not isinstance(value, (list, tuple)):
                raise FmuConfigError(f"{src}: table.{key}={short_repr(value)} must be a list of numbers")
            for item in value:
                _check_number(f"table.{key}[]", item, src)
        elif isinstance(value, bool) or not isinstance(value, int):
            raise FmuConfigError(f"{src}: table.{key}={short_repr(value)} must be an integer")
    try:
        options = MeshOptions(**{k: v for k, v in table.items() if k != "torque"})
    except (TypeError, ValueError) as exc:
        raise FmuConfigError(f"{src}: [table] {exc}") from None
    if gear is not None:
        try:
            if "torque" in table:
                gear.check_torque(table["torque"], "table.torque")
            check_table_size(gear, options, names={k: f"table.{k}" for k in
                                                   ("n_phase", "n_slices", "mu_grid", "n_profile", "n_gauss")})
        except ValueError as exc:
            raise FmuConfigError(f"{src}: {exc}") from None


def as_config(config) -> "FmuConfig":
    """An :class:`FmuConfig` from None (the paper case), a file path, a dict of sections or itself."""
    if config is None:
        return FmuConfig()
    if isinstance(config, (str, os.PathLike)):
        return FmuConfig.from_file(config)
    if isinstance(config, dict):
        return FmuConfig.from_dict(config)
    if not isinstance(config, FmuConfig):
        raise TypeError(f"config must be None, a path, a dict or an FmuConfig, not {type(config).__name__}")
    return config
