"""The checks of a sweep spec across its sections: totals over the varied ranges (a mass or
a gain that a range takes out of its domain), and that every varied or fixed key is read by
the study's controllers and references."""

from __future__ import annotations

import numpy as np

from jaxquad.control.registry import check_gain_keys
from jaxquad.errors import ConfigError
from jaxquad.physics.param_keys import get
from jaxquad.physics.params import Params
from jaxquad.references.registry import check_reference_keys
from jaxquad.sim.settings import Settings
from jaxquad.spec.distributions import Distribution
from jaxquad.spec.values import public_key, reason, spec_error


def support_ends(d: Distribution, base: Params) -> np.ndarray:
    """The ends of a field's support in the field's units (an unbounded end as +-1e30)."""
    scale = float(np.asarray(get(base, d.key))) if d.relative else 1.0
    ends = np.clip(np.asarray(d.support(), float), -1e30, 1e30)
    return ends * scale


def check_totals_over_ranges(base: Params, grid: dict, mc: list, path: str) -> None:
    """The payload's changes leave the true mass and inertias positive over the whole study:
    the smallest ``plant.<k>`` a grid axis or Monte Carlo field can give plus the smallest
    ``payload.<k>`` (the axes and fields combine independently, so that sum is reached, or
    approached, by some variant). Checked here for every study, whose plants a tuner or
    falsifier draws later; a sweep's drawn table is checked again before it runs."""
    fields = {d.key: d for d in mc}

    def lowest(key: str) -> tuple[float, str]:
        if key in grid:
            return float(np.min(grid[key])), "[grid]"
        if key in fields:
            d = fields[key]
            scale = float(np.asarray(get(base, key))) if d.relative else 1.0
            with np.errstate(invalid="ignore"):  # an unbounded end times a zero base
                ends = np.nan_to_num(np.asarray(d.support()) * scale, nan=0.0)
            return float(ends.min()), "[montecarlo.fields]"
        return float(np.min(np.asarray(get(base, key)))), "[fixed]"

    for k in ("m", "Ixx", "Iyy", "Izz"):
        step_key, plant_key = f"payload.{k}", f"plant.{k}"
        varied = step_key in grid or step_key in fields
        if not varied and not np.any(np.asarray(get(base, step_key)) != 0):
            continue  # no payload change: plant.<k> > 0 is the leaf's own range
        (p, p_where), (q, q_where) = lowest(plant_key), lowest(step_key)
        if not p + q > 0:
            where = f"{q_where} {step_key}" if varied else f"{p_where} {plant_key}"
            raise spec_error(
                path,
                where,
                f"the smallest {plant_key} ({p:g}) plus the smallest {step_key} ({q:g}) is "
                f"{p + q:g}: some variant would fly a true {'mass' if k == 'm' else k} <= 0 "
                f"from payload.t on; allowed: ranges with {plant_key} + {step_key} > 0",
            )


def check_keys_read(
    fixed: dict, grid: dict, mc: list, settings: Settings, path: str, file_gains: list[str]
) -> None:
    """Refuse a key set twice ([fixed] and [grid]) or one the reference would ignore, and a
    gain (set anywhere, the ``gains_file`` included) that no controller of the study reads."""
    for key in fixed:
        if key in grid:
            raise spec_error(path, f"[fixed] {public_key(key)}", "is also a [grid] axis")
    if "settings.outer" in grid and not settings.position:
        raise spec_error(
            path,
            "[grid] settings.outer",
            f"not read by reference {settings.reference!r}: the outer loop flies only "
            "position references",
        )
    named = [("[fixed]", k) for k in fixed] + [("[grid]", k) for k in grid]
    # a gain is refused only when no controller of the study reads it
    controllers = list(grid.get("settings.controller", [settings.controller]))
    for key in file_gains:
        try:
            check_reference_keys([key], settings, grid.get("settings.outer"))
            _check_gain_read(key, controllers)
        except ConfigError as exc:
            raise spec_error(path, "gains_file", f"{public_key(key)}: {reason(exc)}") from None
    for where, key in named + [("[montecarlo.fields]", d.key) for d in mc]:
        try:
            check_reference_keys([key], settings, grid.get("settings.outer"))
            _check_gain_read(key, controllers)
        except ConfigError as exc:
            raise spec_error(path, f"{where} {public_key(key)}", reason(exc)) from None


def _check_gain_read(key: str, controllers: list[str]) -> None:
    """Refuse a ``gains.<ch>.<gain>`` key that none of ``controllers`` reads."""
    errors = []
    for name in controllers:
        try:
            check_gain_keys([key], name)
            return
        except ConfigError as exc:
            errors.append(exc)
    raise errors[0]
