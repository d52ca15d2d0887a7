"""Scenes: a TOML description of a device, a knot, a pressure range and model constants.

A scene file (all sections optional; defaults are the paper's conforming device)::

    name = "paper_conforming"
    knot = "[12]"

    [channel]                 # applies to both channels ...
    shape = "conforming"      # "conforming" (parabolic section) | "rectangular"
    width = "0.96 mm"
    height = "250 um"         # centre height h0 (default: paper value for the shape)
    length = "1.00 cm"        # straight segment on each side of the window
    [channel.lower]           # ... and per-channel overrides
    shape = "rectangular"

    [membrane]                # thickness, E, nu, edges = "immovable" | "sliding", model, prestress (N/m)
    [fluid]                   # viscosity, density
    [tube]                    # radius, length (connector tube at each channel end)
    [walls]                   # model = "rigid" | "compliant", E, nu (default: the membrane's),
                              # upper_thickness, lower_thickness, slab_width (params.Walls)
    [pressure]                # min, max, points   or   values = [...]
    [reduced]                 # dp_I, L_eff (the paper's reduced-model constants)
    [numerics]                # fidelity, level, margin, eps_gap, coupling, tol, ... (params.Numerics)

Values are SI numbers or strings with units (``"40 kPa"``). Unknown keys are errors.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

from . import units as U
from .errors import InputError
from .params import (
    SIDES,
    Channel,
    Device,
    Fluid,
    Membrane,
    Numerics,
    PressureSweep,
    Reduced,
    Tube,
    Walls,
    check_value,
)
from .resources import is_shipped_scene, shipped_scene_text, shipped_scenes


@dataclass(frozen=True)
class Scene:
    """A complete, validated scene (SI units)."""

    name: str = "paper_conforming"
    knot: str = "[12]"
    device: Device = field(default_factory=Device)
    fluid: Fluid = field(default_factory=Fluid)
    pressure: PressureSweep = field(default_factory=PressureSweep)
    reduced: Reduced = field(default_factory=Reduced)
    numerics: Numerics = field(default_factory=Numerics)
    source: str = ""  # the TOML text this scene came from ("" if built in Python)

    @classmethod
    def paper(cls, shape: str = "conforming") -> "Scene":
        """The paper's single-junction scene with both channels of ``shape``."""
        return cls(name=f"paper_{shape}", device=Device.paper(shape))

    def replace(self, **changes) -> "Scene":
        import dataclasses

        return dataclasses.replace(self, **changes)


def _table(value: Any, path: str) -> Mapping[str, Any]:
    """``value`` if it is a TOML table; else `InputError` naming the table."""
    if not isinstance(value, Mapping):
        shown = repr(value) if len(repr(value)) <= 40 else repr(value)[:37] + "..."
        raise InputError(f"[{path}] must be a table (key = value lines under [{path}]), got {shown}")
    return value


#: TOML integers are 64-bit; Python's reader takes any size, which floats and formats cannot hold
_MAX_INT = 2**63 - 1


def _convert(cls, data: Mapping[str, Any], path: str, base=None):
    """Build dataclass ``cls`` from a TOML table, converting units and checking ranges.

    ``base`` (an instance of cls) supplies defaults for missing keys.
    """
    data = _table(data, path)
    allowed = {f.name: f for f in fields(cls)}
    for key in data:
        if key not in allowed:
            raise InputError(f"unknown key {key!r} in [{path}]; allowed: {', '.join(allowed)}")
    kwargs = {}
    for name, f in allowed.items():
        if name in data:
            value = data[name]
            name_full = f"{path}.{name}"
            if isinstance(value, int) and not isinstance(value, bool) and abs(value) > _MAX_INT:
                raise InputError(f"{name_full}: {str(value)[:20]}... is not a 64-bit TOML integer")
            if "dim" in f.metadata:
                value = U.to_si(value, f.metadata["dim"], name_full)
            elif name == "values":
                if not isinstance(value, list):
                    raise InputError(f'{name_full} = {value!r}: must be a list of pressures, e.g. ["10 kPa", 20000]')
                value = tuple(U.to_si(v, U.PRESSURE, name_full) for v in value)
            check_value(name_full, value, f.metadata)
            kwargs[name] = value
        elif base is not None:
            kwargs[name] = getattr(base, name)
    try:
        return cls(**kwargs)
    except InputError as exc:
        msg = str(exc)
        sec = getattr(cls, "section", "")
        if sec and msg.startswith(sec + ".") and path != sec:
            msg = path + msg[len(sec) :]
        raise InputError(msg) from None


_TOP_KEYS = ("name", "knot", "channel", "membrane", "fluid", "tube", "walls", "pressure", "reduced", "numerics")


#: scene tables whose fields a dotted key (``membrane.E``, ``channel.lower.width``) can name
SECTIONS = {
    "channel": Channel,
    "membrane": Membrane,
    "fluid": Fluid,
    "tube": Tube,
    "walls": Walls,
    "pressure": PressureSweep,
    "reduced": Reduced,
    "numerics": Numerics,
}


def parameter_field(key: str):
    """The dataclass field a dotted scene key names; `InputError` if none does.

    ``channel.<name>`` and ``channel.upper.<name>`` / ``channel.lower.<name>`` name a `Channel` field.
    """
    parts = key.split(".")
    cls = SECTIONS.get(parts[0])
    if cls is None or len(parts) < 2:
        raise InputError(f"parameter {key!r}: must start with one of {', '.join(SECTIONS)} (e.g. 'membrane.E')")
    if parts[0] == "channel" and len(parts) == 3 and parts[1] not in SIDES:
        raise InputError(f"parameter {key!r}: the channel is 'upper' or 'lower'")
    if len(parts) > (3 if parts[0] == "channel" else 2):
        raise InputError(f"parameter {key!r}: too many parts")
    for f in fields(cls):
        if f.name == parts[-1]:
            return f
    raise InputError(f"parameter {key!r}: {cls.__name__} has no field {parts[-1]!r}")


def parameter_dim(key: str):
    """Physical dimension of a dotted scene key (None for choices and integers)."""
    return parameter_field(key).metadata.get("dim")


def scene_from_dict(data: Mapping[str, Any], source: str = "", default_name: str = "scene") -> Scene:
    """Validate a parsed TOML mapping into a `Scene`."""
    for key in data:
        if key not in _TOP_KEYS:
            raise InputError(f"unknown key {key!r} in scene; allowed: {', '.join(_TOP_KEYS)}")
    name = data.get("name", default_name)
    if not isinstance(name, str) or not name or "/" in name:
        raise InputError(f"name = {name!r}: must be a non-empty string without '/'")
    knot = data.get("knot", "[12]")
    if not isinstance(knot, str):
        raise InputError(f'knot = {knot!r}: must be a string such as "[1342]"')

    chan = _table(data.get("channel", {}), "channel")
    sides = {s: _table(chan.get(s, {}), f"channel.{s}") for s in SIDES}
    shared = {k: v for k, v in chan.items() if k not in SIDES}
    channels = {}
    for side, extra in sides.items():
        merged = {**shared, **extra}
        # a shape override without a height takes the paper height of that shape
        if "shape" in extra and "height" not in extra:
            merged.pop("height", None)
        channels[side] = _convert(Channel, merged, f"channel.{side}" if side in chan else "channel")
    device = Device(
        upper=channels["upper"],
        lower=channels["lower"],
        membrane=_convert(Membrane, data.get("membrane", {}), "membrane"),
        tube=_convert(Tube, data.get("tube", {}), "tube"),
        walls=_convert(Walls, data.get("walls", {}), "walls"),
    )
    scene = Scene(
        name=name,
        knot=knot,
        device=device,
        fluid=_convert(Fluid, data.get("fluid", {}), "fluid"),
        pressure=_convert(PressureSweep, data.get("pressure", {}), "pressure"),
        reduced=_convert(Reduced, data.get("reduced", {}), "reduced"),
        numerics=_convert(Numerics, data.get("numerics", {}), "numerics"),
        source=source,
    )
    from .knots import Knot  # validate the knot notation now, not at solve time

    Knot.parse(scene.knot)
    return scene


def parse_toml(text: str, where: str) -> dict:
    """Parsed TOML ``text``; `InputError` naming ``where`` if it is malformed."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{where}: not valid TOML: {exc}") from None


def read_toml(path: str | Path, what: str = "scene") -> tuple[dict, str]:
    """(parsed mapping, text) of a TOML file; `InputError` if it is missing, not UTF-8 text or malformed."""
    p = Path(path)
    if not p.is_file():
        if p.exists() and not p.is_dir():
            raise InputError(f"{what} file {str(p)!r} is not a regular file: a {what} is a TOML file")
        raise InputError(f"{what} file {str(p)!r} does not exist" + (" (it is a directory)" if p.is_dir() else ""))
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise InputError(f"{what} file {str(p)!r} cannot be read ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(
            f"{what} file {str(p)!r} is not UTF-8 text (byte {exc.start}): a {what} is a TOML file"
        ) from None
    if "\x00" in text:
        raise InputError(f"{what} file {str(p)!r} is binary (NUL bytes): a {what} is a TOML file")
    return parse_toml(text, str(p)), text


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene: a TOML file, or the name of a shipped scene (``paper_conforming``).

    Raises `InputError` with the field name on bad input.
    """
    p = Path(path)
    if not p.exists() and is_shipped_scene(str(path)):
        text = shipped_scene_text(str(path))
        return scene_from_dict(parse_toml(text, str(path)), source=text, default_name=p.stem)
    if not p.exists() and not p.is_symlink():
        raise InputError(
            f"scene file {str(path)!r} does not exist, and it is not a shipped scene (shipped: "
            f"{', '.join(shipped_scenes())}; `fsi-knot scenes` lists them)"
        )
    data, text = read_toml(p, "scene")
    return scene_from_dict(data, source=text, default_name=p.stem)


def scene_to_toml(scene: Scene) -> str:
    """TOML text (SI numbers) that reloads to an equal scene; used for provenance."""

    def table(obj) -> list[str]:
        out = []
        for f in fields(obj):
            v = getattr(obj, f.name)
            if v is None:
                continue
            out.append(f"{f.name} = {_toml_value(v)}")
        return out

    lines = [f"name = {_toml_value(scene.name)}", f"knot = {_toml_value(scene.knot)}", ""]
    for side in SIDES:
        lines += [f"[channel.{side}]", *table(scene.device.channel(side)), ""]
    for sec, obj in (
        ("membrane", scene.device.membrane),
        ("tube", scene.device.tube),
        ("walls", scene.device.walls),
        ("fluid", scene.fluid),
        ("pressure", scene.pressure),
        ("reduced", scene.reduced),
        ("numerics", scene.numerics),
    ):
        lines += [f"[{sec}]", *table(obj), ""]
    return "\n".join(lines)


def _toml_value(v) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(v)
    return str(v)
