"""Disk presets: mass, radius and thickness of real thin disks, each with its source."""

from __future__ import annotations

from dataclasses import dataclass

from .parameters import Disk, ParameterError


@dataclass(frozen=True)
class Preset:
    name: str
    disk: Disk
    source: str


PRESETS: dict[str, Preset] = {p.name: p for p in (
    Preset("beer_mat", Disk(m=0.0059, r=0.053, d=0.0017),
           "the paper's beer mat (appendix 'Parameters used in the numerical simulation')"),
    Preset("playing_card", Disk(m=0.0018, r=0.042, d=0.0003),
           "poker card 63 x 88 mm, 1.8 g, 0.3 mm; r of the disk of equal area (assumption)"),
    Preset("cd", Disk(m=0.016, r=0.060, d=0.0012),
           "compact disc, IEC 60908: 120 mm diameter, 1.2 mm thick; about 16 g"),
    Preset("frisbee", Disk(m=0.175, r=0.1365, d=0.032),
           "ultimate disc (WFDF rules): 175 g, 273 mm diameter; d = rim height 32 mm (assumption)"),
    Preset("discus", Disk(m=2.0, r=0.110, d=0.045),
           "men's discus (World Athletics rules): 2 kg, 220 mm diameter, 45 mm thick at the centre"),
)}


def preset(name: str) -> Preset:
    """The preset called ``name``; an unknown name raises listing the valid ones."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ParameterError(
            f"unknown disk preset {name!r}; valid: {', '.join(PRESETS)}") from None


def disk(name: str) -> Disk:
    """The :class:`Disk` of preset ``name``."""
    return preset(name).disk
